"""The walker's parameters from heel strikes (``rig.walker_fit``, ``sim_model.strike_map``):
the strike reconstruction gives the model's own impact, a foot radius the strikes were
made with is recovered inside its interval, and what they cannot tell apart is said so.

The strikes here are the model's own (its limit cycle's pre-impact state, scattered, and
the impact law's rates after it, carried through held forces, plus noise), so those test
the estimator. The last ones test it on a virtual robot's log (``rig calibrate --fit R``):
its strikes measured from sampled rates through the default 80 Hz actuator lag.
"""

from __future__ import annotations

import numpy as np
import pytest

from rig.strikes import StrikeSample, strike_row
from rig.walker_fit import RANGES, check_names, fit_walker, strike_log_likelihood
from sim_model.dynamics import impact
from sim_model.gait import find_limit_cycle
from sim_model.params import MODEL2
from sim_model.strike_map import rates_after, rates_after_held

TRUE_R = 0.46
NOISE = 0.02  # rad/s: a per-step disturbance plus the gyro's share


@pytest.fixture(scope="module")
def cycle():
    return find_limit_cycle(MODEL2.replace(R_m=TRUE_R))


def _row(q, qd) -> np.ndarray:
    return np.array([q[2], q[6], q[3], q[7], qd[2], qd[6], qd[7]])


def test_a_strike_rebuilt_from_its_angles_lengths_and_rates_has_the_models_impact(cycle):
    """Translation invariance and the constraints: the measured quantities alone (no
    foot position) give the impact the model computed from its full state."""
    walker = MODEL2.replace(R_m=TRUE_R)
    q, qd = cycle.step.q_minus, cycle.step.qd_minus
    got = rates_after(_row(q, qd)[None, :], walker.to_array(), False)[0]
    want = impact(q, qd, walker.to_array(), 0.0)
    np.testing.assert_allclose(got, [want[6], want[2]], atol=1e-9)
    np.testing.assert_allclose(got, [cycle.step.qd_plus[6], cycle.step.qd_plus[2]], atol=1e-9)


#: The samples after each strike: 1 ms apart, the impact half a sample before the first;
#: the forces the board held over each (N, new stance then new swing).
TIMES = np.arange(5) * 1e-3 + 5e-4
FORCES = np.array([[40.0, -10.0], [25.0, -5.0], [15.0, 0.0], [10.0, 2.0], [8.0, 3.0]])


def _strikes(cycle, n: int, seed: int = 3) -> list[StrikeSample]:
    """The model's own strikes: the impact, then its dynamics under held forces, read at
    five samples with noise (``NOISE`` on their mean)."""
    rng = np.random.default_rng(seed)
    base = _row(cycle.step.q_minus, cycle.step.qd_minus)
    rows = base + rng.normal(0.0, [0.01, 0.01, 0.0, 0.002, 0.1, 0.2, 0.02], (n, 7))
    p = MODEL2.replace(R_m=TRUE_R).to_array()
    after = rates_after(rows, p, False)
    times, forces = np.tile(TIMES, (n, 1)), np.tile(FORCES, (n, 1, 1))
    held = rates_after_held(rows, times, forces, p, False)
    held = held + rng.normal(0.0, NOISE * np.sqrt(len(TIMES)), held.shape)
    return [
        StrikeSample(
            trial=k // 8 + 1, condition=1, step_index=k % 8,
            theta_rad=(r[0], r[1]), length_m=(r[2], r[3]), rate_before_rad_s=(r[4], r[5]),
            landing_length_rate_m_s=r[6], rate_after_rad_s=(a[0], a[1]), noise_var=0.0,
            after_times_s=tuple(TIMES), after_forces_n=tuple(map(tuple, FORCES)),
            after_rates_rad_s=tuple(map(tuple, h)),
        )
        for k, (r, a, h) in enumerate(zip(rows, after, held, strict=True))
    ]  # fmt: skip


NOMINAL = {"R_m": 0.50, "l_4_m": 0.30, "l_5_m": 0.03, "m_2_kg": 1.55}


def _ll(samples):
    return strike_log_likelihood(samples, lambda v: {1: MODEL2.replace(**v)})


