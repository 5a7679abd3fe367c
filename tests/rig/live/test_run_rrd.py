"""``rig run --rerun save`` on the virtual robot, and ``rig replay`` of what it recorded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rig.cli import main
from rig.live import paths
from rig.session import load_session
from tests.rig.live.rrd import (
    component_rows,
    host_time_at_trial_starts,
    per_trial,
    row_counts,
    scalars,
    sent_times,
    verify,
)

ROOT = Path(__file__).resolve().parents[3]

PROTOCOL = """
name: rrd-test
robot: {preset: model2}
success: {min_steps: 4, track_length_m: 4.0, step_timeout_s: 1.0, max_steps: 6}
conditions:
  list:
    - {m_c: 0.05, l_6: 0.17}
    - {m_c: 1.0, l_6: 0.3}
repetitions: 1
seed: 5
launch: {spread: small}
"""

#: What the replay must reproduce value for value, on the trial_time timeline.
COMPARED = (
    *(paths.angle(leg) for leg in (1, 2)),
    *(paths.length(leg) for leg in (1, 2)),
    paths.ANGLE_STRIKES,
    paths.LENGTH_STRIKES,
)


def matched_fraction(live, again, t_tol=1e-6, v_tol=1e-9) -> float:
    """The share of the live samples the replay has at the same trial time (within
    ``t_tol``) with the same value (within ``v_tol``), trial by trial."""
    assert len(live) == len(again), f"{len(live)} live trials, {len(again)} replayed"
    total = matched = 0
    for (ta, va), (tb, vb) in zip(live, again, strict=True):
        total += max(len(ta), len(tb))
        if not len(ta) or not len(tb):
            continue
        j = np.clip(np.searchsorted(tb, ta - t_tol), 0, len(tb) - 1)
        same = (np.abs(tb[j] - ta) <= t_tol) & (np.abs(vb[j] - va) <= v_tol)
        matched += int(same.sum())
    return matched / total if total else 1.0


def test_a_recorded_run_has_one_marker_per_heel_strike_and_replays(tmp_path: Path, capsys):
    (tmp_path / "p.yaml").write_text(PROTOCOL)
    rrd = tmp_path / "run.rrd"
    args = ["run", str(tmp_path / "p.yaml"), "--out", str(tmp_path / "logs")]
    assert main([*args, "--rerun", "save", str(rrd)]) == 0
    session_dir = Path(capsys.readouterr().out.strip().splitlines()[-1])
    session = load_session(session_dir)
    strikes = sum(len(session.read(r).heel_strikes) for r in session.trials)
    assert strikes == sum(r.steps for r in session.trials) >= 6
    verify(rrd)
    counts = row_counts(rrd)
    assert counts[paths.ANGLE_STRIKES] == strikes
    assert counts[paths.leg_lines(1)] > 50 and counts[paths.angle(2)] > 500
    # replayed from the MCAP files: the same markers and series, value for value
    again = tmp_path / "replay.rrd"
    assert main(["replay", str(session_dir), "--fast", "--rerun", "save", str(again)]) == 0
    verify(again)
    replayed = row_counts(again)
    assert replayed[paths.ANGLE_STRIKES] == strikes
    for entity in COMPARED:
        live, rep = per_trial(rrd, entity), per_trial(again, entity)
        assert len(live) == len(session.trials), entity
        # both decimate by the samples' host time, so they keep the same samples; a
        # sample more or less at a chunk edge is tolerated, nothing else
        share = matched_fraction(live, rep)
        assert share >= 0.99, f"{entity}: {100 * share:.2f} % of the samples match"
        for (ta, _), (tb, _) in zip(live, rep, strict=True):
            assert abs(len(ta) - len(tb)) <= 1, entity


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory) -> tuple[Path, Path]:
    """``rig run protocols/demo.yaml --rerun save demo.rrd``: (the .rrd, the session)."""
    tmp = tmp_path_factory.mktemp("demo")
    rrd = tmp / "demo.rrd"
    args = ["run", str(ROOT / "protocols" / "demo.yaml"), "--out", str(tmp / "logs")]
    assert main([*args, "--rerun", "save", str(rrd)]) == 0
    return rrd, next((tmp / "logs").iterdir())


def test_the_demo_saved_with_rerun_save_passes_rerun_rrd_verify(demo_run):
    rrd, session_dir = demo_run
    verify(rrd)  # the locked CLI's `rerun rrd verify`
    trials = load_session(session_dir).trials
    assert len(trials) == 6
    assert row_counts(rrd)[paths.ANGLE_STRIKES] == sum(r.steps for r in trials)


def test_host_time_increases_across_the_trials_of_a_session(demo_run):
    """host_time is the duration since the session's first sample: trial after trial, it
    goes on, so trials are drawn after each other and not over each other."""
    rrd, session_dir = demo_run
    n = len(load_session(session_dir).trials)
    for entity in (paths.angle(1), paths.length_desired(2)):
        ends, begins = host_time_at_trial_starts(rrd, entity)
        assert len(begins) == n - 1, f"{entity}: {len(begins) + 1} trials seen, {n} run"
        back = int(np.count_nonzero(begins <= ends))
        assert back == 0, (
            f"{entity}: host_time goes back at {back} of {n - 1} trial starts "
            f"(e.g. {ends[0]:.3f} s -> {begins[0]:.3f} s)"
        )
        host, _ = sent_times(rrd, entity)
        assert int(np.count_nonzero(np.diff(host) < 0)) == 0, f"{entity}: not monotonic"


def test_the_virtual_robots_link_reads_healthy_against_the_dbc(demo_run):
    """The virtual robot's link is clean: every health window of every trial says so, in
    the light and in the table, with each periodic frame at its DBC rate; the tracking
    error is the controller's lag, a few mm, never the metres a mismatched pairing gives."""
    from rig.live import health

    rrd, session_dir = demo_run
    n = len(load_session(session_dir).trials)
    texts = [t[0] for t in component_rows(rrd, paths.CAN_LIGHT_TEXT, "Points2D:labels")]
    verdicts = [t for t in texts if not t.startswith("CAN: ")]
    assert len(texts) - len(verdicts) == 1 + n  # "waiting": the session, then each trial
    assert verdicts and set(verdicts) == {"CAN OK: 0 rejected, 0 heartbeats missed"}
    tables = [r[0] for r in component_rows(rrd, paths.CAN_STATUS, "TextDocument:text")]
    assert all(t.startswith("**0 rejected**") for t in tables if not t.startswith("CAN: "))
    rates = [k for k in row_counts(rrd) if k.startswith(paths.CAN_RATE + "/") and "limits" not in k]
    assert sorted(rates) == [
        f"{paths.CAN_RATE}/{k}"
        for k in ("rx_BOARD_STATE", "rx_HEARTBEAT", "rx_LEG_ANGLES", "tx_HOST_CMD")
    ]
    for entity in rates:
        _, v = scalars(rrd, entity)
        assert len(v) == len(verdicts), entity
        assert np.all((v >= health.RATE_LOW_FRACTION) & (v <= health.RATE_HIGH_FRACTION)), entity
    for leg in (1, 2):
        _, err_mm = scalars(rrd, paths.tracking(leg))
        assert len(err_mm) > 500 and 0.1 < np.abs(err_mm).max() < 50.0
