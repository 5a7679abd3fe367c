"""Where the live dashboard's data goes: parsed from ``--rerun`` and turned into Rerun sinks.

CLI form (repeatable, so a live sink and a file combine)::

    --rerun off                        nothing (the default): every dashboard call is a no-op
    --rerun spawn [[HOST:]PORT]        start a native viewer on 127.0.0.1:9876 and stream to it
    --rerun serve [[HOST:]PORT]        host a gRPC server, loopback 127.0.0.1:9876 by default
    --rerun connect URL                stream to a viewer, e.g. rerun+http://127.0.0.1:9876/proxy
    --rerun save FILE.rrd              write an .rrd file
    --rerun-save FILE.rrd              the same as ``--rerun save FILE.rrd``
    --rerun-web-port PORT              with serve: also host the web viewer (same address)

``MODE=ARG`` works as well as ``MODE ARG`` (use it when positionals follow the option).

Everything listens on loopback unless the user names another address. Two kinds of
failure: a value that cannot work (a bad URL, a port in use) is a ``SinkError``, found by
``check_sinks`` before anything starts; Rerun failing to start or keep up a sink is a
``DashboardError`` (what failed, why, and which ``--rerun`` to use instead).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from rig.errors import EXIT_FAILURE, EXIT_USAGE, RigError

KINDS = ("off", "spawn", "serve", "connect", "save")
DEFAULT_PORT = 9876
DEFAULT_HOST = "127.0.0.1"
URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
#: How long a spawned viewer or a web viewer may take to listen (s).
START_TIMEOUT_S = 15.0
#: How long a stopped child may take to exit before it is killed (s).
STOP_TIMEOUT_S = 5.0
_UNIX_DESKTOPS = ("linux", "freebsd", "openbsd", "netbsd", "dragonfly")


class SinkError(RigError, ValueError):
    """A --rerun value that cannot be used, with what to type instead."""

    exit_status = EXIT_USAGE


class DashboardError(RigError, RuntimeError):
    """Rerun could not start, or keep up, the dashboard: what failed, why (one line), and
    which ``--rerun`` to use instead."""

    def __init__(self, what: str, reason: str, instead: str):
        self.what = what
        self.reason = one_line(reason)
        self.instead = instead
        super().__init__(f"{what} ({self.reason}): use {instead}", EXIT_FAILURE)


def one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class Sink:
    kind: str
    arg: str | None = None


def _host_port(arg: str | None, kind: str = "serve") -> tuple[str, int]:
    if not arg:
        return DEFAULT_HOST, DEFAULT_PORT
    host, _, port = arg.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        msg = f"--rerun {kind} {arg!r}: expected [HOST:]PORT, e.g. 127.0.0.1:9876"
        raise SinkError(msg) from None
    if not 0 < number < 65536:
        raise SinkError(f"--rerun {kind} {arg!r}: the port is 1 to 65535")
    return host.strip("[]") or DEFAULT_HOST, number


def _connect_host(host: str) -> str:
    """Where to reach a server bound to ``host`` from this machine."""
    return DEFAULT_HOST if host in ("0.0.0.0", "::", "") else host


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def alternatives(spec: SinkSpec, failed: str | None = None) -> str:
    """The ``--rerun`` choices to suggest when the dashboard fails: the local ones the
    session does not use already (``failed`` is the kind that failed, if known)."""
    used = {s.kind for s in spec.sinks} | ({failed} if failed else set())
    options = [("serve", "--rerun serve"), ("save", "--rerun save FILE.rrd")]
    left = [text for kind, text in options if kind not in used]
    return " or ".join(left) if left else "--rerun off"


@dataclass(frozen=True)
class SinkSpec:
    """The chosen sinks; empty means off."""

    sinks: tuple[Sink, ...] = ()
    web_port: int | None = None
    """With a serve sink: also host the web viewer on this port (0: any free port)."""

    @property
    def enabled(self) -> bool:
        return bool(self.sinks)

    @classmethod
    def off(cls) -> SinkSpec:
        return cls()

    @classmethod
    def parse(cls, values: list[list[str]] | list[str], web_port: int | None = None) -> SinkSpec:
        """From the ``--rerun`` values: a list of [MODE, ARG?] lists or of "MODE[=ARG]" strings."""
        sinks: list[Sink] = []
        for v in values:
            tokens = [v] if isinstance(v, str) else list(v)
            if len(tokens) == 1 and "=" in tokens[0]:
                tokens = tokens[0].split("=", 1)
            kind, args = tokens[0], tokens[1:]
            if kind not in KINDS:
                raise SinkError(f"--rerun {kind!r}: choose one of {', '.join(KINDS)}")
            if len(args) > 1:
                raise SinkError(f"--rerun {kind}: takes at most one value, got {' '.join(args)}")
            arg = args[0] if args else None
            if kind in ("connect", "save") and arg is None:
                url = "a URL (rerun+http://127.0.0.1:9876/proxy)"
                need = url if kind == "connect" else "FILE.rrd"
                raise SinkError(f"--rerun {kind}: needs {need}")
            if kind == "off" and arg is not None:
                raise SinkError("--rerun off: takes no value")
            if kind in ("spawn", "serve"):
                _host_port(arg, kind)
            if kind == "connect" and not (
                arg.startswith(URL_SCHEMES) and arg.rstrip("/").endswith("/proxy")
            ):
                raise SinkError(
                    f"--rerun connect {arg!r}: expected rerun+http://HOST:PORT/proxy "
                    "(or rerun:// or rerun+https://)"
                )
            sinks.append(Sink(kind, arg))
        if any(s.kind == "off" for s in sinks):
            if len(sinks) > 1:
                raise SinkError("--rerun off: cannot be combined with other sinks")
            return cls(web_port=None)
        if len(set(sinks)) != len(sinks):
            raise SinkError("--rerun: the same sink is given twice")
        if web_port is not None and not any(s.kind == "serve" for s in sinks):
            raise SinkError("--rerun-web-port: needs --rerun serve")
        if web_port is not None and not 0 <= web_port < 65536:
            raise SinkError(f"--rerun-web-port {web_port}: the port is 0 to 65535")
        return cls(sinks=tuple(sinks), web_port=web_port)

    @property
    def serve_address(self) -> tuple[str, int] | None:
        for s in self.sinks:
            if s.kind == "serve":
                return _host_port(s.arg)
        return None

    @property
    def serve_url(self) -> str | None:
        """The gRPC URL a viewer connects to when serving."""
        addr = self.serve_address
        return None if addr is None else f"rerun+http://{_url_host(addr[0])}:{addr[1]}/proxy"

    @property
    def spawn_address(self) -> tuple[str, int] | None:
        """Where a spawned viewer listens (loopback unless the user named a host)."""
        for s in self.sinks:
            if s.kind == "spawn":
                return _host_port(s.arg, "spawn")
        return None

    @property
    def save_path(self) -> Path | None:
        for s in self.sinks:
            if s.kind == "save":
                return Path(s.arg or "")
        return None

    def describe(self) -> str:
        return ", ".join(f"{s.kind} {s.arg}" if s.arg else s.kind for s in self.sinks) or "off"


def add_arguments(parser: argparse.ArgumentParser, default: str = "off") -> None:
    """Add --rerun, --rerun-save and --rerun-web-port to a command's parser."""
    parser.add_argument(
        "--rerun",
        action="append",
        nargs="+",
        metavar=("MODE", "ARG"),
        help=(
            "live dashboard: off | spawn [[HOST:]PORT] | serve [[HOST:]PORT] (both "
            "127.0.0.1:9876) | connect URL | save FILE.rrd; repeat to combine (e.g. serve and "
            f"save); default {default}"
        ),
    )
    parser.add_argument("--rerun-save", metavar="FILE.rrd", help="also save the dashboard")
    parser.add_argument(
        "--rerun-web-port", type=int, metavar="PORT", help="with serve: also host the web viewer"
    )
    parser.set_defaults(rerun_default=default)


