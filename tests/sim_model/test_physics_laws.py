"""Laws of mechanics the walker model must obey.

Each test checks a law, not a recorded number: energy conservation when nothing
does work, the holonomic constraints staying satisfied, the impact being a
perfectly plastic impulsive constraint, the work-energy theorem over a step,
and the two integrators agreeing with each other.

The walks come from the session fixtures of ``conftest.py``. Every test prints
the error it achieved (``pytest -s`` shows it).
"""

from __future__ import annotations

import numpy as np
import pytest

from sim_model.dynamics import (
    N_Q,
    N_Y,
    constraint_jacobian,
    impact_jacobian,
    kinetic_energy,
    mechanical_energy,
    position_constraints,
    system_dynamics,
)
from sim_model.hybrid import ATOL, RTOL, GaitState, SimResult, simulate
from sim_model.integrators.fast import STATUS_TIME_UP, integrate_step
from sim_model.params import MODEL1, MODEL2, WalkerParams


def _start_vector(params: WalkerParams, state: GaitState) -> tuple[np.ndarray, np.ndarray]:
    """Packed parameters and the 18-vector y0 of a step starting from ``state``."""
    p = params.to_array(tau0_s=state.tau0_s, l_hold_m=state.l_1_m)
    q, qd = state.full_state(params)
    y0 = np.zeros(N_Y)
    y0[:N_Q] = q
    y0[N_Q : 2 * N_Q] = qd
    return p, y0


# --------------------------------------------------------------------------- 1


#: Double support with both legs at full length and the stance leg past the end
#: of eq. 13 (tau0 large); the trailing leg still swings back, so its foot lifts
#: off and the swing lasts about 0.37 s before the (full-length) swing foot
#: meets the ground as the legs pass each other.
PASSIVE_START = GaitState(-0.43, 0.42, 0.42, 2.5, 3.5, 10.0)

PASSIVE_PARAMS = {
    "model1": MODEL1.replace(A_m=0.0),
    "model2": MODEL2.replace(A_m=0.0),
    "model2+rod_inertia": MODEL2.replace(A_m=0.0, I_1_kg_m2=0.04, I_2_kg_m2=0.01),
}


@pytest.mark.parametrize("name", list(PASSIVE_PARAMS))
def test_energy_is_conserved_when_the_actuators_do_no_work(name: str) -> None:
    """A_m = 0 and both legs at l_2max: the PD law holds the lengths, u . l' = 0,
    the constraint forces are workless, so M, h and the energy functions must
    agree that E = T + V is constant along the swing (until the swing foot
    touches the ground)."""
    params = PASSIVE_PARAMS[name]
    rtol, atol = 1e-11, 1e-13
    p, y0 = _start_vector(params, PASSIVE_START)
    lmax = params.l_2max_m
    assert y0[3] == pytest.approx(lmax) and y0[7] == pytest.approx(lmax)
    e0 = mechanical_energy(y0[:N_Q], y0[N_Q : 2 * N_Q], p)

    # where does the first event end the swing?
    _, t_event, y_event, *_ = integrate_step(0.0, y0, p, 2.0, rtol, atol)
    assert t_event > 0.2, f"the event-free swing is too short to test ({t_event:.3f} s)"

    # re-integrate to intermediate times: each must end without an event
    checkpoints = []
    for k in range(1, 8):
        t_k = t_event * k / 8
        status, t, y, *_ = integrate_step(0.0, y0, p, t_k, rtol, atol)
        assert status == STATUS_TIME_UP, f"an event (status {status}) before t = {t_k:.3f} s"
        assert t == pytest.approx(t_k, abs=1e-14)
        assert y[5] - params.R_m > 0.0, "the swing foot is below ground"
        checkpoints.append((t, y))
    checkpoints.append((t_event, y_event))

    worst = 0.0
    for t, y in checkpoints:
        q, qd = y[:N_Q], y[N_Q : 2 * N_Q]
        # the premise: the legs stay at full length and no net work is done
        assert abs(q[3] - lmax) < 1e-9 and abs(q[7] - lmax) < 1e-9, f"leg length moved at t={t}"
        assert abs(y[16]) < 1e-9, f"actuator net work {y[16]:.3e} J at t={t}"
        rel = abs(mechanical_energy(q, qd, p) - e0) / abs(e0)
        worst = max(worst, rel)
        assert rel < 1e-8, f"energy drifted by {rel:.3e} (relative) at t = {t:.4f} s"
    print(f"\n[{name}] swing {t_event:.4f} s, E0 = {e0:.6f} J, max |dE|/E0 = {worst:.2e}")


