"""End to end: a session on the virtual robot, whose true success probability the model
knows, and the report's interval for the observed rate covers it."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from rig.report import ReportOptions, make_report
from tests.rig.report_fixtures import record_virtual_session

# the wide launch spread puts the success probability near one half (about 0.55), where a
# rate is least certain; the virtual robot's imperfections are off, so it is the model's
PROTOCOL = """
name: known-p
robot: {preset: model2}
success: {min_steps: 8, track_length_m: 10.0, step_timeout_s: 1.5, max_steps: 8}
conditions:
  list:
    - {m_c: 0.05, l_6: 0.17, theta_c: 1.18}
repetitions: 40
order: sequential
seed: 11
launch: {spread: wide}
model: {trials: 1000}
virtual:
  length_noise_m: 0.0
  angle_noise_rad: 0.0
  rate_noise_rad_s: 0.0
  force_limit_n: 1.0e6
  actuator_bandwidth_hz: 1.0e9
  can_latency_s: 0.0
  switch_bounces: 0
  clock_drift_ppm: 0.0
"""


@pytest.mark.slow
def test_report_interval_covers_the_models_success_probability(tmp_path: Path) -> None:
    d = record_virtual_session(PROTOCOL, tmp_path / "session", "known-p.yaml")
    make_report(d, ReportOptions(cache_dir=tmp_path / "cache", show_progress=False))
    with open(d / "report" / "conditions.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert int(row["trials"]) == 40
    k = int(row["successes"])
    assert 5 < k < 35  # not a degenerate rate: the test could fail
    p_model = float(row["model_p"])
    assert 0.4 < p_model < 0.7
    assert float(row["ci_low"]) <= p_model <= float(row["ci_high"])
    assert row["verdict"] != "differs"  # 40 trials: not rejected (equivalence needs more)