def from_args(args: argparse.Namespace) -> SinkSpec:
    """The SinkSpec of parsed arguments (see add_arguments)."""
    values: list[Any] = list(getattr(args, "rerun", None) or [])
    save = getattr(args, "rerun_save", None)
    if not values and save is None:
        values = [[getattr(args, "rerun_default", "off")]]
    if save is not None:
        values = [v for v in values if v != ["off"]] + [["save", save]]
    return SinkSpec.parse(values, web_port=getattr(args, "rerun_web_port", None))


# --- checks before anything starts -------------------------------------------------------


def check_sinks(spec: SinkSpec) -> None:
    """Raise SinkError for what cannot work whatever Rerun does: a serve or web port in
    use, an unknown host, a save path that is a directory. Starts nothing."""
    addr = spec.serve_address
    spawn = spec.spawn_address
    if addr is not None and spawn is not None and addr[1] == spawn[1]:
        raise SinkError(
            f"--rerun spawn and --rerun serve both use port {addr[1]}: give one of them "
            "another, e.g. --rerun spawn 9877"
        )
    if addr is not None:
        check_free(*addr)
        if spec.web_port:
            check_free(addr[0], spec.web_port, option="--rerun-web-port")
    path = spec.save_path
    if path is not None:
        if path.is_dir():
            raise SinkError(f"--rerun save {path}: is a directory; give a FILE.rrd")
        parent = next((p for p in path.absolute().parents if p.exists()), None)
        if parent is not None and not parent.is_dir():
            raise SinkError(f"--rerun save {path}: {parent} is not a directory")


