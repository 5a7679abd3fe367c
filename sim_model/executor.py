"""One way to run many coarse tasks: in this process, on a local process pool, or on Dask.

The Monte Carlo (a chunk of launches of one condition per task), the predictions (one
condition's limit cycle per task) and the sweeps (one branch per task) hand their tasks to
an ``Executor``: ``map(fn, tasks)`` runs ``fn(task)`` for every task and returns the results
in the tasks' order, whatever order they finished in, so a result never depends on the
executor or on the number of workers (each launch is seeded by the session seed and its
own index, never by where it ran).

- ``InProcess``: one task after the other, here (tests, and ``workers=1``);
- ``LocalPool``: a ``ProcessPoolExecutor`` over all cores (the default), kept for the
  executor's life so that a batch of conditions pays the worker start-up once;
- ``DaskExecutor``: a Dask ``distributed`` scheduler (``tcp://HOST:PORT``); Dask is
  imported only when this one is chosen (``pip install 'walker-rig[cluster]'``).

``make_executor(scheduler, workers)`` chooses: a scheduler address (``--scheduler``, else
Dask's own ``DASK_SCHEDULER_ADDRESS``) means Dask, otherwise the local pool (``workers=1``:
in process). Every failure to run is an ``ExecutorError`` with one line saying what and
what to do: a scheduler that cannot be reached within ``connect_timeout_s`` (default 10 s,
``WALKER_RIG_DASK_TIMEOUT_S``), no worker joining, a worker that cannot import the project
or runs another version of the model, every worker gone.

Pure: nothing here knows about the rig (layering: rig -> drivers -> sim_model).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import re
import time
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

#: Progress callback: (units done, units in all), units being tasks or the tasks' sizes.
Progress = Callable[[int, int], None]

#: The Dask event topic each task logs to when it starts on a worker (tests wait on it).
EVENT_TOPIC = "walker-rig"

DEFAULT_CONNECT_TIMEOUT_S = 10.0
DEFAULT_WORKER_TIMEOUT_S = 30.0


class ExecutorError(Exception):
    """A failure to run tasks, in one line. ``usage``: the request itself is wrong (a
    malformed address), not the machinery."""

    def __init__(self, message: str, usage: bool = False) -> None:
        super().__init__(message)
        self.usage = usage


@functools.cache
def model_fingerprint() -> str:
    """sha256 of the model's source files (sim_model/**/*.py, names and bytes): a worker
    whose model differs would give other results, so Dask workers are checked against it."""
    root = Path(__file__).parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


class Executor:
    """Runs ``fn(task)`` for every task; results in the tasks' order."""

    name = "executor"

    @property
    def workers(self) -> int:
        return 1

    def describe(self) -> str:
        return self.name

    def map(
        self,
        fn: Callable[[Any], Any],
        tasks: Sequence[Any],
        progress: Progress | None = None,
        sizes: Sequence[int] | None = None,
    ) -> list[Any]:
        """``[fn(t) for t in tasks]``, computed wherever this executor computes.

        ``progress(done, total)`` is called as tasks finish, in units of ``sizes`` (each
        task's size, e.g. its launches; default 1 per task)."""
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Tally:
    def __init__(self, tasks: Sequence[Any], sizes: Sequence[int] | None, progress):
        self.sizes = list(sizes) if sizes is not None else [1] * len(tasks)
        if len(self.sizes) != len(tasks):
            raise ValueError("one size per task")
        self.total = sum(self.sizes)
        self.done = 0
        self.progress = progress

    def finished(self, i: int) -> None:
        self.done += self.sizes[i]
        if self.progress:
            self.progress(self.done, self.total)


class InProcess(Executor):
    """Every task here, one after the other."""

    name = "in-process"

    def map(self, fn, tasks, progress=None, sizes=None):
        tally = _Tally(tasks, sizes, progress)
        out = []
        for i, t in enumerate(tasks):
            out.append(fn(t))
            tally.finished(i)
        return out


