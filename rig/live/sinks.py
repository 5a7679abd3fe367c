"""Where the live dashboard's data goes: parsed from ``--rerun`` and turned into Rerun sinks.

CLI form (repeatable, so a live sink and a file combine)::

    --rerun off                        nothing (the default): every dashboard call is a no-op
    --rerun spawn [PORT]               start a native viewer (port 9876) and stream to it
    --rerun serve [[HOST:]PORT]        host a gRPC server, loopback 127.0.0.1:9876 by default
    --rerun connect URL                stream to a viewer, e.g. rerun+http://127.0.0.1:9876/proxy
    --rerun save FILE.rrd              write an .rrd file
    --rerun-save FILE.rrd              the same as ``--rerun save FILE.rrd``
    --rerun-web-port PORT              with serve: also host the web viewer (same address)

``MODE=ARG`` works as well as ``MODE ARG`` (use it when positionals follow the option).
"""

from __future__ import annotations

import argparse
import errno
import os
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

KINDS = ("off", "spawn", "serve", "connect", "save")
DEFAULT_PORT = 9876
DEFAULT_HOST = "127.0.0.1"


class SinkError(ValueError):
    """A --rerun value that cannot be used, with what to type instead."""


@dataclass(frozen=True)
class Sink:
    kind: str
    arg: str | None = None


def _host_port(arg: str | None) -> tuple[str, int]:
    if not arg:
        return DEFAULT_HOST, DEFAULT_PORT
    host, _, port = arg.rpartition(":")
    try:
        return host or DEFAULT_HOST, int(port)
    except ValueError:
        msg = f"--rerun serve {arg!r}: expected [HOST:]PORT, e.g. 127.0.0.1:9876"
        raise SinkError(msg) from None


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
            if kind == "spawn" and arg is not None and not arg.isdigit():
                raise SinkError(f"--rerun spawn {arg!r}: the value is a port number")
            if kind == "serve":
                _host_port(arg)
            sinks.append(Sink(kind, arg))
        if any(s.kind == "off" for s in sinks):
            if len(sinks) > 1:
                raise SinkError("--rerun off: cannot be combined with other sinks")
            return cls(web_port=None)
        if len(set(sinks)) != len(sinks):
            raise SinkError("--rerun: the same sink is given twice")
        if web_port is not None and not any(s.kind == "serve" for s in sinks):
            raise SinkError("--rerun-web-port: needs --rerun serve")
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
        return None if addr is None else f"rerun+http://{addr[0]}:{addr[1]}/proxy"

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
            "live dashboard: off | spawn [PORT] | serve [[HOST:]PORT] (127.0.0.1:9876) | "
            "connect URL | save FILE.rrd; repeat to combine (e.g. serve and save); "
            f"default {default}"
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


@dataclass
class OpenSinks:
    """The Rerun sink objects of a spec, plus the web viewer process it started (if any)."""

    sinks: list[Any] = field(default_factory=list)
    web_viewer: subprocess.Popen | None = None
    web_url: str | None = None

    def close(self) -> None:
        if self.web_viewer is not None:
            stop_web_viewer(self.web_viewer)
            self.web_viewer = None


def open_sinks(spec: SinkSpec, rec: Any) -> OpenSinks:
    """Rerun sinks for ``rec`` (a RecordingStream); spawn starts the viewer first."""
    import rerun as rr

    out = OpenSinks()
    for s in spec.sinks:
        if s.kind == "spawn":
            port = int(s.arg) if s.arg else DEFAULT_PORT
            spawn_viewer(rec, port)
            out.sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
        elif s.kind == "serve":
            host, port = _host_port(s.arg)
            check_free(host, port)
            out.sinks.append(rr.GrpcServerSink(bind_ip=host, port=port))
        elif s.kind == "connect":
            out.sinks.append(rr.GrpcSink(s.arg))
        elif s.kind == "save":
            path = Path(s.arg or "")
            path.parent.mkdir(parents=True, exist_ok=True)
            out.sinks.append(rr.FileSink(str(path)))
    if spec.web_port is not None and spec.serve_address is not None:
        out.web_viewer, out.web_url = start_web_viewer(spec.serve_address, spec.web_port)
    return out


def viewer_executable() -> Path | None:
    """This environment's ``rerun`` command (next to the Python running us), if any."""
    bindir = Path(sys.executable).parent
    for name in ("rerun", "rerun.exe"):
        if (bindir / name).is_file():
            return bindir / name
    return None


def spawn_viewer(rec: Any, port: int) -> None:
    """Start a native viewer on ``port`` (this environment's rerun, else rerun on PATH)."""
    import rerun as rr

    exe = viewer_executable()
    try:
        rr.spawn(
            port=port,
            connect=False,
            recording=rec,
            executable_path=str(exe) if exe is not None else None,
        )
    except (RuntimeError, OSError) as e:
        msg = (
            f"cannot start the Rerun viewer ({e}): use --rerun serve or --rerun save FILE, "
            "or put the rerun command on PATH"
        )
        raise SinkError(" ".join(msg.split())) from None


def check_free(host: str, port: int) -> None:
    """Raise SinkError unless ``host:port`` can be bound now (Rerun's server only logs it)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as e:
        raise SinkError(f"--rerun serve {host}:{port}: unknown host ({e.strerror})") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as sock:
        if hasattr(socket, "SO_REUSEADDR") and sys.platform != "win32":
            # as the server binds (a socket in TIME_WAIT does not block it; a listener does)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(addr)
        except OSError as e:
            if e.errno in (errno.EADDRINUSE, getattr(errno, "WSAEADDRINUSE", -1)):
                msg = (
                    f"port {port} on {host} is in use: pick another with --rerun serve {host}:PORT"
                )
            else:
                msg = f"cannot serve on {host}:{port} ({e.strerror or e}): pick another address"
            raise SinkError(msg) from None


def start_web_viewer(grpc: tuple[str, int], web_port: int) -> tuple[subprocess.Popen, str]:
    """Host Rerun's bundled web viewer on the gRPC server's address (so loopback stays
    loopback: rr.serve_web_viewer always binds 0.0.0.0), in a child process."""
    host, port = grpc
    url = f"rerun+http://{host}:{port}/proxy"
    cmd = [sys.executable, "-m", "rerun", "--serve-web", "--bind", host]
    cmd += ["--web-viewer-port", str(web_port), url]
    # its own process group: `python -m rerun` runs the viewer binary as a child, and
    # stopping must stop both
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    return proc, f"http://{host}:{web_port}/?url={url}"


def stop_web_viewer(proc: subprocess.Popen) -> None:
    """Stop a web viewer started by ``start_web_viewer``, children included."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5)
    except ProcessLookupError:
        pass
