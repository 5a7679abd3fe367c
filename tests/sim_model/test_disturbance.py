"""Per-step disturbances and the launch's mean offset (``sim_model.launch``).

Without a disturbance the model's falls happen at the launch (83-94 % of them); with
one, a walk can fall at any step. The tests check the law a kick must obey (the hip and
rolling constraints hold after it), that both paths (outcome and rtol 1e-9) apply the
same kicks, that a kick of zero changes nothing bit for bit, and what a disturbance does
to where the falls happen.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim_model.dynamics import constraint_jacobian
from sim_model.hybrid import GaitState, kick_rates, simulate, walk_outcomes
from sim_model.launch import SPREADS, LaunchDistribution, StepDisturbance
from sim_model.montecarlo import launch_centre, survival, trial_rng
from sim_model.params import MODEL2

KICKS = StepDisturbance(sigma_dtheta_1_rad_s=0.15, sigma_dtheta_2_rad_s=0.3)


def test_a_kick_keeps_the_hip_and_rolling_constraints() -> None:
    """kick_rates in full coordinates equals adding to GaitState's rates and rebuilding,
    and J qd = 0 still holds (the legs stay joined at the hip, the foot rolls)."""
    s = GaitState(-0.2, 0.42, 0.415, 1.27, 0.48, 0.48)
    q, qd = s.full_state(MODEL2, x0_m=0.3)
    kicked = kick_rates(q, qd, MODEL2, 0.2, -0.4)
    q2, want = dataclasses.replace(
        s, dtheta_1_rad_s=s.dtheta_1_rad_s + 0.2, dtheta_2_rad_s=s.dtheta_2_rad_s - 0.4
    ).full_state(MODEL2, x0_m=0.3)
    np.testing.assert_allclose(q2, q, atol=1e-15)
    np.testing.assert_allclose(kicked, want, atol=1e-12)
    J, _ = constraint_jacobian(q, kicked, MODEL2.to_array())
    assert np.abs(J @ kicked).max() < 1e-12


def test_zero_disturbance_changes_nothing() -> None:
    centre = launch_centre(MODEL2)
    a = survival(MODEL2, 6, 60, SPREADS["wide"], seed=4, workers=1, centre=centre)
    b = survival(MODEL2, 6, 60, SPREADS["wide"], seed=4, workers=1, centre=centre,
                 disturbance=StepDisturbance())  # fmt: skip
    assert np.array_equal(a.steps_reached, b.steps_reached)


def test_both_paths_apply_the_same_kicks() -> None:
    """The outcome path and simulate() at rtol 1e-9 walk the same disturbed trials."""
    centre = launch_centre(MODEL2)
    starts, kicks = [], []
    for i in range(40):
        rng = trial_rng(11, i)
        starts.append(SPREADS["nominal"].sample(centre, rng))
        kicks.append(KICKS.draw(rng, 8))
    fast = walk_outcomes(MODEL2, starts, 8, kicks=np.array(kicks))
    exact = [simulate(MODEL2, s, 8, kicks=k).n_steps for s, k in zip(starts, kicks, strict=True)]
    agree = np.mean(np.array(exact) == fast.steps)
    assert agree >= 0.95, f"{agree:.0%} of 40 disturbed launches agree"
    assert len(set(exact)) > 1, "the disturbance should fell some walks"


def test_disturbances_move_falls_past_the_launch() -> None:
    """Undisturbed, nearly every fall comes at the first steps; disturbed, walks that
    survived the launch still fall, and success drops."""
    centre = launch_centre(MODEL2)
    quiet = survival(MODEL2, 12, 300, SPREADS["small"], seed=2, workers=1, centre=centre)
    rough = survival(MODEL2, 12, 300, SPREADS["small"], seed=2, workers=1, centre=centre,
                     disturbance=KICKS)  # fmt: skip
    late = lambda r: int(np.sum((r.steps_reached >= 2) & (r.steps_reached < 12)))  # noqa: E731
    assert rough.p_success < quiet.p_success
    assert late(rough) > late(quiet) + 10
    assert late(rough) > 0.5 * int(np.sum(rough.steps_reached < 12))


def test_launch_mean_offset_shifts_the_launches() -> None:
    centre = launch_centre(MODEL2)
    d = LaunchDistribution(0.01, 0.05, 0.05, mean_theta_1_rad=0.02, mean_dtheta_1_rad_s=-0.3)
    xs = np.array([d.sample(centre, trial_rng(0, i)).to_vector() for i in range(400)])
    assert xs[:, 0].mean() - centre.theta_1_rad == pytest.approx(0.02, abs=0.003)
    assert xs[:, 3].mean() - centre.dtheta_1_rad_s == pytest.approx(-0.3, abs=0.01)
    # without offsets the same numbers give the old launches exactly
    plain = LaunchDistribution(0.01, 0.05, 0.05)
    a = plain.sample(centre, trial_rng(0, 7))
    b = d.sample(centre, trial_rng(0, 7))
    assert b.theta_1_rad - a.theta_1_rad == pytest.approx(0.02, abs=1e-15)
