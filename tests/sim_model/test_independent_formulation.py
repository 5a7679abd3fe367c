"""The model's constrained dynamics against an independent reduced-coordinate Lagrangian.

``sim_model.dynamics`` works in 8 coordinates q = [x1, z1, th1, l1, x2, z2, th2, l2]
with 4 constraint multipliers. ``tests/sim_model/reduced_lagrangian.py`` derives
the same robot from scratch in the 4 coordinates r = [th1, th2, l1, l2] with sympy
(L = T - V, generalized forces Q = [0, 0, u1, u2]). At random states, with the
controller's force u taken from the model as a given input, both must give the
same accelerations, and the multipliers must be the external forces Newton's
law asks for.

Tolerance: 1e-9 times the scale max(1, max |r''|) in the units of r'' (rad/s^2
and m/s^2), i.e. absolute 1e-9 for accelerations below 1, relative 1e-9 above.
The random states are far from the reference trajectory, so the PD controller
asks for forces of up to ~6e3 N and accelerations of up to ~9e2; rounding grows
with that size, so the bound scales with it. Forces are compared the same way,
on the scale max(m_tot g, |lam|) (~1e2 to 6e3 N). Measured (20 states per case):
at most 1.3e-14 of the scale (6e-12 absolute) for the accelerations and 1e-15 of
the scale (5e-12 N) for the forces, while a 1e-6 relative error in any single
parameter of the reduced model shows up as 2.6e-8 to 1.9e-6 of the scale.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim_model.dynamics import (
    accelerations,
    accelerations_paper,
    constraint_jacobian,
    kinetic_energy,
    position_constraints,
    potential_energy,
)
from sim_model.params import MODEL1, MODEL2, WalkerParams
from tests.sim_model.reduced_lagrangian import build, full_state, param_values, total_mass

TOL = 1e-9
N_STATES = 20
#: Indices of [th1, th2, l1, l2] in q.
R_IDX = [2, 6, 3, 7]

CASES: dict[str, WalkerParams] = {
    "model1": MODEL1,
    "model2": MODEL2,
    "model2_inertia_ml": MODEL2.replace(I_1_kg_m2=0.031, I_2_kg_m2=0.012, m_l_kg=1.7),
}
FUNCTIONS = {"accelerations": accelerations, "accelerations_paper": accelerations_paper}


@pytest.fixture(scope="module")
def reduced():
    """The sympy derivation, once per module (a few seconds)."""
    return build()


def random_states(seed: int, n: int = N_STATES):
    """(r, r', t, tau0, l_hold, x0) with a seeded generator."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        r = np.array(
            [
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.5, 0.5),
                rng.uniform(0.34, 0.42),
                rng.uniform(0.34, 0.42),
            ]
        )
        rd = np.array(
            [rng.normal(0, 1.5), rng.normal(0, 1.5), rng.normal(0, 1.0), rng.normal(0, 1.0)]
        )
        t = rng.uniform(0.0, 0.6)
        tau0 = rng.uniform(0.0, 0.6)
        l_hold = rng.uniform(0.34, 0.42)
        x0 = rng.uniform(-1.0, 1.0)
        yield r, rd, t, tau0, l_hold, x0


def _seed(name: str) -> int:
    return 1000 + list(CASES).index(name)


