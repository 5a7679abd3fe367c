"""``rig run --rerun save`` on the virtual robot, and ``rig replay`` of what it recorded."""

from __future__ import annotations

from pathlib import Path

from rig.cli import main
from rig.live import paths
from rig.session import load_session
from tests.rig.live.rrd import row_counts, verify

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
    # replayed from the MCAP files, the same markers and series
    again = tmp_path / "replay.rrd"
    assert main(["replay", str(session_dir), "--fast", "--rerun", "save", str(again)]) == 0
    verify(again)
    replayed = row_counts(again)
    assert replayed[paths.ANGLE_STRIKES] == strikes
    for leg in (1, 2):
        assert abs(replayed[paths.angle(leg)] - counts[paths.angle(leg)]) <= 2
