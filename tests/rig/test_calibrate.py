"""``rig calibrate`` recovers a virtual robot's hidden launch and per-step disturbance
from its recorded trials, and tells the impact laws apart by the heel strikes.

The session: Model 2 at two arm lengths, 20 trials each, on a virtual robot whose
operator launches with twice the nominal scatter and a bias, and whose every heel
strike changes the legs' rates a little (the truth, stored in virtual_truth.yaml, which
the calibration never reads). Condition 2 is held out of the fit. What a lab relies on:
every true value lies in its interval; the calibrated prediction for the held-out
condition agrees with what the robot did there while the nominal one does not; a
quantity the data cannot pin down is said to be so. A second, smaller session on a
robot whose impact keeps the landing leg's rate (and that has no disturbance) is told
apart from the model's locked impact by its strikes.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from drivers.virtual.truth import TRUTH_FILE
from rig.calibrate import (
    Calibration,
    CalibrationError,
    LaunchSample,
    calibrated_protocol,
    estimate_launch,
    profile_intervals,
    read_calibration,
    write_calibration,
)
from rig.cli import main
from rig.protocol import load_protocol
from sim_model.launch import SPREADS
from tests.rig.report_fixtures import record_virtual_session

TRUTH = {
    "sigma_theta_1_rad": 0.06, "sigma_dtheta_1_rad_s": 0.5, "sigma_dtheta_2_rad_s": 1.0,
    "mean_theta_1_rad": 0.02, "mean_dtheta_1_rad_s": 0.2, "mean_dtheta_2_rad_s": -0.3,
}  # fmt: skip
KICKS = {"sigma_dtheta_1_rad_s": 0.05, "sigma_dtheta_2_rad_s": 0.1}

PROTOCOL = f"""
name: recovery
robot: {{preset: model2}}
controller: {{A: 0.08, T_set: 0.55, rate_hz: 1000}}
success: {{min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5, max_steps: 8}}
conditions:
  grid: {{l_6: [0.17, 0.10]}}
repetitions: 20
order: sequential
seed: 11
launch: {{spread: nominal}}
model: {{trials: 1000}}
virtual:
  truth:
    launch: {json.dumps(TRUTH)}
    disturbance: {json.dumps(KICKS)}
