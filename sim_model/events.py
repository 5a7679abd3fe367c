"""The event functions that end a step: heel strike, and the ways a step fails.

Each is a smooth function of the state that crosses zero downwards when its
event happens; both integrators locate the first such crossing.
"""

from __future__ import annotations

import math

from sim_model._jit import jit
from sim_model.params import P_HIPMIN, P_L3, P_R, P_THFALL

#: Event indices, in the order of ``step_events``' output.
EV_FOOT_DOWN, EV_STANCE_REVERSED, EV_FALL_FORWARD, EV_HIP_LOW = range(4)
N_EVENTS = 4
EVENT_NAMES = ("foot_down", "fall_backward", "fall_forward", "hip_too_low")


@jit
def step_events(t, y, p, out):
    """Write the four event functions at (t, y) into ``out``.

    0 foot_down: swing-foot arc centre height above R (its lowest point above ground);
    1 fall_backward: stance-leg angular velocity (the walker rocks back when it reverses);
    2 fall_forward: theta_fall - stance angle;
    3 hip_too_low: hip height - hip_min.
    """
    out[0] = y[5] - p[P_R]
    out[1] = y[8 + 2]
    out[2] = p[P_THFALL] - y[2]
    out[3] = y[1] + (p[P_L3] + y[3]) * math.cos(y[2]) - p[P_HIPMIN]


@jit
def step_event_rates(y, f, p, out):
    """The time derivatives of ``step_events`` at y, with y' = f, into ``out``."""
    out[0] = f[5]
    out[1] = f[8 + 2]
    out[2] = -f[2]
    out[3] = f[1] + f[3] * math.cos(y[2]) - (p[P_L3] + y[3]) * math.sin(y[2]) * f[2]