@pytest.mark.parametrize("case", list(CASES))
def test_state_construction_is_on_the_constraints(reduced, case):
    """The hand-written q, q' satisfy the model's constraints and match the sympy geometry.

    A prerequisite of the comparisons below: the model only agrees with the
    reduced one on the constraint manifold.
    """
    wp = CASES[case]
    pv = param_values(wp)
    for r, rd, _t, _tau0, _l_hold, x0 in random_states(_seed(case)):
        q, qd = full_state(r, rd, wp, x0)
        p = wp.to_array()
        np.testing.assert_allclose(position_constraints(q, p, x0), 0.0, atol=1e-13)
        J, _ = constraint_jacobian(q, qd, p)
        np.testing.assert_allclose(J @ qd, 0.0, atol=1e-12)
        np.testing.assert_allclose(q[[0, 1, 4, 5]], reduced.arc_centres(r, pv, x0), atol=1e-13)
        np.testing.assert_allclose(
            qd[[0, 1, 4, 5]], reduced.arc_centre_velocities(r, rd, pv), atol=1e-12
        )
        # the energies agree too (the model's T, V against the Lagrangian's)
        T, V = reduced.energy(r, rd, pv)
        assert kinetic_energy(q, qd, p) == pytest.approx(T, rel=1e-12, abs=1e-12)
        assert potential_energy(q, p) == pytest.approx(V, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("fn", list(FUNCTIONS))
@pytest.mark.parametrize("case", list(CASES))
def test_accelerations_match_reduced_lagrangian(reduced, case, fn):
    """qdd[th1, th2, l1, l2] of the model equals r'' of M_r r'' = Q(u) - C - dV/dr."""
    wp = CASES[case]
    pv = param_values(wp)
    worst = 0.0
    for r, rd, t, tau0, l_hold, x0 in random_states(_seed(case)):
        q, qd = full_state(r, rd, wp, x0)
        p = wp.to_array(tau0_s=tau0, l_hold_m=l_hold)
        qdd, u, _lam = FUNCTIONS[fn](t, q, qd, p)
        rdd = reduced.accelerations(r, rd, u, pv)
        scale = max(1.0, float(np.max(np.abs(rdd))))
        err = float(np.max(np.abs(qdd[R_IDX] - rdd))) / scale
        worst = max(worst, err)
        assert err < TOL, f"{case}/{fn} at r={r}, r'={rd}, u={u}: model {qdd[R_IDX]}, reduced {rdd}"
    assert worst < TOL


@pytest.mark.parametrize("fn", list(FUNCTIONS))
@pytest.mark.parametrize("case", list(CASES))
def test_multipliers_are_newtons_external_forces(reduced, case, fn):
    """The multipliers are the forces of Newton's law on the robot and on the swing leg.

    Sign convention (dynamics.py): M qdd + h = S u + J^T lam, with h holding
    gravity, so J^T lam is the constraint force. Row 2 of J is
    x1' - R th1' and row 3 is z1', both acting on the stance leg only; rows 0-1
    are the hip, +1 on leg 1 and -1 on leg 2, so they cancel for the whole
    robot, and the actuators act inside a leg. Hence, with a_com from the
    reduced (sympy) model:

    - lam[3] = +N, the upward ground normal reaction: m_tot (g + a_com_z);
    - lam[2] = +F, the forward ground friction force: m_tot a_com_x;
    - -(lam[0], lam[1]) is the force leg 1 exerts at the hip on leg 2
      (m_2, m_1, m_H/2, m_c of leg 2): sum_k m_k (a_k + g e_z) over leg 2.
    """
    wp = CASES[case]
    pv = param_values(wp)
    m_tot = total_mass(wp)
    assert m_tot == pytest.approx(wp.total_mass_kg, rel=1e-15)
    g = wp.g_m_s2
    m_leg2 = m_tot - 0.5 * wp.m_H_kg - (wp.m_1_kg + wp.m_l_kg + wp.m_2_kg + wp.m_c_kg)
    for r, rd, t, tau0, l_hold, x0 in random_states(_seed(case)):
        q, qd = full_state(r, rd, wp, x0)
        p = wp.to_array(tau0_s=tau0, l_hold_m=l_hold)
        _qdd, u, lam = FUNCTIONS[fn](t, q, qd, p)
        rdd = reduced.accelerations(r, rd, u, pv)
        ax, az = reduced.com_acceleration(r, rd, rdd, pv)
        ground = np.array([m_tot * ax, m_tot * (g + az)])
        scale = max(m_tot * g, float(np.max(np.abs(lam))))
        err = np.abs(lam[2:4] - ground) / scale
        assert np.all(err < TOL), f"{case}/{fn} at r={r}: lam[2:4]={lam[2:4]}, Newton {ground}"
        hip_on_leg2 = reduced.leg2_mass_acceleration(r, rd, rdd, pv) + np.array([0.0, m_leg2 * g])
        err = np.abs(-lam[0:2] - hip_on_leg2) / scale
        assert np.all(err < TOL), f"{case}/{fn} at r={r}: -lam[0:2]={-lam[0:2]}, {hip_on_leg2}"
