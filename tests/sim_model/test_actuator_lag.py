"""The actuators' first-order lag in the Monte Carlo walks (``actuator_bandwidth_hz``).

The delivered forces are two more states, u' = 2 pi f (c - u), c the eqs. 14-20 command:
without a lag the walks are today's; at a high bandwidth they approach the ideal
actuator's; a step agrees with scipy's own integration of the augmented system; the
force trails the command by its time constant and the energy balance holds with the
delivered force; and a slower actuator walks less far on the virtual robot's conditions.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim_model.dynamics import N_Q, accelerations, mechanical_energy, workspace
from sim_model.events import EV_FOOT_DOWN
from sim_model.hybrid import _full_state_into, walk_outcomes
from sim_model.integrators import fast
from sim_model.launch import SPREADS
from sim_model.montecarlo import launch_centre, trial_rng
from sim_model.params import (
    MODEL1,
    MODEL2,
    P_R,
    P_TAU_ACT,
    P_U1,
    P_U2,
    P_UEXT,
    P_UMAX,
    WalkerParams,
)

#: The virtual robot's held-out condition.
CW = MODEL2.replace(m_c=0.05, l_6=0.10, theta_c=1.18)
REFERENCE = Path(__file__).with_name("no_lag_outcomes.json")


def _launches(params: WalkerParams, n: int, seed: int = 0, spread: str = "nominal"):
    centre = launch_centre(params)
    return [SPREADS[spread].sample(centre, trial_rng(seed, i)) for i in range(n)]


# --- no lag: today's walks ----------------------------------------------------------


@pytest.mark.parametrize("name", ["model2_cw", "model2"])
def test_an_ideal_actuator_walks_exactly_as_before_the_lag(name):
    """Against outcomes stored before the lag was added (40 launches; Model 2 with per-step
    kicks). Measured bitwise equal (end times and RHS counts) on this machine; asserted to
    1e-9 s, which another CPU's libm still meets."""
    ref = json.loads(REFERENCE.read_text())[name]
    params = CW if name == "model2_cw" else MODEL2
    assert math.isinf(params.actuator_bandwidth_hz)
    kicks = None
    if name == "model2":
        kicks = np.array([0.05 * trial_rng(9, i).standard_normal((8, 2)) for i in range(40)])
    centre = launch_centre(params)
    starts = [SPREADS["nominal"].sample(centre, trial_rng(5, i)) for i in range(40)]
    r = walk_outcomes(params, starts, 8, kicks=kicks)
    assert r.steps.tolist() == ref["steps"]
    assert list(r.failures) == ref["failures"]
    want = np.array([float.fromhex(t) for t in ref["t_end"]])
    np.testing.assert_allclose(r.t_end_s, want, rtol=0, atol=1e-9)
    # inf packs as a zero time constant: no lag
    assert params.to_array()[P_TAU_ACT] == 0.0


def test_a_high_bandwidth_approaches_the_ideal_actuator():
    """First order in 1/f: the first heel strike moves by ~tau (0.16 ms at 1 kHz) and
    halves as f doubles; the steps reached agree but for launches on a lift-off's knife
    edge (the ideal force switches at the strike in no time, a lagged one in ~tau).
    1e5 Hz is out of reach of the explicit integrator (steps of ~10 us, the lag's
    stiffness), 1-2 kHz is what a batch affords."""
    starts = _launches(CW, 20)
    tight = {"rtol": 1e-9, "atol": 1e-11}  # the outcome tolerance's own error is ~0.01 ms
    ideal1 = walk_outcomes(CW, starts[:10], 1, **tight)
    ok = ideal1.steps == 1
    errs = []
    for f in (250.0, 500.0, 1000.0):
        r = walk_outcomes(CW.replace(actuator_bandwidth_hz=f), starts[:10], 1, **tight)
        both = ok & (r.steps == 1)
        assert both.sum() >= 8
        errs.append(np.max(np.abs(r.t_end_s - ideal1.t_end_s)[both]))
    assert errs[2] < 1e-4
    assert 1.4 < errs[0] / errs[1] < 2.6 and 1.4 < errs[1] / errs[2] < 2.6
    ideal = walk_outcomes(CW, starts, 8)
    fast_lag = walk_outcomes(CW.replace(actuator_bandwidth_hz=2000.0), starts, 8)
    assert np.sum(fast_lag.steps == ideal.steps) >= 18


# --- one step against scipy ------------------------------------------------------------


def _augmented(params: WalkerParams, start):
    """y0 = [q, qdot, u, W] and the RHS of the lagged walker from dynamics' own functions:
    the command from ``accelerations`` (eqs. 14-20), the motion under the delivered forces
    through P_UEXT, W the delivered forces' work."""
    p = params.to_array(tau0_s=start.tau0_s, l_hold_m=start.l_1_m)
    y16 = np.empty(2 * N_Q)
    _full_state_into(start.to_vector(), p, y16)
    tau = 1.0 / (2.0 * math.pi * params.actuator_bandwidth_hz)
    pe = p.copy()
    pe[P_UEXT] = 1.0
    c0 = accelerations(0.0, y16[:N_Q], y16[N_Q:], p)[1]
    y0 = np.concatenate([y16, c0, [0.0]])

    def f(t, y):
        q, qd, u = y[:N_Q], y[N_Q : 2 * N_Q], np.clip(y[16:18], -p[P_UMAX], p[P_UMAX])
        c = accelerations(t, q, qd, p)[1]
        pe[P_U1], pe[P_U2] = u
        qdd = accelerations(t, q, qd, pe)[0]
        return np.concatenate([qd, qdd, (c - u) / tau, [u[0] * qd[3] + u[1] * qd[7]]])

    def foot_down(t, y):
        return y[5] - p[P_R] if t > 0.05 else 1.0  # the swing foot leaves at t = 0

    foot_down.terminal = True
    foot_down.direction = -1
    return p, y0, f, foot_down, tau