class LocalPool(Executor):
    """A process pool on this machine (``workers``: default all cores), started at the
    first ``map`` and kept until ``close``."""

    def __init__(self, workers: int | None = None) -> None:
        self._workers = workers or os.cpu_count() or 1
        self._pool: ProcessPoolExecutor | None = None

    @property
    def workers(self) -> int:
        return self._workers

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"local pool ({self._workers} worker{'s' if self._workers != 1 else ''})"

    def map(self, fn, tasks, progress=None, sizes=None):
        tally = _Tally(tasks, sizes, progress)
        if not tasks:
            return []
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self._workers)
        futures = {self._pool.submit(fn, t): i for i, t in enumerate(tasks)}
        out: list[Any] = [None] * len(tasks)
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    i = futures[f]
                    out[i] = f.result()
                    tally.finished(i)
        except BrokenProcessPool as e:
            self.close()
            raise ExecutorError(
                f"a process of the local pool died ({e}); run again, or with fewer workers"
            ) from None
        except BaseException:
            for f in pending:
                f.cancel()
            raise
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


_ADDRESS = re.compile(r"^(?:(tcp|tls)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9._-]+):(\d{1,5})$")


def check_address(address: str) -> str:
    """``tcp://HOST:PORT`` (or ``tls://``; a bare ``HOST:PORT`` is taken as tcp), checked."""
    m = _ADDRESS.match(address.strip())
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise ExecutorError(
            f"{address!r} is not a Dask scheduler address: use tcp://HOST:PORT "
            "(e.g. tcp://10.0.0.5:8786)",
            usage=True,
        )
    return f"{m.group(1) or 'tcp'}://{m.group(2)}:{m.group(3)}"


def _env_seconds(name: str, default: float) -> float:
    try:
        v = float(os.environ.get(name, default))
    except ValueError:
        return default
    return v if v > 0 else default


def _dask_call(fn, task):
    """The task as a Dask worker runs it: say so on the event topic, then run it."""
    try:
        from distributed import get_worker

        w = get_worker()
        w.log_event(EVENT_TOPIC, {"event": "task-start", "worker": w.address, "fn": fn.__name__})
    except Exception:  # not on a worker, or an older distributed: only the event is lost
        pass
    return fn(task)


def _probe() -> dict:
    """What a worker says about itself: the model's fingerprint."""
    return {"fingerprint": model_fingerprint()}


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return f"{type(e).__name__}: {text}" if not text.startswith(type(e).__name__) else text