def test_the_foot_radius_is_recovered_inside_its_interval_and_the_nominal_outside(cycle):
    samples = _strikes(cycle, 160)
    fit = fit_walker(("R",), NOMINAL, _ll(samples))
    r = fit.parameters["R"]
    assert r.field == "R_m" and r.nominal == 0.50
    assert r.ci_low <= TRUE_R <= r.ci_high and r.pinned, r
    assert r.ci_high < 0.50  # the drawing's 0.5 m is rejected
    assert fit.log_likelihood > fit.nominal_log_likelihood + 10
    # the estimate is the likelihood's maximum: both neighbours are lower
    ll = _ll(samples)
    for dr in (-0.002, 0.002):
        assert ll({"R_m": r.estimate + dr}) < fit.log_likelihood


def test_a_parameter_the_strikes_cannot_tell_apart_is_not_pinned_down(cycle):
    """m_2 and R change the impact nearly alike at these states; fitted together from
    few strikes, m_2's interval spans its range's end instead of a confident number."""
    fit = fit_walker(("R", "m_2"), NOMINAL, _ll(_strikes(cycle, 40)))
    m2 = fit.parameters["m_2"]
    lo, hi = RANGES["m_2"][1]
    assert not m2.pinned and (m2.ci_low == lo or m2.ci_high == hi), m2


def test_a_parameter_the_conditions_set_cannot_be_fitted():
    assert "conditions set R_m" in check_names(["R"], {"R_m", "l_6_m"})
    assert check_names(["R", "m_2"], {"l_6_m"}) is None


def test_strike_rows_follow_the_compiled_column_order():
    s = StrikeSample(1, 1, 0, (0.1, -0.2), (0.42, 0.41), (1.3, 0.6), 0.18, (1.2, 0.5), 0.0)
    np.testing.assert_array_equal(strike_row(s), [0.1, -0.2, 0.42, 0.41, 1.3, 0.6, 0.18])


# --- on a virtual robot: the strikes as its log shows them -----------------------------

#: Model 2 on a virtual robot whose feet are 0.46 m, not the drawing's 0.5 m, under the
#: default realism (sensor noise, the 80 Hz actuator lag, the heel switch's debounce);
#: a small launch scatter, so that every trial walks its 8 steps: 48 strikes.
RADIUS_PROTOCOL = """
name: radius
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5, max_steps: 8}
conditions:
  grid: {l_6: [0.17]}
repetitions: 6
order: sequential
seed: 11
launch: {spread: small}
model: {trials: 20}
virtual:
  truth:
    R: 0.46
"""


@pytest.fixture(scope="module")
def radius_session(tmp_path_factory):
    from tests.rig.report_fixtures import record_virtual_session

    d = tmp_path_factory.mktemp("radius") / "session"
    return record_virtual_session(RADIUS_PROTOCOL, d, "radius.yaml")


@pytest.fixture(scope="module")
def radius_fit(radius_session):
    from rig.calibrate import calibrate

    return calibrate([radius_session], ("R",))[0]


def test_a_virtual_robots_foot_radius_is_recovered_through_its_actuator_lag(radius_fit):
    """The rates after each strike predicted through the forces the board reported: the
    true 0.46 m inside the interval, the drawing's 0.5 m outside, with the 80 Hz lag
    that biases a line read off the same samples to 0.48."""
    r = radius_fit.parameters["R"]
    assert r.ci_low <= TRUE_R <= r.ci_high and r.pinned, r
    assert r.ci_high < 0.48 and r.nominal == 0.50, r
    assert radius_fit.n_strikes >= 40
    assert radius_fit.walker == {"R_m": r.estimate}
    assert radius_fit.launch is None and radius_fit.disturbance is None


def test_the_calibrated_protocol_predicts_with_the_fitted_radius(
    radius_session, radius_fit, tmp_path
):
    from rig.calibrate import calibrated_protocol, read_calibration, write_calibration
    from rig.session import load_session

    path = tmp_path / "calibration.yaml"
    write_calibration(path, radius_fit)
    assert read_calibration(path).walker == radius_fit.walker
    protocol = load_protocol_of(load_session(radius_session))
    calibrated, held = calibrated_protocol(protocol, path)
    assert held == ()
    for c in calibrated.conditions:
        assert calibrated.params_for(c).R_m == radius_fit.walker["R_m"]
        assert protocol.params_for(c).R_m == 0.50  # the protocol itself is unchanged
    assert calibrated.launch == protocol.launch  # a walker-only calibration


