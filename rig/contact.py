"""Where the stance foot touches the ground: the one derived view of the walk's progress.

The stance foot rolls: its contact point lies directly below the foot-arc centre, so it
advances by R dtheta while the leg turns (the model's x_1 = x_0 + R theta_1); at a heel
strike the new contact lies a stride ahead of the last strike's. The trial monitor
feeds it the strides it measures; the dashboard, live or replaying, the strides that
were recorded: both draw and count from this one tracker.
"""

from __future__ import annotations

import math

from rig.records import StateSample


def rolled_contact_x(strike_x_m: float, theta_at_strike: float, theta: float, R_m: float) -> float:
    """The stance foot's contact point after rolling from its heel strike: the arc centre
    moves by R dtheta (the model's x_1 = x_0 + R theta_1)."""
    return strike_x_m + R_m * (theta - theta_at_strike)


class ContactTracker:
    """The stance foot's contact x (m from the launch point), from states and strides."""

    def __init__(self, R_m: float, stance: int | None = None) -> None:
        self.R = R_m
        self.stance = stance
        """The leg rolling now; None: take the first state's."""
        self.strike_x_m = 0.0
        """Where the last heel strike put the contact: the distance walked."""
        self.x_m = 0.0
        self._theta0: float | None = None

    def state(self, s: StateSample) -> float:
        """The contact after this state's rolling; until a strike arrives, the foot that
        was struck last keeps rolling."""
        if self.stance is None:
            self.stance = s.stance_leg
        theta = s.theta1_rad if self.stance == 1 else s.theta2_rad
        if self._theta0 is None:
            self._theta0 = theta
        self.x_m = rolled_contact_x(self.strike_x_m, self._theta0, theta, self.R)
        return self.x_m

    def strike(self, foot: int, stride_m: float) -> float:
        """Leg ``foot`` struck a stride ahead of the last strike (a stride that could not
        be measured moves nothing); it rolls from here."""
        if math.isfinite(stride_m):
            self.strike_x_m += stride_m
        self.x_m = self.strike_x_m
        self.stance, self._theta0 = foot, None
        return self.strike_x_m
