"""A real Dask cluster on 127.0.0.1: ``dask scheduler`` and ``dask worker`` subprocesses.

Used by ``benchmarks/scaling.py`` and ``tests/rig/test_dask_cluster.py``::

    with LoopbackCluster(workers=2, log_dir=tmp) as c:
        c.address        # tcp://127.0.0.1:PORT
        c.worker_pids    # {worker address: pid}

Random free ports, one thread per worker, no nanny (a worker is one process, so a SIGKILL
of its pid is a dead worker), no dashboards. Start-up waits for the workers through a
client, with a timeout; ``close`` stops every process it started (SIGTERM, then SIGKILL),
also when the start-up failed.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

DASK = str(Path(sys.executable).parent / "dask")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LoopbackCluster:
    def __init__(
        self,
        workers: int = 2,
        log_dir: Path | None = None,
        worker_args: tuple[str, ...] = (),
        wait_workers: bool = True,
        timeout_s: float = 60.0,
        env: dict[str, str] | None = None,
    ) -> None:
        self.n_workers = workers
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix="walker-dask-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.worker_args = tuple(worker_args)
        self.wait_workers = wait_workers
        self.timeout_s = timeout_s
        self.env = {**os.environ, **(env or {})}
        self.env.pop("DASK_SCHEDULER_ADDRESS", None)
        self.procs: list[subprocess.Popen] = []
        self.worker_procs: list[subprocess.Popen] = []
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.client = None
        self.worker_pids: dict[str, int] = {}

    def _start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "wb")  # noqa: SIM115 (closed with the process)
        p = subprocess.Popen(
            argv, stdout=log, stderr=subprocess.STDOUT, cwd=self.log_dir, env=self.env
        )
        log.close()
        self.procs.append(p)
        return p

    def start(self) -> LoopbackCluster:
        from distributed import Client

        port = self.address.rsplit(":", 1)[1]
        self._start(
            "scheduler",
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"],
        )
        for i in range(self.n_workers):
            p = self._start(
                f"worker{i}",
                [DASK, "worker", self.address, "--nthreads", "1", "--no-nanny",
                 "--no-dashboard", "--host", "127.0.0.1",
                 "--local-directory", str(self.log_dir / f"w{i}"), *self.worker_args],
            )  # fmt: skip
            self.worker_procs.append(p)
        self.client = Client(self.address, timeout=self.timeout_s, set_as_default=False)
        if self.wait_workers:
            self.client.wait_for_workers(self.n_workers, timeout=self.timeout_s)
            pids = self.client.run(os.getpid)
            self.worker_pids = dict(pids)
        return self

    def __enter__(self) -> LoopbackCluster:
        try:
            return self.start()
        except BaseException:
            self.close()
            raise

    def __exit__(self, *exc) -> None:
        self.close()

    def kill_worker(self, address: str) -> None:
        os.kill(self.worker_pids[address], signal.SIGKILL)

    def logs(self) -> str:
        return "\n".join(
            f"--- {f.name}\n{f.read_text(errors='replace')[-3000:]}"
            for f in sorted(self.log_dir.glob("*.log"))
        )

    def close(self) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close(timeout=5)
            self.client = None
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