def load_protocol_of(session):
    from rig.calibrate import session_protocol

    return session_protocol(session)


def test_the_truth_is_never_read(radius_session, radius_fit, tmp_path):
    """The session without its virtual_truth.yaml calibrates to the same numbers."""
    import shutil

    from drivers.virtual.truth import TRUTH_FILE
    from rig.calibrate import calibrate

    bare = tmp_path / "bare"
    shutil.copytree(radius_session, bare)
    (bare / TRUTH_FILE).unlink()
    again = calibrate([bare], ("R",))[0]
    assert again.parameters == radius_fit.parameters


def test_a_quantity_the_strikes_cannot_pin_is_said_so_and_kept_nominal(radius_session):
    """m_2 beside R from 48 strikes: its interval reaches its range's end, it is not
    pinned, and the calibrated model keeps the nominal m_2 (R re-fitted with it)."""
    from rig.calibrate import calibrate

    cal = calibrate([radius_session], ("R", "m_2"))[0]
    m2, r = cal.parameters["m_2"], cal.parameters["R"]
    lo, hi = RANGES["m_2"][1]
    assert not m2.pinned and (m2.ci_low == lo or m2.ci_high == hi), m2
    assert r.pinned and r.ci_low <= TRUE_R <= r.ci_high, r
    assert set(cal.walker) == {"R_m"}
    assert abs(cal.walker["R_m"] - r.estimate) < 0.01


def test_the_counterweight_arms_angle_offset_is_fitted_and_said_not_pinned(radius_session):
    """The arms' mounting offset (added to every condition's theta_c) from the strikes:
    a counterweight of 0.05 kg moves the impact too little to pin it (on a robot with
    0.2 kg arms and a true 0.2 rad offset, 48 strikes gave 0.08 (-0.26..0.3), likewise
    not pinned). Said so; the calibrated model keeps the nominal 0."""
    from rig.calibrate import calibrate

    cal = calibrate([radius_session], ("theta_c_offset",))[0]
    off = cal.parameters["theta_c_offset"]
    lo, hi = RANGES["theta_c_offset"][1]
    assert not off.pinned and off.nominal == 0.0 and lo <= off.estimate <= hi, off
    assert off.ci_low == lo or off.ci_high == hi, off
    assert cal.walker == {}


def test_held_out_trials_are_not_used(radius_session):
    from rig.calibrate import CalibrationError, calibrate

    with pytest.raises(CalibrationError, match="only 0 measurable heel strikes"):
        calibrate([radius_session], ("R",), holdout=(1,))


def test_rig_calibrate_fit_r_in_json_and_a_bad_name_is_one_line(radius_session, capsys):
    import json

    from rig.cli import main

    assert main(["calibrate", str(radius_session), "--fit", "R", "--json", "--trials", "20",
                 "--workers", "1"]) == 0  # fmt: skip
    doc = json.loads(capsys.readouterr().out)
    r = doc["parameters"]["R"]
    assert set(r) >= {"estimate", "ci_low", "ci_high", "nominal"} and r["nominal"] == 0.5
    assert doc["walker"] == {"R_m": r["estimate"]} and doc["n_strikes"] >= 40
    assert main(["calibrate", str(radius_session), "--fit", "R,foot"]) == 2
    err = capsys.readouterr().err
    assert "--fit foot: not estimable yet; choose from launch, disturbance, actuator, R," in err
    assert err.count("\n") == 1, err


def test_the_held_prediction_starts_at_the_impact_and_follows_the_forces(cycle):
    """Right after the impact the predicted rates are the impact law's; over a few
    milliseconds under the forces the rates move, and other forces move them otherwise."""
    walker = MODEL2.replace(R_m=TRUE_R).to_array()
    row = _row(cycle.step.q_minus, cycle.step.qd_minus)[None, :]
    at_impact = rates_after(row, walker, False)[0]
    times = np.array([[1e-7, 5e-3]])
    held = rates_after_held(row, times, FORCES[None, :2], walker, False)[0]
    np.testing.assert_allclose(held[0], at_impact, atol=1e-5)
    assert np.abs(held[1] - at_impact).max() > 1e-3
    pushed = rates_after_held(row, times, FORCES[None, :2] + 100.0, walker, False)[0]
    assert np.abs(pushed[1] - held[1]).max() > 1e-3
