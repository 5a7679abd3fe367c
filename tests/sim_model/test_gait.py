"""The limit cycle, its stability, and the paper's findings this model reproduces.

Reference numbers are those of MODEL-NOTES.md's independent implementation of
the same reconstruction (sympy Lagrangian, DOP853 at rtol 1e-9).
"""

import numpy as np
import pytest

from sim_model.gait import NoGaitError, find_limit_cycle, step_map
from sim_model.params import MODEL1, MODEL2
from sim_model.sweep import sweep_branch, trend_sign


@pytest.fixture(scope="module")
def model1_cycle():
    return find_limit_cycle(MODEL1)


def test_limit_cycle_is_a_fixed_point_of_the_step_map(model1_cycle):
    x = model1_cycle.state.to_vector()
    fx, _ = step_map(MODEL1, x)
    assert np.max(np.abs(fx - x)) < 1e-9


def test_model1_gait_matches_the_independent_reconstruction(model1_cycle):
    g = model1_cycle.gait
    assert g.step_period_s == pytest.approx(0.482, abs=0.002)
    assert g.step_length_m == pytest.approx(0.438, abs=0.003)
    assert g.speed_m_s == pytest.approx(0.907, abs=0.005)
    # heel strike before T_set: the open question 1 situation
    assert 0.85 < g.step_period_s / MODEL1.T_set_s < 0.9


def test_model1_is_stable_with_the_reference_eigenvalues(model1_cycle):
    lam = model1_cycle.eigenvalues_abs
    assert model1_cycle.stable
    assert lam[:4] == pytest.approx([0.778, 0.778, 0.772, 0.288], abs=0.01)
    assert lam[4:].max() < 1e-6  # structural zeros (lengths locked, clock reset)


def test_restored_energy_balances_the_heel_strike_on_the_cycle(model1_cycle):
    g = model1_cycle.gait
    assert g.restored_energy_j == pytest.approx(g.impact_loss_j, abs=1e-6)
    assert g.restored_energy_abs_j > g.restored_energy_j > 0


def test_larger_pumping_amplitude_walks_faster():
    """Tables II-III: A = 0.10 walks faster than A = 0.08 (both models)."""
    for p in (MODEL1, MODEL2):
        slow = find_limit_cycle(p).gait.speed_m_s
        fast = find_limit_cycle(p.replace(A=0.10)).gait.speed_m_s
        assert fast > slow + 0.02


@pytest.mark.parametrize("theta_c, sign", [(-0.52, "-"), (0.0, "-"), (1.18, "+")])
def test_speed_trend_with_counterweight_length(theta_c, sign):
    """Figs. 5, 6, 8: lengthening the arm slows the gait at -0.52 and 0, speeds it at 1.18.

    (Fig. 7, theta_c = 0.79, is not reproduced for light counterweights: see README.)
    """
    branch = sweep_branch(MODEL1, 0.1, theta_c, [0.0, 0.05, 0.1, 0.15])
    assert all(p.walks for p in branch)
    assert trend_sign(branch, "speed_m_s") == sign


def test_heavy_counterweights_end_the_gait():
    branch = sweep_branch(MODEL1, 0.5, 1.18, [0.0, 0.15])
    assert branch[0].walks
    assert not branch[1].walks


def test_a_walker_with_tiny_feet_has_no_gait():
    with pytest.raises(NoGaitError) as e:
        find_limit_cycle(MODEL1.replace(R=0.2))
    assert e.value.reason in {"fall_backward", "fall_forward", "scuff", "no_liftoff", "newton"}
