"""The swing-leg trajectory of eq. 13 and the rule for the stance leg.

The host (or the model) resets the trajectory clock at every heel strike: the
paper's walking-cycle resetting system. The swing leg follows eq. 13 from the
moment it lifts off. The paper leaves open what the new stance leg does when the
heel strike comes before T_set (it does, at about 0.87 T_set, a few mm short of
full length). Two rules, chosen by ``WalkerParams.stance_rule``:

- ``finish`` (default): the new stance leg keeps following eq. 13 on the clock it
  started as a swing leg, so it completes its extension to l_2max. This is the
  natural reading of "the swing trajectory", and it is what walks.
- ``hold``: the new stance leg holds the length it had at impact until it lifts off.
"""

from __future__ import annotations

import math

from sim_model._jit import jit
from sim_model.params import P_A, P_LMAX, P_T


@jit
def swing_trajectory(tau, lmax, A, T):
    """Eq. 13 and its first two time derivatives at trajectory time ``tau`` (s)."""
    if tau <= 0.0 or tau >= T:
        return lmax, 0.0, 0.0
    w = math.pi / T
    s = math.sin(w * tau)
    c = math.cos(w * tau)
    l_d = lmax - A * s * s * s
    l_dot = -3.0 * A * w * s * s * c
    l_ddot = -3.0 * A * w * w * (2.0 * s * c * c - s * s * s)
    return l_d, l_dot, l_ddot


@jit
def desired_lengths(t, tau0, hold, l_hold, p):
    """Setpoints (stance, swing), each (position, velocity, acceleration), at step time ``t``.

    ``tau0`` is the stance leg's own trajectory time at the start of the step
    (the previous step's duration under the ``finish`` rule).
    """
    lmax = p[P_LMAX]
    A = p[P_A]
    T = p[P_T]
    if hold:
        stance = (l_hold, 0.0, 0.0)
    else:
        stance = swing_trajectory(t + tau0, lmax, A, T)
    return stance, swing_trajectory(t, lmax, A, T)
