"""The Rerun viewer processes the dashboard starts: each in a process group of its own
(stopping it stops the viewer binary under it too), its output in a file rather than on
the rig's terminal, waited for until it listens, and stopped with its children.

Whether to start one, and what to tell the user when it fails, is ``rig.live.sinks``'.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from rig.errors import one_line

#: How long a spawned viewer or a web viewer may take to listen (s).
START_TIMEOUT_S = 15.0
#: How long a stopped child may take to exit before it is killed (s).
STOP_TIMEOUT_S = 5.0


def url_host(host: str) -> str:
    """``host`` as it stands in a URL (IPv6 literals in brackets)."""
    return f"[{host}]" if ":" in host else host


def listening(host: str, port: int, timeout_s: float = 0.2) -> bool:
    """Whether something accepts TCP connections on ``host:port``."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


@dataclass
class Child:
    """A process the dashboard started, in its own process group, its output in a file."""

    name: str
    proc: subprocess.Popen
    log: IO[bytes] | None = None
    keep: bool = False
    """Left running when the dashboard closes normally (the user's viewer window)."""

    def last_line(self) -> str:
        """The last line the process wrote (colour codes stripped), or ""."""
        if self.log is None or self.log.closed:
            return ""
        try:  # pread: the file offset, shared with the process, stays where it is
            fd = self.log.fileno()
            size = os.fstat(fd).st_size
            data = os.pread(fd, 8192, max(0, size - 8192))
        except (OSError, ValueError):
            return ""
        text = _strip_ansi(data.decode("utf-8", "replace"))
        lines = [ln for ln in text.splitlines() if ln.strip()]
        return one_line(lines[-1], 200) if lines else ""

    def exit_reason(self) -> str:
        code = self.proc.returncode
        if code == 0 and self.keep:
            return f"the {self.name} was closed"
        status = f"signal {-code}" if code is not None and code < 0 else f"status {code}"
        line = self.last_line()
        return f"the {self.name} exited with {status}" + (f": {line}" if line else "")

    def _signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, sig)

    def terminate(self) -> None:
        """Ask the process group to stop (does not wait)."""
        if self.proc.poll() is None:
            self._signal(signal.SIGTERM)

    def stop(self) -> None:
        """Stop the process group, children included, and reap it."""
        if self.proc.poll() is None:
            self.terminate()
            try:
                self.proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._signal(signal.SIGKILL)
                self.proc.wait(timeout=STOP_TIMEOUT_S)
        self._signal(signal.SIGKILL)  # the group's others (the binary under `python -m rerun`)
        self.release()

    def release(self) -> None:
        if self.log is not None:
            self.log.close()


def _strip_ansi(text: str) -> str:
    out, i = [], 0
    while i < len(text):
        if text[i] == "\x1b" and text[i + 1 : i + 2] == "[":
            j = i + 2
            while j < len(text) and not text[j].isalpha():
                j += 1
            i = j + 1
            continue
        out.append(text[i])
        i += 1
    return "".join(out)


def start_child(
    name: str, cmd: list[str], keep: bool = False, env: dict[str, str] | None = None
) -> Child:
    """Start ``cmd`` in a process group of its own (stopping it stops its children too),
    with stdin closed and its output to a temporary file, never to our terminal."""
    log = tempfile.TemporaryFile(prefix="walker-rig-")  # noqa: SIM115 (the Child closes it)
    env = dict(os.environ, **(env or {}))
    try:
        proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env,
            start_new_session=True,
        )  # fmt: skip
    except OSError:
        log.close()
        raise
    return Child(name, proc, log, keep)


def wait_listening(child: Child, host: str, port: int, timeout_s: float = START_TIMEOUT_S) -> None:
    """Wait until ``child`` listens on ``host:port``; raise RuntimeError (one line) if it
    exits first or takes longer than ``timeout_s``."""
    t_end = time.monotonic() + timeout_s
    while True:
        if child.proc.poll() is not None:
            raise RuntimeError(child.exit_reason())
        if listening(host, port):
            return
        if time.monotonic() > t_end:
            raise RuntimeError(f"the {child.name} did not listen on {host}:{port} in {timeout_s} s")
        time.sleep(0.02)


def viewer_executable() -> Path | None:
    """This environment's ``rerun`` command (next to the Python running us), else the one
    on PATH, if any."""
    bindir = Path(sys.executable).parent
    for name in ("rerun", "rerun.exe"):
        if (bindir / name).is_file():
            return bindir / name
    found = shutil.which("rerun")
    return Path(found) if found else None


def viewer_command(exe: Path | str, host: str, port: int) -> list[str]:
    """The native viewer, its gRPC server bound to ``host:port`` (rr.spawn's options, with
    an explicit bind: the viewer's own default is 0.0.0.0)."""
    cmd = [str(exe), "--bind", host, "--port", str(port)]
    return cmd + ["--memory-limit", "75%", "--expect-data-soon"]


def web_viewer_command(grpc: tuple[str, int], web_port: int) -> tuple[list[str], str]:
    """The CLI hosting the web viewer for the gRPC server ``grpc``, bound to its host;
    and the page to open."""
    host, port = grpc
    url = f"rerun+http://{url_host(host)}:{port}/proxy"
    exe = viewer_executable()
    cli = [str(exe)] if exe is not None else [sys.executable, "-m", "rerun_cli"]
    cmd = [*cli, "--serve-web", "--bind", host, "--web-viewer-port", str(web_port), url]
    return cmd, f"http://{url_host(host)}:{web_port}/?url={url}"


def start_web_viewer(grpc: tuple[str, int], web_port: int) -> tuple[subprocess.Popen, str]:
    """Host Rerun's bundled web viewer on the gRPC server's address (so loopback stays
    loopback: rr.serve_web_viewer always binds 0.0.0.0), in a child process of its own
    group (the ``rerun`` command runs the viewer binary as a child: stopping stops both)."""
    cmd, page = web_viewer_command(grpc, web_port)
    proc = subprocess.Popen(
        cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    return proc, page


def stop_web_viewer(proc: subprocess.Popen) -> None:
    """Stop a web viewer started by ``start_web_viewer``, children included."""
    Child("web viewer", proc).stop()