def check_free(host: str, port: int, option: str = "--rerun serve") -> None:
    """Raise SinkError unless ``host:port`` can be bound now (Rerun's server only logs it)."""
    again = f"{option} {host}:PORT" if option == "--rerun serve" else f"{option} PORT"
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as e:
        raise SinkError(f"{option} {host}:{port}: unknown host ({e.strerror})") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as sock:
        if hasattr(socket, "SO_REUSEADDR") and sys.platform != "win32":
            # as the server binds (a socket in TIME_WAIT does not block it; a listener does)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(addr)
        except OSError as e:
            if e.errno in (errno.EADDRINUSE, getattr(errno, "WSAEADDRINUSE", -1)):
                msg = f"port {port} on {host} is in use: pick another with {again}"
            else:
                msg = f"cannot serve on {host}:{port} ({e.strerror or e}): pick another address"
            raise SinkError(msg) from None


def display_problem() -> str | None:
    """Why a native viewer cannot open a window here (None if it may): on Linux and the
    BSDs, neither X11 nor Wayland named in the environment."""
    if not sys.platform.startswith(_UNIX_DESKTOPS):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return "no display: DISPLAY and WAYLAND_DISPLAY are unset"


SPAWN_FAILED = "cannot start the Rerun viewer"
SPAWN_INSTEAD = "--rerun serve or --rerun save FILE.rrd"


def preflight(spec: SinkSpec) -> None:
    """Raise DashboardError for a sink that is sure to fail here, before Rerun is even
    imported: a native viewer without a display."""
    if spec.spawn_address is not None:
        problem = display_problem()
        if problem is not None:
            raise DashboardError(SPAWN_FAILED, problem, SPAWN_INSTEAD)