class DaskExecutor(Executor):
    """Tasks on a Dask ``distributed`` cluster. Connecting checks the scheduler answers
    within ``connect_timeout_s``, that a worker joins within ``worker_timeout_s``, and
    that every worker imports this very model (same sources)."""

    def __init__(
        self,
        address: str,
        connect_timeout_s: float | None = None,
        worker_timeout_s: float | None = None,
    ) -> None:
        self.address = check_address(address)
        self.connect_timeout_s = connect_timeout_s or _env_seconds(
            "WALKER_RIG_DASK_TIMEOUT_S", DEFAULT_CONNECT_TIMEOUT_S
        )
        self.worker_timeout_s = worker_timeout_s or _env_seconds(
            "WALKER_RIG_DASK_WORKER_TIMEOUT_S", DEFAULT_WORKER_TIMEOUT_S
        )
        try:
            import distributed
        except ImportError:
            raise ExecutorError(
                "a Dask scheduler needs the Dask client: pip install 'walker-rig[cluster]'"
            ) from None
        self._distributed = distributed
        try:
            self.client = distributed.Client(
                self.address, timeout=self.connect_timeout_s, set_as_default=False
            )
        except (OSError, TimeoutError) as e:
            raise ExecutorError(
                f"cannot reach the Dask scheduler at {self.address} within "
                f"{self.connect_timeout_s:g} s ({type(e).__name__}); start one with "
                "'dask scheduler' there, or fix --scheduler / DASK_SCHEDULER_ADDRESS"
            ) from None
        try:
            self._check_workers()
        except BaseException:
            self.close()
            raise

    def _check_workers(self) -> None:
        try:
            self.client.wait_for_workers(1, timeout=self.worker_timeout_s)
        except TimeoutError:
            raise ExecutorError(
                f"no Dask worker joined the scheduler at {self.address} within "
                f"{self.worker_timeout_s:g} s; start workers with 'dask worker {self.address}' "
                "in the project's environment"
            ) from None
        # builtins only: they exist on any worker, the project may not
        answers = self.client.run(exec, "import sim_model.executor", on_error="return")
        for worker, answer in sorted(answers.items()):
            if isinstance(answer, BaseException):
                raise ExecutorError(
                    f"Dask worker {worker} cannot import the project ({_one_line(answer)}); "
                    "install walker-rig in the workers' environment (pip install -e . "
                    "or the same venv) and restart them"
                )
        mine = model_fingerprint()
        for worker, answer in sorted(self.client.run(_probe, on_error="return").items()):
            if isinstance(answer, BaseException) or answer.get("fingerprint") != mine:
                raise ExecutorError(
                    f"Dask worker {worker} runs another version of the model (its sim_model "
                    "sources differ from this one's); install the same walker-rig on every "
                    "worker"
                )

    @property
    def workers(self) -> int:
        try:
            return len(self.client.scheduler_info(n_workers=-1)["workers"])
        except TypeError:  # older distributed: no n_workers
            return len(self.client.scheduler_info()["workers"])
        except Exception:
            return 0

    @property
    def name(self) -> str:  # type: ignore[override]
        return f"dask {self.address}"

    def describe(self) -> str:
        n = self.workers
        return f"dask {self.address} ({n} worker{'s' if n != 1 else ''})"

    def map(self, fn, tasks, progress=None, sizes=None):
        tally = _Tally(tasks, sizes, progress)
        if not tasks:
            return []
        d = self._distributed
        batch = uuid.uuid4().hex[:12]
        futures = [
            self.client.submit(_dask_call, fn, t, key=f"walker-rig-{batch}-{i}", pure=False)
            for i, t in enumerate(tasks)
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(tasks)
        pending = set(futures)
        no_workers_since: float | None = None
        try:
            while pending:
                try:
                    with self.client.as_current():  # distributed.wait uses the current client
                        done, pending = d.wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                if not done:
                    if self.workers == 0:
                        no_workers_since = no_workers_since or time.monotonic()
                        if time.monotonic() - no_workers_since > self.worker_timeout_s:
                            raise ExecutorError(
                                f"every Dask worker left the scheduler at {self.address} and "
                                f"none came back within {self.worker_timeout_s:g} s; start "
                                f"workers with 'dask worker {self.address}'"
                            )
                    else:
                        no_workers_since = None
                    continue
                ok = [f for f in done if f.status == "finished"]
                for f in done:
                    if f.status != "finished":
                        self._raise(f)
                for f, value in zip(ok, self.client.gather(ok), strict=True):
                    i = index[f.key]
                    out[i] = value
                    tally.finished(i)
        finally:
            self.client.cancel(list(pending))
            del futures, pending
        return out

    def _raise(self, future) -> None:
        exc = future.exception()
        if isinstance(exc, ImportError):
            raise ExecutorError(
                f"a Dask worker cannot import the project ({_one_line(exc)}); install "
                "walker-rig in the workers' environment and restart them"
            )
        if type(exc).__name__ == "KilledWorker":
            raise ExecutorError(
                f"Dask gave up on a task: the workers running it died ({_one_line(exc)}); "
                "check the workers' memory and logs"
            )
        if exc is None:
            raise ExecutorError(f"a Dask task was {future.status}; run again")
        raise exc

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            with contextlib.suppress(Exception):
                client.close(timeout=5)
            self.client = None


def scheduler_address(scheduler: str | None = None) -> str | None:
    """The Dask scheduler to use: ``scheduler`` (``--scheduler``), else Dask's own
    ``DASK_SCHEDULER_ADDRESS``, else None (this machine)."""
    return scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None


def local_executor(workers: int | None = None) -> Executor:
    """This machine: the local pool of ``workers`` processes (default all cores; 1: in
    process). The library's default: it never reads the environment."""
    return InProcess() if workers == 1 else LocalPool(workers)


def make_executor(scheduler: str | None = None, workers: int | None = None) -> Executor:
    """What a command asked for: Dask if a scheduler is named (here, or in Dask's own
    DASK_SCHEDULER_ADDRESS), else ``local_executor(workers)``."""
    address = scheduler_address(scheduler)
    if address:
        return DaskExecutor(address)
    return local_executor(workers)
