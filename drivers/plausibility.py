"""What a valid frame may say of the walker's body: checks that cost nothing.

CRC and counters protect a frame's integrity, not its truth: a frame with a valid CRC
and the next counter is the board's, and is taken as such (a second host on the bus
can forge both; that is the bus's trust boundary, not the codec's). What a frame says
can still be impossible for the robot, and then it is rejected like a corrupted one
(counted by reason in the client's ``decoder.stats``, never acted on):

- ``implausible_angle``: a leg angle beyond its mechanical range (a leg cannot pass
  the horizontal with the robot upright; a sensor glitch or a mis-mapped frame);
- ``implausible_strike``: a heel strike of the foot the host has as stance while it
  streams TRACK (a bounce, a hand on the robot), or of a swing foot that the measured
  angles and lengths put well above the ground.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from drivers.codec import BoardState, LegAngles


class Implausible(enum.StrEnum):
    ANGLE = "implausible_angle"
    STRIKE = "implausible_strike"


@dataclass(frozen=True)
class Plausibility:
    l_3_m: float
    """The fixed leg length below the telescopic part, to the foot-arc centre (m)."""
    max_angle_rad: float = math.pi / 2 + 0.2
    """The legs' mechanical range: a leg angle from the vertical beyond this is a glitch."""
    max_clearance_m: float = 0.05
    """A swing foot this far above the ground (by the angles and lengths) cannot strike."""

    @classmethod
    def of(cls, params) -> Plausibility:
        """For a ``sim_model.params.WalkerParams``."""
        return cls(l_3_m=params.l_3_m)

    def angles(self, la: LegAngles) -> Implausible | None:
        lim = self.max_angle_rad
        if abs(la.theta1_rad) > lim or abs(la.theta2_rad) > lim:
            return Implausible.ANGLE
        return None

    def strike(self, foot: int, stance: int | None, bs: BoardState | None,
               la: LegAngles | None) -> Implausible | None:  # fmt: skip
        """``foot`` and ``stance`` are 1 or 2; ``stance`` None when not tracking."""
        if stance is None:
            return None
        if foot == stance:
            return Implausible.STRIKE
        if bs is None or la is None:
            return None
        # both foot arcs have radius R: the swing arc's lowest point is above the ground
        # by the difference of the arc centres' heights below the hip
        th = {1: la.theta1_rad, 2: la.theta2_rad}
        ln = {1: bs.l1_m, 2: bs.l2_m}
        clearance = (self.l_3_m + ln[stance]) * math.cos(th[stance]) - (
            self.l_3_m + ln[foot]
        ) * math.cos(th[foot])
        return Implausible.STRIKE if clearance > self.max_clearance_m else None