# --------------------------------------------------------------------------- 2


@pytest.mark.parametrize(
    ("rtol", "atol"), [(1e-9, 1e-11), (RTOL, ATOL)], ids=["rtol1e-9", "hybrid_defaults"]
)
def test_constraints_do_not_drift(model1_state: GaitState, rtol: float, atol: float) -> None:
    """The hip joint and the rolling stance foot (eqs. 5-7) are enforced only at
    acceleration level; their position and velocity residuals must stay small."""
    params = WalkerParams()
    result = simulate(params, model1_state, 5, rtol=rtol, atol=atol)
    assert result.failure is None and result.n_steps == 5
    p = params.to_array()
    worst_pos = worst_vel = 0.0
    for st in result.steps:
        # each step starts from GaitState.full_state(params), contact reference x0 = 0
        pos = np.abs(position_constraints(st.q_minus, p, 0.0)).max()
        J, _ = constraint_jacobian(st.q_minus, st.qd_minus, p)
        vel = np.abs(J @ st.qd_minus).max()
        worst_pos, worst_vel = max(worst_pos, pos), max(worst_vel, vel)
        assert pos < 1e-9, f"step {st.index}: position constraint residual {pos:.3e} m"
        assert vel < 1e-9, f"step {st.index}: velocity constraint residual {vel:.3e} m/s"
    print(
        f"\n[rtol={rtol:g}, atol={atol:g}] max |phi(q)| = {worst_pos:.2e} m, "
        f"max |J qd| = {worst_vel:.2e} m/s"
    )


# --------------------------------------------------------------------------- 3


@pytest.mark.parametrize("walk", ["model1_walk", "model2_walk"])
def test_heel_strike_is_a_plastic_impulsive_constraint(walk: str, request) -> None:
    """Eq. 10 on the first 10 heel strikes (MODEL1's transient from the guess,
    MODEL2's from the MODEL1 cycle): the constraints hold after the impact, the
    impulse is a combination of constraint directions (momentum balance
    M dqd = J_I^T Lambda), kinetic energy is lost, not gained, and the loss is
    Carnot's: the kinetic energy of the lost velocity."""
    result: SimResult = request.getfixturevalue(walk)
    steps = result.steps[:10]
    assert len(steps) == 10
    p = result.params.to_array()
    worst = {"J_I qd+": 0.0, "momentum": 0.0, "carnot": 0.0}
    for st in steps:
        q, qm, qp = st.q_minus, st.qd_minus, st.qd_plus
        JI = impact_jacobian(q, p)
        res = np.abs(JI @ qp).max()
        assert res < 1e-10, f"step {st.index}: J_I qd+ = {res:.3e}"

        ke_minus, ke_plus = kinetic_energy(q, qm, p), kinetic_energy(q, qp, p)
        assert ke_plus <= ke_minus, f"step {st.index}: the impact created {ke_plus - ke_minus} J"
        assert st.impact_loss_j == pytest.approx(ke_minus - ke_plus, rel=1e-12, abs=1e-14)

        M, _ = system_dynamics(q, qm, p)
        impulse = M @ (qp - qm)
        lam, *_ = np.linalg.lstsq(JI.T, impulse, rcond=None)
        mom = np.linalg.norm(JI.T @ lam - impulse) / np.linalg.norm(impulse)
        assert mom < 1e-10, f"step {st.index}: impulse not in range(J_I^T), rel. residual {mom:.3e}"

        dv = qm - qp
        carnot = abs((ke_minus - ke_plus) - 0.5 * dv @ M @ dv) / (ke_minus - ke_plus)
        assert carnot < 1e-10, f"step {st.index}: loss differs from Carnot's by {carnot:.3e}"

        for key, val in (("J_I qd+", res), ("momentum", mom), ("carnot", carnot)):
            worst[key] = max(worst[key], val)
    losses = [st.impact_loss_j for st in steps]
    print(
        f"\n[{walk}] loss {min(losses):.4f}..{max(losses):.4f} J; max |J_I qd+| = "
        f"{worst['J_I qd+']:.2e}, momentum rel. residual {worst['momentum']:.2e}, "
        f"Carnot rel. error {worst['carnot']:.2e}"
    )


