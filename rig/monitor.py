"""The trial monitor: steps, strides, distance and the end of the walk, from sensors alone.

Pure logic (no I/O, no clock of its own), so the same code judges a trial on the real
robot, on the virtual one, and in tests. It sees what the host sees: decoded states
and accepted heel strikes. Geometry is the model's (sim_model.params docstring): the
stance foot rolls, its contact point directly below the foot-arc centre, so the
contact advances by R dtheta while the leg turns, and at a heel strike the new
contact lies ahead of the old one by the feet's separation

    separation = (l_3 + l_trail) sin(theta_trail) - (l_3 + l_lead) sin(theta_lead).

A step's stride is how far the contact point advanced over it (rolling, then the
separation): the model's ``StepRecord.step_length_m``, so rig and model compare.

A walk ends (``check``) at the track's end, at max_steps, when no heel strike comes
within step_timeout_s, when a leg angle passes theta_fall, or when the hip drops below
hip_min. ``outcome`` turns the reason and the step count into the explicit outcome. A
walk that reaches the track's end before min_steps is ``track_too_short``: an abort
(the rig, not the walker, ended it), so it counts neither as a success nor as a fall.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from rig.contact import ContactTracker
from rig.protocol import SuccessCriterion
from rig.records import HeelStrike, StateSample, Step
from sim_model.params import WalkerParams

#: Reasons that end a walk by itself (success or fall, by the step count).
WALK_ENDINGS = ("track_end", "max_steps", "step_timeout", "leg_angle_limit", "hip_too_low")


def outcome(reason: str, steps: int, min_steps: int) -> str:
    """``success``/``fall`` for a walk that ended by itself; ``abort`` for anything else."""
    if reason not in WALK_ENDINGS:
        return "abort"
    return "success" if steps >= min_steps else "fall"


def separation_m(params: WalkerParams, s: StateSample, lead: int) -> float:
    """Distance between the contact points when leg ``lead`` (1 or 2) has just landed."""
    l3 = params.l_3_m
    th = {1: s.theta1_rad, 2: s.theta2_rad}
    ln = {1: s.l1_m, 2: s.l2_m}
    trail = 3 - lead
    return (l3 + ln[trail]) * math.sin(th[trail]) - (l3 + ln[lead]) * math.sin(th[lead])


@dataclass
class WalkEnd:
    reason: str
    detail: str
    t_host_s: float


class TrialMonitor:
    def __init__(self, params: WalkerParams, success: SuccessCriterion) -> None:
        self.params = params
        self.success = success
        self.steps: list[Step] = []
        self.launch_s: float | None = None
        self.t0_s = 0.0
        """Host time of the trial clock's zero (arming)."""
        self.contact = ContactTracker(params.R_m, stance=1)
        self._last_strike_s: float | None = None
        self._history: deque[StateSample] = deque(maxlen=64)
        self.latest: StateSample | None = None

    # --- inputs --------------------------------------------------------------------

    @property
    def stance(self) -> int:
        return self.contact.stance or 1

    @property
    def distance_m(self) -> float:
        return self.contact.strike_x_m

    @property
    def contact_x_m(self) -> float:
        return self.contact.x_m

    def launch(self, t_host_s: float, stance: int = 1) -> None:
        self.launch_s = t_host_s
        self.contact = ContactTracker(self.params.R_m, stance=stance)

    def on_state(self, s: StateSample) -> float:
        """Record a state; returns the stance foot's contact x (m from the launch point)."""
        self._history.append(s)
        self.latest = s
        if self.launch_s is not None:
            self.contact.state(s)
        return self.contact.x_m

    def on_strike(
        self, foot: int, t_strike_host_s: float, t_board_s: float, t_rx_s: float, count: int
    ) -> tuple[HeelStrike, Step]:
        """An accepted heel strike of ``foot``: the step it ends, and its record."""
        s = self._state_near(t_strike_host_s)
        sep = separation_m(self.params, s, foot) if s is not None else math.nan
        prev = self._last_strike_s if self._last_strike_s is not None else self.launch_s
        period = t_strike_host_s - prev if prev is not None else math.nan
        t_trial = t_strike_host_s - self.t0_s
        # the contact advanced by rolling on the old stance foot, then by the separation
        if s is not None:
            self.on_state(s)
        stride = (self.contact.x_m - self.contact.strike_x_m) + sep
        self.contact.strike(foot, stride)
        self._last_strike_s = t_strike_host_s
        step = Step(len(self.steps), foot, t_trial, period, stride, t_rx_s)
        self.steps.append(step)
        hs = HeelStrike(t_rx_s, t_trial, t_board_s, t_strike_host_s, foot, count, step.index)
        return hs, step

    def _state_near(self, t: float) -> StateSample | None:
        if not self._history:
            return None
        return min(self._history, key=lambda s: abs(s.t_host_s - t))

    # --- the end of the walk ---------------------------------------------------------

    def check(self, t_host_s: float) -> WalkEnd | None:
        """Has the walk ended? (None while it goes on.)"""
        c, p = self.success, self.params
        n = len(self.steps)
        if self.distance_m >= c.track_length_m:
            if n < c.min_steps:  # the rig cut the walk short: no verdict on walking
                return WalkEnd(
                    "track_too_short",
                    f"the track's end ({c.track_length_m:g} m) came after {n} of "
                    f"{c.min_steps} steps",
                    t_host_s,
                )
            return WalkEnd("track_end", f"{self.distance_m:.2f} m walked", t_host_s)
        if c.max_steps is not None and n >= c.max_steps:
            return WalkEnd("max_steps", f"{n} steps", t_host_s)
        last = self._last_strike_s if self._last_strike_s is not None else self.launch_s
        if last is not None and t_host_s - last > c.step_timeout_s:
            return WalkEnd("step_timeout", f"no heel strike for {t_host_s - last:.2f} s", t_host_s)
        s = self.latest
        if s is not None and self.launch_s is not None:
            for leg, th in ((1, s.theta1_rad), (2, s.theta2_rad)):
                if abs(th) > p.theta_fall_rad:
                    return WalkEnd("leg_angle_limit", f"leg {leg} at {th:+.2f} rad", t_host_s)
            th, ln = (s.theta1_rad, s.l1_m) if self.stance == 1 else (s.theta2_rad, s.l2_m)
            hip = p.R_m + (p.l_3_m + ln) * math.cos(th)
            if hip < p.hip_min_m:
                return WalkEnd("hip_too_low", f"hip at {hip:.3f} m", t_host_s)
        return None

    # --- summary ---------------------------------------------------------------------

    @property
    def n_steps(self) -> int:
        return len(self.steps)

    def mean_stride_m(self) -> float:
        v = [s.stride_m for s in self.steps if math.isfinite(s.stride_m)]
        return sum(v) / len(v) if v else math.nan

    def walking_time_s(self) -> float:
        if not self.steps or self.launch_s is None:
            return 0.0
        return self.steps[-1].t_trial_s - (self.launch_s - self.t0_s)