def listening(host: str, port: int, timeout_s: float = 0.2) -> bool:
    """Whether something accepts TCP connections on ``host:port``."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def import_rerun() -> Any:
    """The ``rerun`` module. Imported with Rust's log off unless RUST_LOG is set: a sink in
    trouble would print Rerun's own multi-line log on our stderr, where the dashboard says
    it in one line (RUST_LOG=warn brings that log back)."""
    if "rerun" in sys.modules:
        return sys.modules["rerun"]
    quiet = "RUST_LOG" not in os.environ
    if quiet:
        os.environ["RUST_LOG"] = "off"
    try:
        import rerun
    finally:
        if quiet:
            os.environ.pop("RUST_LOG", None)
    return rerun


# --- child processes ----------------------------------------------------------------------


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


def _start_child(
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


def spawn_viewer(host: str, port: int, timeout_s: float = START_TIMEOUT_S) -> Child | None:
    """Start a native viewer listening on ``host:port`` and wait until it listens; None
    when a viewer listens there already (it is streamed to, as rr.spawn does).

    Raises DashboardError when it cannot: no display, no rerun command, or a viewer that
    exits (e.g. it cannot open a window) or does not listen within ``timeout_s``."""
    what, instead = SPAWN_FAILED, SPAWN_INSTEAD
    preflight(SinkSpec((Sink("spawn"),)))
    target = _connect_host(host)
    if listening(target, port):
        return None
    exe = viewer_executable()
    if exe is None:
        raise DashboardError(what, "no rerun command next to this Python or on PATH", instead)
    try:
        # as rr.spawn starts it: an app, not a first run (no analytics prompt)
        cmd = viewer_command(exe, host, port)
        child = _start_child("Rerun viewer", cmd, keep=True, env={"RERUN_APP_ONLY": "true"})
    except OSError as e:
        raise DashboardError(what, f"{exe}: {e.strerror or e}", instead) from None
    try:
        wait_listening(child, target, port, timeout_s)
    except RuntimeError as e:
        child.stop()
        raise DashboardError(what, str(e), instead) from None
    return child


def web_viewer_command(grpc: tuple[str, int], web_port: int) -> tuple[list[str], str]:
    """The CLI hosting the web viewer for the gRPC server ``grpc``, bound to its host;
    and the page to open."""
    host, port = grpc
    url = f"rerun+http://{_url_host(host)}:{port}/proxy"
    exe = viewer_executable()
    cli = [str(exe)] if exe is not None else [sys.executable, "-m", "rerun_cli"]
    cmd = [*cli, "--serve-web", "--bind", host, "--web-viewer-port", str(web_port), url]
    return cmd, f"http://{_url_host(host)}:{web_port}/?url={url}"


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


# --- the open sinks -------------------------------------------------------------------------


@dataclass
class OpenSinks:
    """The Rerun sink objects of a spec, and the processes started for it."""

    sinks: list[Any] = field(default_factory=list)
    children: list[Child] = field(default_factory=list)
    web_url: str | None = None

    def exited(self) -> str | None:
        """Why the dashboard lost a process it started (None while all run)."""
        for c in self.children:
            if c.proc.poll() is not None:
                return c.exit_reason()
        return None

    def terminate(self) -> None:
        """Ask every process to stop, without waiting (``close`` reaps them)."""
        for c in self.children:
            c.terminate()

    def close(self, keep_viewer: bool = True) -> None:
        """Stop the processes (a spawned viewer stays up when ``keep_viewer``)."""
        children, self.children = self.children, []
        for c in children:
            if keep_viewer and c.keep and c.proc.poll() is None:
                c.release()
            else:
                c.stop()


def open_sinks(spec: SinkSpec, rr: Any, into: OpenSinks | None = None) -> OpenSinks:
    """Rerun sinks for ``spec``: spawn starts the viewer first, serve with a web port starts
    the web viewer. Raises DashboardError naming the sink that failed; what was started
    so far is in ``into`` (for the caller to stop)."""
    out = into if into is not None else OpenSinks()
    for s in spec.sinks:
        if s.kind == "spawn":
            host, port = _host_port(s.arg, "spawn")
            child = spawn_viewer(host, port)
            if child is not None:
                out.children.append(child)
            url = f"rerun+http://{_url_host(_connect_host(host))}:{port}/proxy"
            out.sinks.append(_sink(rr.GrpcSink, (url,), f"cannot stream to the viewer at {url}"))
        elif s.kind == "serve":
            host, port = _host_port(s.arg)
            sink = _sink(
                lambda h=host, p=port: rr.GrpcServerSink(bind_ip=h, port=p),
                (),
                f"cannot serve on {host}:{port}",
                alternatives(spec, "serve"),
            )
            out.sinks.append(sink)
        elif s.kind == "connect":
            out.sinks.append(_sink(rr.GrpcSink, (s.arg,), f"cannot stream to {s.arg}"))
        elif s.kind == "save":
            path = Path(s.arg or "")
            what = f"cannot write {path}"
            instead = "--rerun save with another FILE.rrd, or --rerun serve"
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise DashboardError(what, e.strerror or str(e), instead) from None
            out.sinks.append(_sink(rr.FileSink, (str(path),), what, instead))
    addr = spec.serve_address
    if spec.web_port is not None and addr is not None:
        cmd, out.web_url = web_viewer_command(addr, spec.web_port)
        what = "cannot start the web viewer"
        instead = f"--rerun serve without --rerun-web-port, then: rerun {spec.serve_url}"
        try:
            child = _start_child("web viewer", cmd)
        except OSError as e:
            raise DashboardError(what, e.strerror or str(e), instead) from None
        out.children.append(child)
        if spec.web_port:
            try:
                wait_listening(child, _connect_host(addr[0]), spec.web_port)
            except RuntimeError as e:
                raise DashboardError(what, str(e), instead) from None
    return out


def _sink(make: Any, args: tuple, what: str, instead: str | None = None) -> Any:
    try:
        return make(*args)
    except Exception as e:  # noqa: BLE001 (whatever Rerun raises, it is this sink that failed)
        text = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        raise DashboardError(what, text, instead or SPAWN_INSTEAD) from None