@pytest.fixture(scope="module")
def lagged_step():
    """One 40 Hz step of the virtual robot's condition from a launch that walks, by
    scipy's Radau (implicit: the lag is stiff for an explicit method) at rtol 1e-10."""
    params = CW.replace(actuator_bandwidth_hz=40.0)
    start = _launches(CW, 8)[7]
    p, y0, f, ev, tau = _augmented(params, start)
    sol = solve_ivp(
        f, (0.0, 1.5), y0, method="Radau", rtol=1e-10, atol=1e-12, events=ev, dense_output=True
    )
    assert sol.status == 1 and sol.t_events[0].size == 1
    return params, start, p, y0, sol, tau


def test_a_lagged_step_agrees_with_scipy_on_the_augmented_system(lagged_step):
    """Heel-strike time to 1e-8 s and state to 1e-7 (m, rad, their rates; forces to 1e-4
    N): the compiled DOP853 and Radau at rtol 1e-10, measured apart by 5e-13 s, 1e-11 in
    state and 2e-10 N."""
    params, start, p, y0, sol, _ = lagged_step
    t_ref, y_ref = sol.t_events[0][0], sol.y_events[0][0]
    stops = np.array([params.T_set_s])
    status, t, y, *_ = fast.integrate_motion_lag(
        0.0, y0[:18].copy(), p, 1.5, 1e-10, 1e-12, stops, workspace()
    )
    assert status == EV_FOOT_DOWN
    assert t == pytest.approx(t_ref, abs=1e-8)
    np.testing.assert_allclose(y[:16], y_ref[:16], rtol=0, atol=1e-7)
    np.testing.assert_allclose(y[16:18], y_ref[16:18], rtol=0, atol=1e-4)
    # and the Monte Carlo's walk, from its own launch, strikes at that time
    r = walk_outcomes(params, [start], 1, rtol=1e-10, atol=1e-12)
    assert r.steps[0] == 1 and r.t_end_s[0] == pytest.approx(t_ref, abs=1e-8)


def test_the_delivered_force_trails_the_command_by_the_time_constant(lagged_step):
    """A first-order lag delays a slow signal by tau (4 ms at 40 Hz): the shift that best
    lines the delivered force up with the command is tau, not zero."""
    params, _, p, _, sol, tau = lagged_step
    t = np.linspace(0.02, 0.8 * sol.t_events[0][0], 2000)
    y = sol.sol(t)
    u = y[16:18].T
    c = np.array(
        [accelerations(ti, yi[:N_Q], yi[N_Q:16], p)[1] for ti, yi in zip(t, y.T, strict=True)]
    )
    shifts = np.linspace(0.0, 3 * tau, 61)
    cost = [np.mean((u - np.array([np.interp(t - s, t, c[:, k]) for k in (0, 1)]).T) ** 2)
            for s in shifts]  # fmt: skip
    best = shifts[int(np.argmin(cost))]
    assert 0.7 * tau < best < 1.3 * tau
    assert min(cost) < 0.2 * cost[0]


def test_the_energy_balance_holds_with_the_delivered_force(lagged_step):
    """The mechanical energy changes by the delivered forces' work over the step (the
    constraints do none); the command's work would not balance it."""
    _, _, p, y0, sol, _ = lagged_step
    y_end = sol.y_events[0][0]
    de = mechanical_energy(y_end[:N_Q], y_end[N_Q:16], p) - mechanical_energy(
        y0[:N_Q], y0[N_Q:16], p
    )
    assert de == pytest.approx(y_end[18], abs=1e-7)
    t = np.linspace(0.0, sol.t_events[0][0], 4001)
    y = sol.sol(t)
    c = np.array(
        [accelerations(ti, yi[:N_Q], yi[N_Q:16], p)[1] for ti, yi in zip(t, y.T, strict=True)]
    )
    w_cmd = np.trapezoid(c[:, 0] * y[11] + c[:, 1] * y[15], t)
    assert abs(w_cmd - de) > 0.03 * abs(de)  # measured: 0.57 J against 0.64 J


# --- what the lag costs ------------------------------------------------------------------


@pytest.mark.parametrize("params", [CW, MODEL1], ids=["model2_cw", "model1"])
def test_a_slower_actuator_walks_less_often(params):
    """100 nominal launches, 8 steps: measured on 500 (benchmarks/actuator_lag.py) the
    Model 2 condition walks 0.896 / 0.742 / 0.316 at inf / 80 / 40 Hz, Model 1 0.898 /
    0.742 / 0.184; the falls the lag adds are scuffs within ms of a heel strike, the trailing foot
    sinking back while its actuator still pushes. Asserted with a wide margin."""
    starts = _launches(params, 100)
    p = {
        f: np.mean(walk_outcomes(params.replace(actuator_bandwidth_hz=f), starts, 8).steps >= 8)
        for f in (math.inf, 80.0, 40.0)
    }
    assert p[math.inf] - p[80.0] >= 0.05
    assert p[80.0] - p[40.0] >= 0.2
