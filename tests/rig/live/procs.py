"""Child processes in the live-dashboard tests: a stand-in for the native viewer (no
display here) and the processes descending from the test's own (read from /proc)."""

from __future__ import annotations

import os
import socket
import sys
import textwrap
from pathlib import Path

#: A `rerun` stand-in: records its command line (one argument a line) in $FAKE_VIEWER_ARGV,
#: writes a few log lines on stderr, then either exits 1 before listening
#: (FAKE_VIEWER=exit), or becomes Rerun's own gRPC server (no window) on its --bind and
#: --port: a viewer without a display, that takes the data as one would.
FAKE_VIEWER = textwrap.dedent(
    """\
    #!{python}
    import os, sys
    args = sys.argv[1:]
    with open(os.environ["FAKE_VIEWER_ARGV"], "w") as f:
        f.write("\\n".join(args))
    print("INFO fake viewer: rust log line one", file=sys.stderr)
    print("WARN fake viewer: rust log line two", file=sys.stderr)
    sys.stderr.flush()
    if os.environ.get("FAKE_VIEWER") == "exit":
        print("Error: Failed to open connection to X server", file=sys.stderr)
        sys.exit(1)
    host, port = args[args.index("--bind") + 1], args[args.index("--port") + 1]
    rerun = {rerun!r}
    os.execv(rerun, [rerun, "--serve-grpc", "--bind", host, "--port", port])
    """
)


def fake_viewer(tmp_path: Path) -> tuple[Path, Path]:
    """(the executable, the file its command line lands in)."""
    exe = tmp_path / "fake-rerun"
    rerun = str(Path(sys.executable).parent / "rerun")
    exe.write_text(FAKE_VIEWER.format(python=sys.executable, rerun=rerun))
    exe.chmod(0o755)
    return exe, tmp_path / "fake-viewer-argv.txt"


def use_fake_viewer(monkeypatch, tmp_path: Path, mode: str = "listen") -> Path:
    """Make the dashboard spawn the stand-in (with a display named); returns the argv file."""
    from rig.live import viewer

    exe, argv = fake_viewer(tmp_path)
    monkeypatch.setattr(viewer, "viewer_executable", lambda: exe)
    monkeypatch.setenv("DISPLAY", ":fake")
    monkeypatch.setenv("FAKE_VIEWER_ARGV", str(argv))
    monkeypatch.setenv("FAKE_VIEWER", mode)
    return argv


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: Python's own helpers, started by a process pool elsewhere in the test session (the
#: resource tracker outlives the pool until the interpreter exits): never a child the
#: code under test left behind.
PYTHON_HELPERS = (
    "from multiprocessing.resource_tracker import",
    "from multiprocessing.forkserver import",
)


def descendants(pid: int | None = None) -> dict[int, str]:
    """Every live process below ``pid`` (default: this one), as pid -> command line;
    zombies count (a child not reaped is a child left). Python's multiprocessing helpers
    (``PYTHON_HELPERS``) are left out."""
    root = os.getpid() if pid is None else pid
    parent: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue  # gone meanwhile
        # "pid (comm) state ppid ...": comm may hold spaces and parentheses
        fields = stat[stat.rindex(")") + 2 :].split()
        parent[int(entry)] = int(fields[1])
    found: dict[int, str] = {}
    frontier = [root]
    while frontier:
        p = frontier.pop()
        for child, pp in parent.items():
            if pp == p and child not in found:
                try:
                    cmd = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ")
                except OSError:
                    cmd = b"?"
                found[child] = cmd.decode(errors="replace").strip() or "?"
                frontier.append(child)
    return {p: c for p, c in found.items() if not any(h in c for h in PYTHON_HELPERS)}
