"""The walker's parameters from heel strikes (``rig.walker_fit``, ``sim_model.strike_map``):
the strike reconstruction gives the model's own impact, a foot radius the strikes were
made with is recovered inside its interval, and what they cannot tell apart is said so.

The strikes here are the model's own (its limit cycle's pre-impact state, scattered, and
the impact law's rates after it plus noise), so these test the estimator, not the
measurement of a strike from sampled rates (``rig.strikes``, tests/rig/test_calibrate.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from rig.strikes import StrikeSample, residuals, strike_row
from rig.walker_fit import RANGES, check_names, fit_walker, strike_log_likelihood
from sim_model.dynamics import impact
from sim_model.gait import find_limit_cycle
from sim_model.params import MODEL2
from sim_model.strike_map import rates_after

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


def _strikes(cycle, n: int, seed: int = 3) -> list[StrikeSample]:
    rng = np.random.default_rng(seed)
    base = _row(cycle.step.q_minus, cycle.step.qd_minus)
    rows = base + rng.normal(0.0, [0.01, 0.01, 0.0, 0.002, 0.1, 0.2, 0.02], (n, 7))
    after = rates_after(rows, MODEL2.replace(R_m=TRUE_R).to_array(), False)
    after = after + rng.normal(0.0, NOISE, after.shape)
    return [
        StrikeSample(
            trial=k // 8 + 1, condition=1, step_index=k % 8,
            theta_rad=(r[0], r[1]), length_m=(r[2], r[3]), rate_before_rad_s=(r[4], r[5]),
            landing_length_rate_m_s=r[6], rate_after_rad_s=(a[0], a[1]), noise_var=0.0,
        )
        for k, (r, a) in enumerate(zip(rows, after, strict=True))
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
    for dr in (-0.002, 0.002):
        moved = residuals(samples, {1: MODEL2.replace(R_m=r.estimate + dr)})
        assert moved.log_likelihood < fit.log_likelihood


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