# --------------------------------------------------------------------------- 4


def test_actuator_work_equals_impact_loss_on_the_cycle(
    model1_steady_walk: SimResult, model2_state: GaitState
) -> None:
    """On a periodic gait the energy at the Poincare section repeats, so what
    the actuators put in over a step is what the heel strike takes out."""
    model2_steady = simulate(MODEL2, model2_state, 40)
    assert model2_steady.failure is None
    for name, result in (("MODEL1", model1_steady_walk), ("MODEL2", model2_steady)):
        last = result.steps[-1]
        # the premise: the step is periodic (its start state is the walk's final state)
        drift = np.abs(last.start.to_vector() - result.final.to_vector()).max()
        assert drift < 1e-7, f"{name} is not on its cycle yet (state changes by {drift:.2e})"
        gap = last.work_net_j - last.impact_loss_j
        assert abs(gap) < 1e-6, f"{name}: work {last.work_net_j} J != loss {last.impact_loss_j} J"
        print(
            f"\n[{name}] period {last.period_s:.7f} s, W_net {last.work_net_j:.9f} J, "
            f"loss {last.impact_loss_j:.9f} J, gap {gap:.2e} J, state drift {drift:.1e}"
        )


def test_energy_theorem_holds_over_every_step(
    model1_walk: SimResult, model1_steady_walk: SimResult, model2_walk: SimResult
) -> None:
    """Within a step only the actuators do work (the constraints are workless):
    E_end - E_start = W_net. And the books close across a heel strike: the next
    step starts (after relabelling and rebuilding the state from its GaitState)
    with the pre-impact energy minus the impact loss."""
    worst_step = worst_books = 0.0
    for result in (model1_walk, model1_steady_walk, model2_walk):
        steps = result.steps
        for st in steps:
            err = (st.energy_end_j - st.energy_start_j) - st.work_net_j
            worst_step = max(worst_step, abs(err))
            assert abs(err) < 1e-7, f"step {st.index}: dE - W_net = {err:.3e} J"
        for a, b in zip(steps[:-1], steps[1:], strict=True):
            err = (a.energy_end_j - a.impact_loss_j) - b.energy_start_j
            worst_books = max(worst_books, abs(err))
            assert abs(err) < 1e-7, f"across heel strike {a.index}: {err:.3e} J unaccounted"
    # the transient must make this non-trivial: energy really changes within steps
    assert max(abs(st.work_net_j) for st in model1_walk.steps) > 0.5
    print(f"\nmax |dE - W_net| = {worst_step:.2e} J, max across impacts = {worst_books:.2e} J")


# --------------------------------------------------------------------------- 5


def test_fast_and_reference_integrators_agree(model2_state: GaitState) -> None:
    """The compiled DOP853 port and scipy's solve_ivp (DOP853) on the same RHS
    and tolerances must put every heel strike at the same time."""
    fast = simulate(MODEL2, model2_state, 20, integrator="fast", rtol=RTOL, atol=ATOL)
    ref = simulate(MODEL2, model2_state, 20, integrator="reference", rtol=RTOL, atol=ATOL)
    assert fast.failure is None and ref.failure is None
    assert fast.n_steps == ref.n_steps == 20
    dt = np.abs(fast.heel_strike_times_s - ref.heel_strike_times_s)
    assert dt.max() < 1e-6, f"heel-strike times differ by up to {dt.max():.3e} s"
    dstate = np.abs(fast.final.to_vector() - ref.final.to_vector()).max()
    print(f"\nmax |t_fast - t_ref| = {dt.max():.2e} s over 20 steps; final state diff {dstate:.1e}")
