"""The hybrid simulator: continuous swing phases joined by heel-strike impacts.

A step runs from one heel strike to the next. It ends in a heel strike when the
swing foot reaches the ground ahead of the stance foot; any other ending is a
failure with a reason (``FAILURES``). At a heel strike the impact map of eq. 10
is applied, the legs are relabelled (the swing leg becomes leg 1), and the
trajectory clock restarts (the paper's walking-cycle resetting).

Two ways to walk:

- ``simulate``: step by step in Python, with a ``StepRecord`` of everything per step,
  at ``RTOL``/``ATOL`` (1e-9/1e-11). The limit cycle, its eigenvalues, the sweeps and
  every reported gait use it.
- ``walk_outcome`` / ``walk_outcomes``: how many steps a launch walks and how it fell,
  nothing else, for the Monte Carlo. The same equations and the same hybrid logic
  (events, scuff, impact, no-liftoff, relabelling, the Poincare-section projection),
  but a whole trial inside one compiled call, the motion alone (no work integrals),
  no step straddling a trajectory's end (``fast.integrate_motion``'s breakpoints) and
  the looser ``OUTCOME_RTOL``/``OUTCOME_ATOL``, which are ample for a yes/no answer.

The actuators' first-order lag (``WalkerParams.actuator_bandwidth_hz``, finite) is seen
by the outcome path only: there the delivered forces are two more states that follow the
eqs. 14-20 command (``dynamics.rhs_lag``), carried over heel strikes. ``simulate``, and
so every limit cycle, eigenvalue, gait descriptor and launch centre, is the ideal
actuator's (the force is the command): a lagged walk's section would need the two forces
too. A Monte Carlo with a lag launches around the ideal actuator's cycle.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from sim_model._jit import jit
from sim_model.control import swing_trajectory
from sim_model.dynamics import (
    I_WABS,
    I_WNET,
    N_Q,
    N_Y,
    accelerations_into,
    impact,
    kinetic_energy,
    mechanical_energy,
    relabel,
    workspace,
)
from sim_model.events import EV_FALL_FORWARD, EV_FOOT_DOWN, EV_HIP_LOW, EV_STANCE_REVERSED
from sim_model.integrators import fast, reference
from sim_model.params import (
    P_A,
    P_HOLD,
    P_IMPACT,
    P_L3,
    P_LHOLD,
    P_LMAX,
    P_R,
    P_T,
    P_TAU0,
    P_TAU_ACT,
    P_UMAX,
    WalkerParams,
)

Integrator = Literal["fast", "reference"]
INTEGRATORS = {"fast": fast.integrate_step, "reference": reference.integrate_step}

#: Every way a step can fail, with what it means.
FAILURES = {
    "scuff": "the swing foot touched the ground behind the stance foot (or at lift-off)",
    "fall_backward": "the stance leg stopped and rocked back before the step was over",
    "fall_forward": "the stance leg passed theta_fall before the swing foot landed",
    "hip_too_low": "the hip dropped below hip_min",
    "step_timeout": "no heel strike within step_timeout",
    "no_liftoff": "after the impact the trailing foot would have to move into the ground",
    "integrator": "the integrator's step size collapsed",
}

RTOL = 1e-9
ATOL = 1e-11
#: Tolerances of the outcome path (``walk_outcomes``), the Monte Carlo's default. Loose, and
#: enough for "how many steps": on 2000 nominal launches of each preset, and 300 of eight
#: other conditions (wide spread, heavy counterweights, force limit, hold rule), every
#: launch reaches the steps of the rtol 1e-9 path, also at 3e-4 / 3e-5 (README).
OUTCOME_RTOL = 1e-4
OUTCOME_ATOL = 1e-5


@jit
def new_stance_rate(p, tau_s):
    """The telescopic rate (m/s) the new stance leg leaves a heel strike with, ``tau_s``
    into its eq. 13 trajectory: 0 under eq. 12's lock (and under the ``hold`` stance
    rule, which holds the leg still); the trajectory's own rate under
    ``keep_stance_rate`` with the ``finish`` rule, which goes on driving it."""
    if p[P_IMPACT] < 0.5 or p[P_HOLD] > 0.5:
        return 0.0
    return swing_trajectory(tau_s, p[P_LMAX], p[P_A], p[P_T])[1]


def _new_stance_rate_of(params: WalkerParams, tau_s: float) -> float:
    """``new_stance_rate`` from the dataclass, without packing the parameter array."""
    if params.impact_rule != "keep_stance_rate" or params.stance_rule == "hold":
        return 0.0
    return swing_trajectory(tau_s, params.l_2max_m, params.A_m, params.T_set_s)[1]


@dataclass(frozen=True)
class GaitState:
    """The state just after a heel strike (legs relabelled): the Poincare section.

    Both feet are on the ground, so theta_2 follows from the others; the telescopic
    rates are zero (eq. 12), or under ``keep_stance_rate`` the stance leg's is eq. 13's
    at ``tau0_s`` (``new_stance_rate``). Six numbers define it.
    """

    theta_1_rad: float
    """New stance leg angle (negative: its foot is ahead of the hip)."""
    l_1_m: float
    """New stance leg length at impact."""
    l_2_m: float
    """New swing leg (trailing) length."""
    dtheta_1_rad_s: float
    dtheta_2_rad_s: float
    tau0_s: float
    """How long the new stance leg has followed eq. 13 (its last swing's duration)."""

    def to_vector(self) -> np.ndarray:
        return np.array(
            [
                self.theta_1_rad,
                self.l_1_m,
                self.l_2_m,
                self.dtheta_1_rad_s,
                self.dtheta_2_rad_s,
                self.tau0_s,
            ]
        )

    @staticmethod
    def from_vector(v) -> GaitState:
        return GaitState(*(float(x) for x in v))

    def theta_2_rad(self, params: WalkerParams) -> float:
        """Trailing leg angle from double support: both arc centres at height R."""
        c = (params.l_3_m + self.l_1_m) * math.cos(self.theta_1_rad) / (params.l_3_m + self.l_2_m)
        return math.acos(min(1.0, max(-1.0, c)))

    def full_state(self, params: WalkerParams, x0_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """q and qdot (eq. 1 coordinates) with the stance contact point at x0."""
        l3, R = params.l_3_m, params.R_m
        th1, th2 = self.theta_1_rad, self.theta_2_rad(params)
        r1, r2 = l3 + self.l_1_m, l3 + self.l_2_m
        x1 = x0_m + R * th1
        hip_x = x1 + r1 * math.sin(th1)
        hip_z = R + r1 * math.cos(th1)
        q = np.array(
            [
                x1,
                R,
                th1,
                self.l_1_m,
                hip_x - r2 * math.sin(th2),
                hip_z - r2 * math.cos(th2),
                th2,
                self.l_2_m,
            ]
        )
        w1, w2 = self.dtheta_1_rad_s, self.dtheta_2_rad_s
        ld1 = _new_stance_rate_of(params, self.tau0_s)
        vx1 = R * w1
        vhx = vx1 + r1 * math.cos(th1) * w1 + ld1 * math.sin(th1)
        vhz = -r1 * math.sin(th1) * w1 + ld1 * math.cos(th1)
        qd = np.array(
            [
                vx1,
                0.0,
                w1,
                ld1,
                vhx - r2 * math.cos(th2) * w2,
                vhz + r2 * math.sin(th2) * w2,
                w2,
                0.0,
            ]
        )
        return q, qd

    @staticmethod
    def from_full_state(q: np.ndarray, qd: np.ndarray, tau0_s: float) -> GaitState:
        return GaitState(q[2], q[3], q[7], qd[2], qd[6], tau0_s)


def kick_rates(q: np.ndarray, qd: np.ndarray, params: WalkerParams, dw1: float, dw2: float):
    """Post-impact velocities ``qd`` (legs relabelled, double support) with the stance
    and swing legs' angular rates changed by dw1, dw2 (rad/s) and every other velocity
    changed with them as the hip and rolling constraints require: what adding to
    ``GaitState``'s two rates does, in full coordinates (the virtual robot's plant)."""
    R, l3 = params.R_m, params.l_3_m
    th1, th2 = q[2], q[6]
    r1, r2 = l3 + q[3], l3 + q[7]
    out = qd.copy()
    out[0] += R * dw1
    out[2] += dw1
    out[4] += (R + r1 * math.cos(th1)) * dw1 - r2 * math.cos(th2) * dw2
    out[5] += -r1 * math.sin(th1) * dw1 + r2 * math.sin(th2) * dw2
    out[6] += dw2
    return out


@dataclass
class StepRecord:
    """One step, from one heel strike to the next, with its impact."""

    index: int
    t_start_s: float
    period_s: float
    step_length_m: float
    """How far the contact point advanced: from the stance foot's contact at the
    start of the step to the swing foot's at heel strike (rolling included)."""
    speed_m_s: float
    q_minus: np.ndarray
    qd_minus: np.ndarray
    qd_plus: np.ndarray
    """Post-impact velocities, before relabelling."""
    impact_loss_j: float
    """Kinetic energy lost in the heel strike (eq. 10): the foot's share plus the lock's."""
    impact_loss_foot_j: float
    """The foot's share: what the same impact takes when the new stance leg's telescopic
    joint keeps the rate it had (the foot stops, the joint does not)."""
    impact_loss_lock_j: float
    """The joint's share, ``impact_loss_j - impact_loss_foot_j``: stopping the new stance
    leg's extension under eq. 12's lock (1/2 m_eff v^2 of its rate), about zero under
    ``keep_stance_rate`` (only the rate's difference from eq. 13's)."""
    work_net_j: float
    """Actuators' net work over the step: integral of u . l'."""
    work_abs_j: float
    """Actuators' absolute work: integral of |u1 l1'| + |u2 l2'|."""
    peak_force_n: float
    energy_start_j: float
    """Mechanical energy at the start of the step."""
    energy_end_j: float
    """Mechanical energy just before the heel strike."""
    nfev: int
    start: GaitState
    """The Poincare-section state the step started from."""


@dataclass
class SimResult:
    params: WalkerParams
    steps: list[StepRecord] = field(default_factory=list)
    failure: str | None = None
    """None when every requested step was walked; else a key of FAILURES."""
    failure_time_s: float | None = None
    final: GaitState | None = None
    """Poincare state after the last heel strike (None after a failure)."""

    @property
    def n_steps(self) -> int:
        return len(self.steps)

    @property
    def heel_strike_times_s(self) -> np.ndarray:
        return np.array([s.t_start_s + s.period_s for s in self.steps])


def step(
    params: WalkerParams,
    start: GaitState,
    integrator: Integrator = "fast",
    rtol: float = RTOL,
    atol: float = ATOL,
    p: np.ndarray | None = None,
) -> tuple[str | None, float, np.ndarray, int, float]:
    """Integrate one swing phase. Returns (failure or None, t_end, y_end, nfev, peak force)."""
    if p is None:
        p = params.to_array(tau0_s=start.tau0_s, l_hold_m=start.l_1_m)
    q, qd = start.full_state(params)
    y0 = np.zeros(N_Y)
    y0[:N_Q] = q
    y0[N_Q : 2 * N_Q] = qd
    status, t, y, nfev, _, peak = INTEGRATORS[integrator](
        0.0, y0, p, params.step_timeout_s, rtol, atol
    )
    if status == EV_FOOT_DOWN:
        # heel strike only if the swing foot lands ahead of the stance foot
        failure = None if y[4] > y[0] else "scuff"
    else:
        failure = {
            EV_STANCE_REVERSED: "fall_backward",
            EV_FALL_FORWARD: "fall_forward",
            EV_HIP_LOW: "hip_too_low",
            fast.STATUS_TIME_UP: "step_timeout",
            fast.STATUS_STEP_TOO_SMALL: "integrator",
        }[status]
    return failure, t, y, nfev, peak


def heel_strike(q: np.ndarray, qd_minus: np.ndarray, p: np.ndarray, t_s: float):
    """Impact (eq. 10, under ``p``'s impact rule) ``t_s`` into the step, and relabelling.
    Returns (qd_plus before relabel, q', qd')."""
    qd_plus = impact(q, qd_minus, p, new_stance_rate(p, t_s))
    return qd_plus, relabel(q), relabel(qd_plus)


def simulate(
    params: WalkerParams,
    start: GaitState,
    n_steps: int,
    integrator: Integrator = "fast",
    rtol: float = RTOL,
    atol: float = ATOL,
    kicks: np.ndarray | None = None,
) -> SimResult:
    """Walk up to ``n_steps`` steps from ``start``; stop at the first failure. The ideal
    actuator's walk: ``params.actuator_bandwidth_hz`` is not seen here (module docstring).

    ``kicks``: (n_steps, 2) changes of the two rates after each heel strike
    (``launch.StepDisturbance.draw``), or None for the undisturbed walk."""
    result = SimResult(params=params)
    state = start
    t0 = 0.0
    for k in range(n_steps):
        p = params.to_array(tau0_s=state.tau0_s, l_hold_m=state.l_1_m)
        failure, t, y, nfev, peak = step(params, state, integrator, rtol, atol, p)
        if failure is not None:
            result.failure = failure
            result.failure_time_s = t0 + t
            return result
        q = y[:N_Q].copy()
        qd_minus = y[N_Q : 2 * N_Q].copy()
        qd_plus, q_new, qd_new = heel_strike(q, qd_minus, p, t)
        if qd_plus[1] < -1e-9:
            # the old stance foot would be pushed into the ground: no single support
            result.failure = "no_liftoff"
            result.failure_time_s = t0 + t
            return result
        ke_minus = kinetic_energy(q, qd_minus, p)
        ke_plus = kinetic_energy(q, qd_plus, p)
        # the foot's share: the same impact with the new stance joint keeping its rate
        ke_foot = kinetic_energy(q, impact(q, qd_minus, p, qd_minus[7]), p)
        q0, qd0 = state.full_state(params)
        length = q[4] - q0[0]  # contact point is directly below the arc centre
        result.steps.append(
            StepRecord(
                index=k,
                t_start_s=t0,
                period_s=t,
                step_length_m=length,
                speed_m_s=length / t,
                q_minus=q,
                qd_minus=qd_minus,
                qd_plus=qd_plus,
                impact_loss_j=ke_minus - ke_plus,
                impact_loss_foot_j=ke_minus - ke_foot,
                impact_loss_lock_j=ke_foot - ke_plus,
                work_net_j=y[I_WNET],
                work_abs_j=y[I_WABS],
                peak_force_n=peak,
                energy_start_j=mechanical_energy(q0, qd0, p),
                energy_end_j=mechanical_energy(q, qd_minus, p),
                nfev=nfev,
                start=state,
            )
        )
        tau0 = t if params.stance_rule == "finish" else 0.0
        state = GaitState.from_full_state(q_new, qd_new, tau0)
        if kicks is not None:
            state = dataclasses.replace(
                state,
                dtheta_1_rad_s=state.dtheta_1_rad_s + kicks[k, 0],
                dtheta_2_rad_s=state.dtheta_2_rad_s + kicks[k, 1],
            )
        t0 += t
    result.final = state
    return result


# --- the outcome path: a whole trial in one compiled call ---------------------------

#: Failure codes of the compiled walk, indices into this tuple ("" = walked every step).
OUTCOME_FAILURES = (
    "",
    "scuff",
    "fall_backward",
    "fall_forward",
    "hip_too_low",
    "step_timeout",
    "no_liftoff",
    "integrator",
)
_SCUFF, _NO_LIFTOFF = 1, 6


@jit
def _failure_code(status):
    """The integrator status of a step that did not end with the foot down, as a code."""
    if status == EV_STANCE_REVERSED:
        return 2
    if status == EV_FALL_FORWARD:
        return 3
    if status == EV_HIP_LOW:
        return 4
    if status == fast.STATUS_TIME_UP:
        return 5
    return 7


@jit
def _full_state_into(x, p, y):
    """``GaitState.full_state`` (x0 = 0) of the section vector ``x`` into y = [q, qdot],
    the same operations in the same order."""
    l3 = p[P_L3]
    R = p[P_R]
    th1 = x[0]
    l1 = x[1]
    l2 = x[2]
    c = (l3 + l1) * math.cos(th1) / (l3 + l2)
    th2 = math.acos(min(1.0, max(-1.0, c)))
    r1 = l3 + l1
    r2 = l3 + l2
    x1 = 0.0 + R * th1
    hip_x = x1 + r1 * math.sin(th1)
    hip_z = R + r1 * math.cos(th1)
    y[0] = x1
    y[1] = R
    y[2] = th1
    y[3] = l1
    y[4] = hip_x - r2 * math.sin(th2)
    y[5] = hip_z - r2 * math.cos(th2)
    y[6] = th2
    y[7] = l2
    w1 = x[3]
    w2 = x[4]
    ld1 = new_stance_rate(p, x[5])
    vx1 = R * w1
    vhx = vx1 + r1 * math.cos(th1) * w1 + ld1 * math.sin(th1)
    vhz = -r1 * math.sin(th1) * w1 + ld1 * math.cos(th1)
    y[8] = vx1
    y[9] = 0.0
    y[10] = w1
    y[11] = ld1
    y[12] = vhx - r2 * math.cos(th2) * w2
    y[13] = vhz + r2 * math.sin(th2) * w2
    y[14] = w2
    y[15] = 0.0


@jit
def _walk(p_base, start, n_steps, t_timeout, rtol, atol, ws, kicks, u_launch):
    """``simulate``'s hybrid loop for the outcome only, ``kicks`` (n_steps, 2) added to the
    rates after each heel strike. Returns (steps walked, failure code, time of the last
    heel strike or of the failure, RHS evaluations).

    With the actuators' lag (``P_TAU_ACT`` > 0) the delivered forces are two more states
    (``fast.integrate_motion_lag``): they start from ``u_launch`` (N, stance then swing;
    NaN: the command at the launch state) and carry over each heel strike, swapped with
    the legs' labels (the physical actuators' forces are continuous). Without it, the
    lag-free path as before, operation for operation."""
    p = p_base.copy()
    x = start.copy()
    lag = p[P_TAU_ACT] > 0.0
    y0 = np.empty(2 * N_Q + 2 if lag else 2 * N_Q)
    u = np.empty(2)
    stops = np.empty(2)
    T = p[P_T]
    finish = p[P_HOLD] < 0.5
    t_total = 0.0
    nfev = 0
    for k in range(n_steps):
        p[P_TAU0] = x[5]
        p[P_LHOLD] = x[1]
        _full_state_into(x, p, y0)
        # where a trajectory of eq. 13 ends: the stance leg's (finish rule), the swing leg's
        ns = 0
        if finish and 0.0 < T - x[5] < T:
            stops[ns] = T - x[5]
            ns += 1
        stops[ns] = T
        ns += 1
        if lag:
            if k == 0:
                if math.isnan(u_launch[0]):
                    c = accelerations_into(0.0, y0[0:N_Q], y0[N_Q : 2 * N_Q], p, ws)
                    u[0] = c[0]
                    u[1] = c[1]
                else:
                    u[0] = u_launch[0]
                    u[1] = u_launch[1]
            y0[2 * N_Q] = u[0]
            y0[2 * N_Q + 1] = u[1]
            status, t, y, nf, _, _ = fast.integrate_motion_lag(
                0.0, y0, p, t_timeout, rtol, atol, stops[:ns], ws
            )
        else:
            status, t, y, nf, _, _ = fast.integrate_motion(
                0.0, y0, p, t_timeout, rtol, atol, stops[:ns], ws
            )
        nfev += nf
        if status != EV_FOOT_DOWN:
            return k, _failure_code(status), t_total + t, nfev
        if not y[4] > y[0]:
            return k, _SCUFF, t_total + t, nfev
        q = y[0:N_Q].copy()
        qd_plus = impact(q, y[N_Q : 2 * N_Q].copy(), p, new_stance_rate(p, t))
        if qd_plus[1] < -1e-9:
            return k, _NO_LIFTOFF, t_total + t, nfev
        q_new = relabel(q)
        qd_new = relabel(qd_plus)
        x[0] = q_new[2]
        x[1] = q_new[3]
        x[2] = q_new[7]
        x[3] = qd_new[2] + kicks[k, 0]
        x[4] = qd_new[6] + kicks[k, 1]
        x[5] = t if finish else 0.0
        if lag:  # the swing leg's actuator is the new stance leg's
            umax = p[P_UMAX]
            u[0] = min(umax, max(-umax, y[2 * N_Q + 1]))
            u[1] = min(umax, max(-umax, y[2 * N_Q]))
        t_total += t
    return n_steps, 0, t_total, nfev


@jit
def _walk_many(p_base, starts, n_steps, t_timeout, rtol, atol, kicks, u_launch):
    m = starts.shape[0]
    steps = np.empty(m, dtype=np.int64)
    codes = np.empty(m, dtype=np.int64)
    t_end = np.empty(m)
    nfev = np.empty(m, dtype=np.int64)
    ws = workspace()
    for i in range(m):
        steps[i], codes[i], t_end[i], nfev[i] = _walk(
            p_base, starts[i], n_steps, t_timeout, rtol, atol, ws, kicks[i], u_launch
        )
    return steps, codes, t_end, nfev


@dataclass(frozen=True)
class Outcomes:
    """What ``walk_outcomes`` found, one entry per launch."""

    steps: np.ndarray
    """Steps walked (at most the number asked for)."""
    failures: tuple[str, ...]
    """The failure reason (a key of FAILURES), or "" if every step was walked."""
    t_end_s: np.ndarray
    """Time of the last heel strike, or of the failure."""
    nfev: np.ndarray
    """Right-hand-side evaluations of each launch."""


def walk_outcomes(
    params: WalkerParams,
    starts,
    n_steps: int,
    rtol: float = OUTCOME_RTOL,
    atol: float = OUTCOME_ATOL,
    kicks: np.ndarray | None = None,
    launch_force_n: tuple[float, float] | None = None,
) -> Outcomes:
    """How many of ``n_steps`` steps each start walks, and how it fell: ``simulate``'s
    ``n_steps`` and ``failure`` without its records, every trial in one compiled call.

    ``starts``: GaitStates, or an array of their vectors (one per row). ``kicks``:
    (launches, n_steps, 2) rate changes after each heel strike, or None.

    With a finite ``params.actuator_bandwidth_hz`` the delivered forces lag the command
    (``_walk``); ``launch_force_n`` (stance, swing) is what they are at the launch, None:
    the command at the launch state, so that the first step starts as the ideal
    actuator's does and the lag shows in the walk, not in a release transient whose force
    a lab does not know (the virtual board starts from zero: ``(0, 0)``; on the virtual
    robot's conditions both give the same successes on 500 nominal launches). Without a lag
    it is not used.
    """
    if len(starts) and isinstance(starts[0], GaitState):
        starts = [s.to_vector() for s in starts]
    x = np.ascontiguousarray(np.asarray(starts, dtype=float).reshape(-1, 6))
    n_steps = int(n_steps)
    if kicks is None:
        kicks = np.zeros((x.shape[0], n_steps, 2))
    kicks = np.ascontiguousarray(np.asarray(kicks, dtype=float).reshape(x.shape[0], n_steps, 2))
    u0 = np.full(2, np.nan) if launch_force_n is None else np.asarray(launch_force_n, float)
    steps, codes, t_end, nfev = _walk_many(
        params.to_array(), x, n_steps, params.step_timeout_s, rtol, atol, kicks, u0
    )
    return Outcomes(steps, tuple(OUTCOME_FAILURES[c] for c in codes), t_end, nfev)


def walk_outcome(
    params: WalkerParams,
    start: GaitState,
    n_steps: int,
    rtol: float = OUTCOME_RTOL,
    atol: float = OUTCOME_ATOL,
    kicks: np.ndarray | None = None,
) -> tuple[int, str | None]:
    """(steps walked, failure or None) of one start: ``walk_outcomes`` of one launch."""
    r = walk_outcomes(params, [start], n_steps, rtol, atol, None if kicks is None else [kicks])
    return int(r.steps[0]), r.failures[0] or None
