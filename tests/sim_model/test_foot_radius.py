"""The physics at foot radii other than the nominal 0.5 m.

Before these tests, hard-coding R = 0.5 in the dynamics passed 47 of 48 model tests.
Here the gait at R = 0.4 and 0.3 is checked against the reconstruction notes'
reference (an independent integration: R = 0.4 gives 0.814 m/s, T 0.478 s, max |eig|
0.828; R = 0.3 gives 0.711 m/s, max |eig| 0.927), and the laws that carry R (the
rolling constraint x = x0 + R theta, the energy theorem) are checked on walks there.
R = 0.3 lies outside the default guess's basin: it is reached by continuation in R
from the nominal gait (``reach_limit_cycle``), as ``rig sim`` and the sweeps do.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim_model.dynamics import N_Q, N_Y, position_constraints
from sim_model.gait import reach_limit_cycle
from sim_model.hybrid import simulate
from sim_model.integrators.fast import integrate_step
from sim_model.params import MODEL1


@pytest.fixture(scope="module", params=[0.4, 0.3])
def cycle(request):
    return reach_limit_cycle(MODEL1.replace(R_m=request.param))


REFERENCE = {0.4: (0.814, 0.478, 0.828), 0.3: (0.711, None, 0.927)}


def test_gait_matches_the_reference_reconstruction(cycle) -> None:
    speed, period, max_eig = REFERENCE[cycle.params.R_m]
    g = cycle.gait
    assert g.speed_m_s == pytest.approx(speed, abs=3e-3)
    if period is not None:
        assert g.step_period_s == pytest.approx(period, abs=2e-3)
    assert cycle.eigenvalues_abs[0] == pytest.approx(max_eig, abs=4e-3)
    assert cycle.stable
    assert cycle.residual < 1e-9


def test_smaller_feet_walk_slower_and_less_stably() -> None:
    """The notes' trend: with smaller feet the gait slows and loses stability."""
    cycles = [reach_limit_cycle(MODEL1.replace(R_m=R)) for R in (0.5, 0.4, 0.3)]
    speeds = [c.gait.speed_m_s for c in cycles]
    eigs = [c.eigenvalues_abs[0] for c in cycles]
    assert speeds == sorted(speeds, reverse=True)
    assert eigs == sorted(eigs)


def test_the_stance_foot_rolls_with_radius_R(cycle) -> None:
    """Through a whole step, x_1 - R theta_1 stays at its start and z_1 at R (the
    rolling constraint's position form), with the constraint on the hip closed too."""
    p_obj = cycle.params
    p = p_obj.to_array(tau0_s=cycle.state.tau0_s, l_hold_m=cycle.state.l_1_m)
    q, qd = cycle.state.full_state(p_obj)
    y = np.zeros(N_Y)
    y[:N_Q], y[N_Q : 2 * N_Q] = q, qd
    x0 = q[0] - p_obj.R_m * q[2]
    worst = 0.0
    t = 0.0
    for t_stop in np.linspace(0.05, 0.9 * cycle.step.period_s, 8):
        status, t, y, *_ = integrate_step(t, y, p, t_stop, 1e-10, 1e-12)
        worst = max(worst, float(np.abs(position_constraints(y[:N_Q], p, x0)).max()))
    assert worst < 1e-8, f"constraint residual {worst:.2e} at R = {p_obj.R_m}"
    # the contact point advanced R * (change of angle): the stance foot really rolled
    assert y[0] - q[0] == pytest.approx(p_obj.R_m * (y[2] - q[2]), abs=1e-8)


def test_energy_theorem_holds_at_radius_R(cycle) -> None:
    r = simulate(cycle.params, cycle.state, 5)
    assert r.failure is None
    for st in r.steps:
        assert st.energy_end_j - st.energy_start_j == pytest.approx(st.work_net_j, abs=1e-7)
        assert st.work_net_j == pytest.approx(st.impact_loss_j, abs=1e-6)  # on the cycle


def test_rig_sim_reaches_small_feet_by_continuation(capsys) -> None:
    """``rig sim --set R=0.3``: a gait, not ``fall_backward`` from the default guess."""
    from rig.cli import main

    assert main(["sim", "--preset", "model1", "--set", "R=0.3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["walks"] is True
    assert d["speed_m_s"] == pytest.approx(0.711, abs=3e-3)