"""


def _run(text: str, d: Path) -> Path:
    return record_virtual_session(text, d, "recovery.yaml")


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    return _run(PROTOCOL, tmp_path_factory.mktemp("cal") / "session")


#: The same robot, but its impact keeps the landing leg's telescopic rate; no
#: disturbance, a small launch scatter (most trials walk all 8 steps); 4 trials.
KEEP_PROTOCOL = (
    PROTOCOL.replace("repetitions: 20", "repetitions: 4")
    .replace("grid: {l_6: [0.17, 0.10]}", "grid: {l_6: [0.17]}")
    .replace("launch: {spread: nominal}", "launch: {spread: small}")
    .split("virtual:")[0]
    + "virtual:\n  truth:\n    impact_rule: keep_stance_rate\n"
)


@pytest.fixture(scope="module")
def keep_session(tmp_path_factory) -> Path:
    return _run(KEEP_PROTOCOL, tmp_path_factory.mktemp("cal") / "keep")


def _calibrate(capsys, *argv) -> dict:
    assert main(["calibrate", *argv, "--json", "--workers", "2"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def result(session, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("calout")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["calibrate", str(session), "--holdout", "2", "--json", "--workers", "2",
                   "--fit", "launch,disturbance", "-o", str(out / "calibration.yaml")])  # fmt: skip
    assert rc == 0
    doc = json.loads(buf.getvalue())
    doc["_file"] = str(out / "calibration.yaml")
    return doc


def test_every_true_launch_and_disturbance_value_is_inside_its_interval(result) -> None:
    assert result["method"].startswith("profile likelihood")
    assert result["n_launches"] == 20  # condition 2's 20 launches are held out
    for name, truth in TRUTH.items():
        p = result["parameters"][name]
        assert p["ci_low"] <= truth <= p["ci_high"], (name, truth, p)
    # every strike of condition 1's trials but a fall's last: 8 per success
    assert result["n_strikes"] >= 8 * sum(
        c["observed_successes"] for c in result["conditions"] if not c["held_out"]
    )
    for name, truth in KICKS.items():
        p = result["parameters"][f"kick_{name}"]
        assert p["ci_low"] <= truth <= p["ci_high"] and p["pinned"], (name, truth, p)
        assert result["disturbance"][name] == p["estimate"]
    # the strikes say the model's impact law (the robot's: lock) predicts them
    strikes = result["impact_rule_log_likelihood_strikes"]
    assert strikes["lock"] - strikes["keep_stance_rate"] > 20, strikes
    assert result["impact_rule"] == "lock"
    # the doubled scatter is pinned down and told apart from the nominal one
    for name in ("sigma_theta_1_rad", "sigma_dtheta_2_rad_s"):
        p = result["parameters"][name]
        assert p["pinned"] and p["ci_low"] > p["nominal"]


def test_the_held_out_condition_is_predicted_by_the_calibration_not_the_nominal_model(
    result,
) -> None:
    held = next(c for c in result["conditions"] if c["held_out"])
    assert held["condition"] == 2 and held["trials"] == 20
    lo, hi = held["observed_ci_low"], held["observed_ci_high"]
    assert lo <= held["calibrated_p"] <= hi, held
    assert not lo <= held["nominal_p"] <= hi, held
    assert result["log_likelihood"] > result["log_likelihood_nominal"]
    # the two impact laws compared by likelihood: the success rates' (each with the
    # calibrated launch and disturbance) plus the strikes'
    by_rule = result["impact_rule_log_likelihood"]
    outcomes = result["impact_rule_log_likelihood_outcomes"]
    strikes = result["impact_rule_log_likelihood_strikes"]
    assert set(by_rule) == set(outcomes) == set(strikes) == {"lock", "keep_stance_rate"}
    for rule in by_rule:
        assert by_rule[rule] == pytest.approx(outcomes[rule] + strikes[rule])
    told = abs(by_rule["lock"] - by_rule["keep_stance_rate"]) >= 3.841458820694124 / 2
    assert result["impact_rule_told_apart"] is told
    assert result["impact_rule"] == (max(by_rule, key=by_rule.get) if told else "lock")


def test_the_strikes_tell_a_robot_that_keeps_the_landing_rate_apart(keep_session, capsys):
    """A robot whose impact keeps the landing leg's rate: its strikes favour that law by
    far, the calibrated model predicts with it, and a robot without disturbances is
    estimated close to none (the method's own floor: about 0.015 rad/s)."""
    doc = _calibrate(capsys, str(keep_session), "--fit", "disturbance", "--trials", "200")
    strikes = doc["impact_rule_log_likelihood_strikes"]
    assert strikes["keep_stance_rate"] - strikes["lock"] > 20, strikes
    assert doc["impact_rule"] == "keep_stance_rate" and doc["impact_rule_told_apart"]
    assert doc["n_launches"] == 0 and doc["n_strikes"] >= 16
    for name in KICKS:
        assert doc["parameters"][f"kick_{name}"]["estimate"] < 0.03, doc["parameters"]


def test_the_truth_is_never_read(session, result, tmp_path, capsys) -> None:
    """The same session without its virtual_truth.yaml calibrates to the same numbers."""
    bare = tmp_path / "bare"
    shutil.copytree(session, bare)
    (bare / TRUTH_FILE).unlink()
    again = _calibrate(capsys, str(bare), "--holdout", "2", "--fit", "launch,disturbance")
    assert again["parameters"] == result["parameters"]
    assert [c["calibrated_p"] for c in again["conditions"]] == [
        c["calibrated_p"] for c in result["conditions"]
    ]


def test_predict_uses_the_calibration_file(result, capsys) -> None:
    protocol = Path(result["_file"]).parent / "recovery.yaml"
    protocol.write_text(PROTOCOL)
    assert main(["predict", str(protocol), "--calibration", result["_file"], "--json",
                 "--no-cache", "--workers", "2"]) == 0  # fmt: skip
    got = json.loads(capsys.readouterr().out)
    want = {c["condition"]: c["calibrated_p"] for c in result["conditions"]}
    assert {c["condition"]: c["p_success"] for c in got["conditions"]} == want
    # the same from the protocol's own model: {calibration: FILE}, relative to its folder
    named = protocol.with_name("named.yaml")
    own = "model: {trials: 1000, calibration: calibration.yaml}"
    named.write_text(PROTOCOL.replace("model: {trials: 1000}", own))
    assert main(["predict", str(named), "--json", "--no-cache", "--workers", "2"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert {c["condition"]: c["p_success"] for c in got["conditions"]} == want


def test_a_missing_calibration_file_is_a_protocol_problem(tmp_path, capsys) -> None:
    p = tmp_path / "p.yaml"
    p.write_text(PROTOCOL.replace("model: {trials: 1000}", "model: {calibration: nope.yaml}"))
    assert main(["validate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "model.calibration: nope.yaml: no such calibration file" in err


def test_a_few_launches_are_reported_as_not_pinned_down() -> None:
    """Six launches: every interval is as wide as the estimate or wider, said so."""
    rng = np.random.default_rng(3)
    nominal = SPREADS["nominal"]
    x = rng.normal(0.0, [0.03, 0.25, 0.5], size=(6, 3))
    _, est = estimate_launch([LaunchSample(i, 1, tuple(r)) for i, r in enumerate(x)], nominal)
    assert not any(e.pinned for e in est.values()), est
    for name in ("sigma_theta_1_rad", "sigma_dtheta_1_rad_s", "sigma_dtheta_2_rad_s"):
        assert est[name].ci_high - est[name].ci_low > est[name].estimate


def test_profile_interval_of_sigma_covers_at_its_level() -> None:
    """Over 400 Gaussian samples of 20, the sigma interval covers the truth 93-97 % of the
    time: a 95 % interval at the sample sizes a session has."""
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(400):
        _, (lo, hi) = profile_intervals(rng.normal(0.0, 2.0, 20))
        hits += lo <= 2.0 <= hi
    assert 0.93 <= hits / 400 <= 0.97, hits


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--fit", "friction"], "--fit friction: not estimable yet; choose from launch, "),
        (["--holdout", "9"], "--holdout 9: no such condition"),
    ],
)
def test_bad_requests_are_one_line(session, argv, needle, capsys) -> None:
    assert main(["calibrate", str(session), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err


def test_report_shows_both_models_and_marks_the_held_out_condition(session, result, tmp_path):
    out = tmp_path / "report"
    assert main(["report", str(session), "--calibration", result["_file"], "--out", str(out),
                 "--workers", "2"]) == 0  # fmt: skip
    md = (out / "report.md").read_text()
    section = md[md.index("## Nominal and calibrated model") :].split("\n## ")[0]
    rows = [r for r in section.splitlines() if r.startswith("| m_c=")]
    assert len(rows) == 2 and rows[1].rstrip().endswith("| held out |")
    for row, cond in zip(rows, result["conditions"], strict=True):
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[5] == f"{cond['calibrated_p']:.3f}"  # the same launches as calibrate's
        assert cells[4] == f"{cond['nominal_p']:.3f}"
    # the step counts' predictive check, against both models, held-out marked
    section = md[md.index("## Step counts against the model") :].split("\n## ")[0]
    rows = [r for r in section.splitlines() if r.startswith("| m_c=")]
    assert len(rows) == 2 and rows[1].rstrip().endswith("| held out |")
    for row, cond in zip(rows, result["conditions"], strict=True):
        cells = [c.strip() for c in row.strip("|").split("|")]
        counts = dict(pair.split(":") for pair in cells[1].split())
        assert sum(int(n) for n in counts.values()) == cond["trials"]
        assert int(counts.get("8", 0)) == cond["observed_successes"]
        for p in (cells[4], cells[6]):
            assert p == "<0.001" or 0.0 < float(p) <= 1.0


def test_a_fitted_actuator_lag_reaches_every_conditions_walker(tmp_path) -> None:
    """A calibration's actuator bandwidth (``rig.actuator_fit``) is written, read back and
    predicted with: every condition's WalkerParams.actuator_bandwidth_hz; inf (no lag)
    round-trips; a file without it leaves the protocol's walker as it was."""
    proto_path = tmp_path / "p.yaml"
    proto_path.write_text(PROTOCOL)
    protocol = load_protocol(proto_path)
    assert math.isinf(protocol.base_params().actuator_bandwidth_hz)
    for bw in (42.5, math.inf):
        path = tmp_path / f"cal{bw}.yaml"
        write_calibration(path, Calibration(["s"], ("actuator",), actuator_bandwidth_hz=bw))
        assert read_calibration(path).actuator_bandwidth_hz == bw
        out, held = calibrated_protocol(protocol, path)
        assert held == ()
        assert [out.params_for(c).actuator_bandwidth_hz for c in out.conditions] == [bw, bw]
        assert [out.params_for(c).l_6_m for c in out.conditions] == [0.17, 0.10]
    launch_only = tmp_path / "launch.yaml"
    write_calibration(launch_only, Calibration(["s"], ("launch",), launch=SPREADS["wide"]))
    assert read_calibration(launch_only).actuator_bandwidth_hz is None
    out, _ = calibrated_protocol(protocol, launch_only)
    assert out.robot_overrides == protocol.robot_overrides
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        launch_only.read_text().replace("actuator_bandwidth_hz: null", "actuator_bandwidth_hz: -3")
    )
    with pytest.raises(CalibrationError, match="actuator"):
        read_calibration(bad)
