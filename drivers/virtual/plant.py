"""The virtual robot's body: sim_model's hybrid dynamics, advanced one board period at a time.

The board's loop holds its actuator forces for one period (zero-order hold), so the
plant integrates eq. 3 with fixed forces (``P_UEXT``) from tick to tick
(``sim_model.integrators.held``), applying the heel-strike impact (eq. 10) wherever a
strike falls inside a period. Legs are physical (0 = leg 1, 1 = leg 2); the model's
labels (model leg 1 = stance) are mapped through ``stance``.

When the model says the walk failed, the body does what a real one would, so that
the host sees it through the sensors alone: after rocking back (``fall_backward``)
it comes to rest standing (the host times out waiting for a heel strike); after any
other failure it topples forward as a rigid inverted pendulum about the stance foot
until it lies on the ground (the host sees the leg-angle limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_model._jit import jit
from sim_model.dynamics import N_Q, N_Y, board_force, impact, relabel
from sim_model.events import EV_FALL_FORWARD, EV_FOOT_DOWN, EV_HIP_LOW, EV_STANCE_REVERSED
from sim_model.hybrid import GaitState, kick_rates
from sim_model.integrators import fast
from sim_model.integrators.held import integrate_held
from sim_model.launch import NO_DISTURBANCE, StepDisturbance
from sim_model.params import P_IMPACT, P_U1, P_U2, P_UEXT, P_UMAX, WalkerParams

#: Leg angle at which a toppled walker lies on the ground (rad).
LYING_RAD = 1.45

_FAILURE_OF_EVENT = {
    EV_STANCE_REVERSED: "fall_backward",
    EV_FALL_FORWARD: "fall_forward",
    EV_HIP_LOW: "hip_too_low",
    fast.STATUS_STEP_TOO_SMALL: "integrator",
}


@dataclass(frozen=True)
class PlantEvent:
    t_s: float
    """Plant time of the event."""
    kind: str
    """``strike`` or ``failure``."""
    foot: int = -1
    """For a strike: the physical leg (0/1) whose foot landed."""
    reason: str = ""


class Plant:
    def __init__(
        self,
        params: WalkerParams,
        rtol: float = 1e-8,
        atol: float = 1e-10,
        disturbance: StepDisturbance = NO_DISTURBANCE,
        rng: np.random.Generator | None = None,
    ) -> None:
        """``params``: the robot's true mechanics; ``disturbance``: what each heel strike
        does to the legs' rates on top of the impact, drawn from ``rng``."""
        self.params = params
        self.disturbance = disturbance
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self.rtol = rtol
        self.atol = atol
        self.p = params.to_array()
        self.p[P_UEXT] = 1.0
        self.p[P_UMAX] = 1e300
        self.t = 0.0
        self.mode = "held"
        """held (by the operator), walking, stalled, fallen."""
        self.stance = 0
        self.y = np.zeros(N_Y)
        self.failure = ""
        self.strikes = 0
        self._fall_rate = 0.0
        self.hold_pose()

    # --- state ---------------------------------------------------------------------

    def hold_pose(self) -> None:
        """Both legs straight and vertical: how the operator holds the robot."""
        lmax, R = self.params.l_2max_m, self.params.R_m
        y = np.zeros(N_Y)
        y[0:4] = (0.0, R, 0.0, lmax)
        y[4:8] = (0.0, R, 0.0, lmax)
        self.y = y
        self.mode = "held"

    def launch(self, start: GaitState, stance: int = 0) -> None:
        """Release the robot in ``start`` (post-impact state) on physical leg ``stance``."""
        q, qd = start.full_state(self.params)
        self.y = np.zeros(N_Y)
        self.y[:N_Q] = q
        self.y[N_Q : 2 * N_Q] = qd
        self.stance = stance
        self.mode = "walking"
        self.failure = ""

    @property
    def walking(self) -> bool:
        return self.mode == "walking"

    def legs(self) -> np.ndarray:
        """True sensor values by physical leg: rows (l, l', theta, theta')."""
        return plant_legs(self.y, self.stance)

    # --- time ------------------------------------------------------------------------

    def advance(self, dt_s: float, u_phys: np.ndarray) -> list[PlantEvent]:
        """Advance ``dt_s`` with leg forces ``u_phys`` (N, physical order) held."""
        t_end = self.t + dt_s
        if self.mode == "walking":
            return self._walk(t_end, u_phys)
        if self.mode == "fallen":
            self._topple(t_end - self.t)
        self.t = t_end
        return []

    def _walk(self, t_end: float, u_phys: np.ndarray) -> list[PlantEvent]:
        events: list[PlantEvent] = []
        while self.t < t_end:
            self.p[P_U1] = u_phys[self.stance]
            self.p[P_U2] = u_phys[1 - self.stance]
            status, t, y = integrate_held(self.t, self.y, self.p, t_end)
            self.y = y
            self.t = t
            if status == fast.STATUS_TIME_UP:
                self.t = t_end
                break
            if status == EV_FOOT_DOWN:
                if y[4] <= y[0]:
                    events.append(self._fail("scuff"))
                    break
                q = y[:N_Q].copy()
                qd_minus = y[N_Q : 2 * N_Q].copy()
                # the joint keeps its rate through the impact unless the rule locks it
                kept = qd_minus[7] if self.p[P_IMPACT] > 0.5 else 0.0
                qd_plus = impact(q, qd_minus, self.p, kept)
                if qd_plus[1] < -1e-9:
                    events.append(self._fail("no_liftoff"))
                    break
                self.y[:N_Q] = relabel(q)
                self.y[N_Q : 2 * N_Q] = relabel(qd_plus)
                if self.disturbance.active:
                    dw = self.disturbance.draw(self._rng, 1)[0]
                    self.y[N_Q : 2 * N_Q] = kick_rates(
                        self.y[:N_Q], self.y[N_Q : 2 * N_Q], self.params, dw[0], dw[1]
                    )
                self.stance = 1 - self.stance
                self.strikes += 1
                events.append(PlantEvent(t, "strike", foot=self.stance))
                continue
            events.append(self._fail(_FAILURE_OF_EVENT.get(status, "integrator")))
            break
        if self.mode != "walking":
            self.advance(t_end - self.t, u_phys)
        return events

    def _fail(self, reason: str) -> PlantEvent:
        self.failure = reason
        qd = self.y[N_Q : 2 * N_Q]
        if reason == "fall_backward":
            self.mode = "stalled"
            qd[:] = 0.0
        else:
            self.mode = "fallen"
            self._fall_rate = max(abs(qd[2]), 0.2)
        return PlantEvent(self.t, "failure", reason=reason)

    def _topple(self, dt_s: float) -> None:
        """The stiff body rotates forward about the stance foot until it lies down."""
        y = self.y
        th = y[2]
        if th >= LYING_RAD:
            y[N_Q:] = 0.0
            return
        r = self.params.l_3_m + y[3] + self.params.R_m
        n = max(1, int(dt_s / 1e-4))
        h = dt_s / n
        w = self._fall_rate
        for _ in range(n):
            w += h * self.params.g_m_s2 / r * math.sin(max(th, 0.05))
            th += h * w
        th = min(th, LYING_RAD)
        d = th - y[2]
        y[2] = th
        y[6] += d  # the hip angle is locked
        y[N_Q + 2] = w
        y[N_Q + 6] = w
        self._fall_rate = w


