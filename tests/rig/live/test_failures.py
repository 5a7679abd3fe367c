"""The dashboard cannot stop a session: Rerun failing at the start or in the middle of a
session on the virtual robot leaves a complete session, one line on stderr, and no
process the dashboard started."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rig.backends import VirtualBackend
from rig.live import LiveDashboard, SinkSpec
from rig.live.sinks import check_free
from rig.protocol import parse_protocol
from rig.runner import Operator, SessionRunner
from tests.rig.live.procs import descendants, free_port, use_fake_viewer

ROOT = Path(__file__).resolve().parents[3]

PROTOCOL = """
name: dashboard-failure
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 2, track_length_m: 4.0, step_timeout_s: 1.0, max_steps: 3}
conditions:
  list:
    - {m_c: 0.05, l_6: 0.17, label: walks}
repetitions: 3
order: sequential
seed: 3
launch: {spread: none}
"""
TRIALS = 3


def run_session(tmp_path: Path, dash: LiveDashboard) -> Path:
    """The protocol on the virtual robot, as ``rig run`` runs it (the dashboard closed
    at the end whatever happened)."""
    protocol = parse_protocol(PROTOCOL, file="test.yaml")
    d = tmp_path / "session"
    runner = SessionRunner(
        protocol,
        VirtualBackend(protocol),
        d,
        operator=Operator(auto=True),
        dashboard=dash,
        software_version="test",
    )
    try:
        runner.run()
    finally:
        dash.close()
    return d


def assert_complete(d: Path) -> None:
    with open(d / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["trial"] for r in rows] == [str(k) for k in range(1, TRIALS + 1)]
    assert all(r["outcome"] in ("success", "fall") for r in rows), rows
    for r in rows:
        assert (d / r["mcap"]).stat().st_size > 10_000, r["mcap"]


def wait_gone(timeout_s: float = 10.0) -> dict[int, str]:
    """The processes left below this one once they have had ``timeout_s`` to go (a
    stopped process group takes a moment to die; none should be left at all)."""
    t_end = time.monotonic() + timeout_s
    left = descendants()
    while left and time.monotonic() < t_end:
        time.sleep(0.05)
        left = descendants()
    return left


def _raise(*a, **kw):
    raise RuntimeError("rerun broke")


def test_rerun_failing_at_the_start_after_starting_the_web_viewer(tmp_path, monkeypatch, capfd):
    import rerun as rr

    assert not descendants()
    grpc, web = free_port(), free_port()
    monkeypatch.setattr(rr.RecordingStream, "send_blueprint", _raise)
    spec = SinkSpec.parse([["serve", f"127.0.0.1:{grpc}"]], web_port=web)
    dash = LiveDashboard(spec)
    assert not dash.enabled
    assert not wait_gone()  # the web viewer it had started is stopped at once
    d = run_session(tmp_path, dash)
    assert_complete(d)
    err = capfd.readouterr().err.splitlines()
    assert err == [
        "dashboard off: Rerun failed to start (RuntimeError: rerun broke); the session goes "
        "on without it; use --rerun save FILE.rrd"
    ]
    check_free("127.0.0.1", grpc)  # the gRPC server is gone too
    check_free("127.0.0.1", web)


def test_rerun_failing_mid_session_stops_the_spawned_viewer(tmp_path, monkeypatch, capfd):
    import rerun as rr

    assert not descendants()
    use_fake_viewer(monkeypatch, tmp_path)
    port = free_port()
    real_send = rr.RecordingStream.send_columns
    broken = []

    def send_columns(self, *a, **kw):
        if broken:
            raise RuntimeError("rerun broke")
        return real_send(self, *a, **kw)

    monkeypatch.setattr(rr.RecordingStream, "send_columns", send_columns)
    ended = []
    real_end = LiveDashboard.end

    def end(self, result):
        ended.append(result)
        broken.append(True)  # from the second trial on, Rerun raises
        real_end(self, result)

    monkeypatch.setattr(LiveDashboard, "end", end)
    dash = LiveDashboard(SinkSpec.parse([["spawn", str(port)], ["save", str(tmp_path / "a.rrd")]]))
    assert dash.enabled and len(descendants()) >= 1  # the viewer runs
    d = run_session(tmp_path, dash)
    assert_complete(d)
    assert len(ended) == TRIALS
    assert dash.stopped == "RuntimeError: rerun broke"
    assert not wait_gone(), "the spawned viewer is still running"
    err = capfd.readouterr().err.splitlines()
    assert err == [
        "dashboard stopped: RuntimeError: rerun broke; the session goes on without it; "
        "use --rerun serve"
    ]


def test_a_viewer_that_exits_mid_session_stops_the_dashboard_in_one_line(
    tmp_path, monkeypatch, capfd
):
    """The native viewer listens before it opens its window, so one that cannot open it
    exits after the start: the dashboard notices and the session goes on."""
    assert not descendants()
    use_fake_viewer(monkeypatch, tmp_path)
    port = free_port()
    dash = LiveDashboard(SinkSpec.parse([["spawn", str(port)]]))
    [child] = dash._open.children
    child.proc.terminate()  # as if its window could not open
    d = run_session(tmp_path, dash)
    assert_complete(d)
    assert dash.stopped is not None and dash.stopped.startswith("the Rerun viewer exited")
    assert not wait_gone()
    [line] = capfd.readouterr().err.splitlines()
    assert line.startswith("dashboard stopped: the Rerun viewer exited with ")
    assert line.endswith(
        "; the session goes on without it; use --rerun serve or --rerun save FILE.rrd"
    )
    assert "rust log line" not in line


def test_rig_run_without_a_display_runs_the_session_without_the_dashboard(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    (tmp_path / "p.yaml").write_text(PROTOCOL)
    cmd = [sys.executable, "-m", "rig.cli", "run", str(tmp_path / "p.yaml")]
    cmd += ["--out", str(tmp_path / "logs"), "--rerun", "spawn"]
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert_complete(Path(out.stdout.strip().splitlines()[-1]))
    off = [ln for ln in out.stderr.splitlines() if "dashboard off" in ln]
    assert off == [
        "dashboard off: cannot start the Rerun viewer (no display: DISPLAY and WAYLAND_DISPLAY "
        "are unset); the session goes on without it; use --rerun serve or --rerun save FILE.rrd"
    ]
    assert "Error" not in out.stderr and "WARN" not in out.stderr


@pytest.fixture(autouse=True)
def _no_leftovers():
    yield
    left = wait_gone()
    for pid in left:  # do not leak into the other tests (the test has failed already)
        os.kill(pid, signal.SIGKILL)
