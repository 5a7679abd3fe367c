"""The host's gait controller: eq. 13 streamed as setpoints, reset at every heel strike.

This is the paper's walking-cycle resetting system. Each leg's trajectory clock starts
when it lifts off: at launch for the first swing leg, then at every heel strike for
the leg that trails. The swing leg follows eq. 13 from its lift-off; the new stance
leg keeps following it on its own clock (``stance_rule: finish``), completing its
extension to l_2max. At launch the stance leg is straight (its clock one T_set old).

A heel strike resets the clock at the board's timestamp of the strike (mapped to host
time), not at its arrival, so transport and debounce delays do not shift the gait.
A strike reported by the stance foot, or sooner than ``min_step_s`` after the last
one, is a switch bounce: it is counted and ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.board_client import HeelStrikeEvent, Setpoint
from drivers.codec import Mode
from sim_model.control import swing_trajectory
from sim_model.params import WalkerParams

#: Eq. 13 as plain Python: called twice per command from Python, where the compiled
#: version's dispatch costs more than the arithmetic.
_eq13 = getattr(swing_trajectory, "py_func", swing_trajectory)


@dataclass(frozen=True)
class StrikeVerdict:
    accepted: bool
    reason: str = ""
    """Why a strike was ignored: ``before_launch``, ``stance_foot`` or ``too_soon``."""


class GaitController:
    def __init__(self, params: WalkerParams, min_step_s: float = 0.15) -> None:
        self.l_max_m = params.l_2max_m
        self.A_m = params.A_m
        self.T_s = params.T_set_s
        self.min_step_s = min_step_s
        self.stance = 1
        self._liftoff_s = {1: 0.0, 2: 0.0}
        self.last_strike_s: float | None = None
        self.launch_s: float | None = None
        self.ignored = 0

    def launch(self, t_s: float, stance: int = 1) -> None:
        self.stance = stance
        swing = 3 - stance
        self._liftoff_s = {swing: t_s, stance: t_s - self.T_s}
        self.launch_s = t_s
        self.last_strike_s = None

    @property
    def swing(self) -> int:
        return 3 - self.stance

    def on_heel_strike(self, ev: HeelStrikeEvent) -> StrikeVerdict:
        if self.launch_s is None or ev.t_host_s < self.launch_s:
            self.ignored += 1  # the operator handling the robot before the launch
            return StrikeVerdict(False, "before_launch")
        if ev.foot != self.swing:
            self.ignored += 1
            return StrikeVerdict(False, "stance_foot")
        last = self.last_strike_s if self.last_strike_s is not None else self.launch_s
        if last is not None and ev.t_host_s - last < self.min_step_s:
            self.ignored += 1
            return StrikeVerdict(False, "too_soon")
        self.stance = ev.foot
        self._liftoff_s[self.swing] = ev.t_host_s
        self.last_strike_s = ev.t_host_s
        return StrikeVerdict(True)

    def setpoint(self, t_s: float) -> Setpoint | None:
        """TRACK setpoints at ``t_s``; None before launch (the client then holds)."""
        if self.launch_s is None:
            return None
        lift = self._liftoff_s
        l1, v1, _ = _eq13(t_s - lift[1], self.l_max_m, self.A_m, self.T_s)
        l2, v2, _ = _eq13(t_s - lift[2], self.l_max_m, self.A_m, self.T_s)
        return Setpoint(Mode.TRACK, l1, l2, v2 if self.stance == 1 else v1, self.stance)