@jit
def plant_legs(y, stance):
    """Rows (l, l', theta, theta') of physical legs 0 and 1 from the model-labelled state."""
    m = np.empty((2, 4))
    for model_leg in range(2):
        phys = stance if model_leg == 0 else 1 - stance
        o = 4 * model_leg
        m[phys, 0] = y[o + 3]
        m[phys, 1] = y[N_Q + o + 3]
        m[phys, 2] = y[o + 2]
        m[phys, 3] = y[N_Q + o + 2]
    return m


@jit
def board_actuation(y, stance, meas, l_d, v_d, a_d, p, u, alpha, limit, passive):
    """One period of the board's actuator loop, in physical leg order; updates ``u``.

    Eqs. 14-20 at the measured state give the commanded forces (zero when ``passive``);
    the actuators deliver them through a first-order lag (``alpha`` per period) and
    saturate at +-``limit``. ``meas`` has the measured rows (l, l', theta, theta') by
    physical leg; the rest of the state (foot positions) the board takes from the
    constraints, here the plant's own. ``l_d``, ``v_d``, ``a_d``: setpoints by leg.
    """
    u_cmd = np.zeros(2)
    if not passive:
        q = y[0:N_Q].copy()
        qd = y[N_Q : 2 * N_Q].copy()
        sp = np.empty(6)
        for model_leg in range(2):
            phys = stance if model_leg == 0 else 1 - stance
            o = 4 * model_leg
            q[o + 3] = meas[phys, 0]
            qd[o + 3] = meas[phys, 1]
            q[o + 2] = meas[phys, 2]
            qd[o + 2] = meas[phys, 3]
            sp[3 * model_leg] = l_d[phys]
            sp[3 * model_leg + 1] = v_d[phys]
            sp[3 * model_leg + 2] = a_d[phys]
        u_model = board_force(q, qd, p, sp)
        u_cmd[stance] = u_model[0]
        u_cmd[1 - stance] = u_model[1]
    for k in range(2):
        uk = u[k] + alpha * (u_cmd[k] - u[k])
        u[k] = min(limit, max(-limit, uk))
