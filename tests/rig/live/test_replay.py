import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rig.contact import ContactTracker
from rig.live import paths
from rig.live.dashboard import LiveDashboard
from rig.live.replay import replay, stream_trial
from rig.live.sinks import SinkSpec
from sim_model.params import MODEL1, MODEL2
from tests.rig.live.procs import descendants, free_port, use_fake_viewer
from tests.rig.live.rrd import row_counts, scalars, verify
from tests.rig.live.synthetic import stride_contacts, synthetic_trial

ROOT = Path(__file__).resolve().parents[3]

session = pytest.importorskip("rig.session")
recorder = pytest.importorskip("rig.trialfile")


def record(path, log):
    with recorder.TrialRecorder.open(path, log.info, {"software": "test"}) as rec:
        for f in log.frames:
            rec.frame(f)
        for s in log.states:
            rec.state(s)
        for c in log.commands:
            rec.command(c)
        by_index = {st.index: st for st in log.steps}
        for h in log.heel_strikes:
            rec.heel_strike(h)
            rec.step(dataclasses.replace(by_index[h.step_index], t_host_s=h.t_host_s))
        for e in log.events:
            rec.event(e)
        rec.finish(log.result)


@pytest.fixture(scope="module")
def trials():
    return [
        synthetic_trial(1, 6, t0_host_s=10.0, params=MODEL2, label="model2"),
        synthetic_trial(2, 4, t0_host_s=20.0, params=MODEL1, label="model1", outcome="fall"),
    ]


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory, trials):
    d = tmp_path_factory.mktemp("session")
    w = session.SessionWriter(d)
    w.write_session({"name": "replay-test"})
    for log in trials:
        path = w.prepare_trial_path(log.info.trial)
        record(path, log)
        w.append_trial(log.info, log.result, str(path.relative_to(d)))
    return d


def direct(path, trials):
    spec = SinkSpec.parse([["save", str(path)]])
    with LiveDashboard(spec) as dash:
        dash.begin_session("direct", ["model2", "model1"])
        for log in trials:
            stream_trial([dash], log, realtime=False, params=MODEL2 if log.info.m_c_kg else MODEL1)


def test_replaying_a_session_gives_the_same_series(tmp_path, session_dir, trials):
    a, b = tmp_path / "direct.rrd", tmp_path / "replay.rrd"
    direct(a, trials)
    assert replay([session_dir], SinkSpec.parse([["save", str(b)]]), realtime=False) == 2
    verify(b)
    ca, cb = row_counts(a), row_counts(b)
    for entity in (
        paths.angle(1),
        paths.angle(2),
        paths.length(1),
        paths.length_desired(2),
        paths.ANGLE_STRIKES,
        paths.leg_lines(1),
    ):
        assert cb[entity] == ca[entity] > 0, entity
        ta, va = scalars(a, entity) if entity.startswith("/series") else (0, 0)
        if entity.startswith("/series"):
            tb, vb = scalars(b, entity)
            np.testing.assert_allclose(tb, ta, atol=1e-6)
            np.testing.assert_allclose(vb, va, atol=1e-9)
    assert cb[paths.ANGLE_STRIKES] == sum(len(t.heel_strikes) for t in trials)
    assert cb[paths.TALLY_BARS] == cb[paths.TALLY_LABELS] == 1 + 2


def test_replaying_one_trial_file_in_real_time_keeps_pace(tmp_path, session_dir):
    f = session_dir / "trials" / "0002.mcap"
    t = time.monotonic()
    assert replay([f], SinkSpec.parse([["save", str(tmp_path / "one.rrd")]]), realtime=True) == 1
    assert time.monotonic() - t >= 4 * 0.5 - 0.05  # the trial lasted 2 s
    assert row_counts(tmp_path / "one.rrd")[paths.ANGLE_STRIKES] == 4


def test_contact_tracker_rebuilds_the_footholds(trials):
    log = trials[0]
    tr = ContactTracker(MODEL2.R_m)
    steps = {s.index: s for s in log.steps}
    strikes = iter(log.heel_strikes)
    nxt = next(strikes)
    got = []
    for s in log.states:
        while nxt is not None and nxt.t_host_s <= s.t_host_s:
            got.append(tr.strike(nxt.foot, steps[nxt.step_index].stride_m))
            nxt = next(strikes, None)
        tr.state(s)
    want = stride_contacts(log, MODEL2.R_m)[: len(got)]
    # the last sample before each strike is up to 1 ms (R * 2a / T * 1 ms = 0.5 mm) short
    np.testing.assert_allclose(np.diff(got, prepend=0.0), np.diff(want, prepend=0.0), atol=6e-4)


def test_replay_keeps_serving_and_shows_plain_progress_off_a_terminal(
    tmp_path, session_dir, capsys
):
    seen = []

    def keep(dash):
        seen.append(dash.enabled)

    out = tmp_path / "k.rrd"
    spec = SinkSpec.parse([["save", str(out)]])
    assert replay([session_dir], spec, realtime=False, keep_serving=keep, progress=True) == 2
    assert seen == [True]  # called once, with the dashboard still open
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        "replaying trial 1/2: model2 (trial 1, 3.0 s)",
        "replaying trial 2/2: model1 (trial 2, 2.0 s)",
    ]


def test_replay_spawn_without_a_display_fails_at_once_in_one_line(session_dir):
    """`rig replay`'s default --rerun spawn on a machine without a display: an error
    naming the sinks that work, within a moment, and no viewer output."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    t = time.monotonic()
    out = subprocess.run(
        [sys.executable, "-m", "rig.cli", "replay", str(session_dir)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    elapsed = time.monotonic() - t
    assert out.returncode == 1
    assert out.stderr.splitlines() == [
        "rig replay: error: cannot start the Rerun viewer (no display: DISPLAY and "
        "WAYLAND_DISPLAY are unset): use --rerun serve or --rerun save FILE.rrd"
    ]
    assert out.stdout == ""
    assert elapsed < 2.0, f"{elapsed:.2f} s"  # a generous bound: it fails before loading


def test_replay_into_a_viewer_that_exits_fails_in_one_line(
    session_dir, monkeypatch, tmp_path, capfd
):
    """The viewer listens, then cannot open its window and exits: the replay stops."""
    from rig.live import sinks, viewer
    from rig.live.sinks import DashboardError

    use_fake_viewer(monkeypatch, tmp_path)
    real = sinks.spawn_viewer

    def spawn_then_exit(host, port, timeout_s=viewer.START_TIMEOUT_S):
        child = real(host, port, timeout_s)
        child.proc.terminate()  # as a viewer without a window does, once it listens
        return child

    monkeypatch.setattr(sinks, "spawn_viewer", spawn_then_exit)
    spec = SinkSpec.parse([["spawn", str(free_port())]])
    with pytest.raises(DashboardError) as e:
        replay([session_dir], spec, realtime=True, progress=False)
    text = str(e.value)
    assert text.startswith("the dashboard stopped (the Rerun viewer exited with ")
    assert text.endswith("): use --rerun serve or --rerun save FILE.rrd")
    assert capfd.readouterr().err == ""  # the error is the caller's to print
    assert not descendants()
