"""The impact map (eq. 10) applied to measured heel strikes, compiled, many at once.

``rig calibrate`` compares every recorded strike's rates after the impact with what the
impact law gives from the state measured just before it (``rig.strikes``); fitting the
walker's parameters to them evaluates that thousands of times, so the state
reconstruction and the impact run here, compiled, over all strikes in one call.

A measured strike is a row of ``STRIKE_COLUMNS``: the stance and landing legs' angles,
telescopic lengths and angular rates, and the landing leg's telescopic rate.
"""

from __future__ import annotations

import math

import numpy as np

from sim_model._jit import jit
from sim_model.dynamics import N_Q, N_Y, impact, relabel
from sim_model.integrators.fast import STATUS_TIME_UP
from sim_model.integrators.held import integrate_held
from sim_model.params import P_L3, P_R, P_U1, P_U2, P_UEXT, P_UMAX

STRIKE_COLUMNS = (
    "theta_stance_rad", "theta_landing_rad", "l_stance_m", "l_landing_m",
    "dtheta_stance_rad_s", "dtheta_landing_rad_s", "dl_landing_m_s",
)  # fmt: skip


@jit
def pre_impact_state(row, R_m, l_3_m):
    """(q, qdot) in the model's coordinates (``sim_model.dynamics``: per leg the foot
    centre's x, z, the angle and the telescopic length) from a measured strike ``row``:
    the stance foot rolling (x = R theta, z = R), the legs meeting at the hip, the stance
    leg's length held."""
    th1, th2, l1, l2, w1, w2, dl2 = row[0], row[1], row[2], row[3], row[4], row[5], row[6]
    dl1 = 0.0
    r1 = l_3_m + l1
    r2 = l_3_m + l2
    x1 = R_m * th1
    z1 = R_m
    hx = x1 + r1 * math.sin(th1)
    hz = z1 + r1 * math.cos(th1)
    dx1 = R_m * w1
    dhx = dx1 + dl1 * math.sin(th1) + r1 * math.cos(th1) * w1
    dhz = dl1 * math.cos(th1) - r1 * math.sin(th1) * w1
    q = np.empty(N_Q)
    qd = np.empty(N_Q)
    q[0], q[1], q[2], q[3] = x1, z1, th1, l1
    q[4], q[5], q[6], q[7] = hx - r2 * math.sin(th2), hz - r2 * math.cos(th2), th2, l2
    qd[0], qd[1], qd[2], qd[3] = dx1, 0.0, w1, dl1
    qd[4] = dhx - dl2 * math.sin(th2) - r2 * math.cos(th2) * w2
    qd[5] = dhz - dl2 * math.cos(th2) + r2 * math.sin(th2) * w2
    qd[6], qd[7] = w2, dl2
    return q, qd


@jit
def rates_after(strikes, p, keep_stance_rate):
    """(n, 2): the (new stance, new swing) rates the impact law gives for each row of
    ``strikes`` (n, 7), the walker ``p`` (``WalkerParams.to_array``): eq. 12's lock, or the
    landing leg keeping its telescopic rate if ``keep_stance_rate``."""
    n = strikes.shape[0]
    out = np.empty((n, 2))
    for k in range(n):
        q, qd = pre_impact_state(strikes[k], p[P_R], p[P_L3])
        kept = qd[7] if keep_stance_rate else 0.0
        qd_plus = impact(q, qd, p, kept)
        out[k, 0] = qd_plus[6]
        out[k, 1] = qd_plus[2]
    return out


#: Integration restarts after an event inside one interval before giving up on it.
_MAX_RESTARTS = 8


@jit
def rates_after_held(strikes, times, forces, p, keep_stance_rate):
    """(n, m, 2): the (new stance, new swing) rates at ``m`` sample times after each
    strike: the impact law applied to the strike's row (n, 7), then the continuous
    dynamics (eq. 3) integrated under the forces each interval held, as the virtual
    robot's plant does (``sim_model.integrators.held``: one RK4 step per interval).

    ``times`` (n, m): each sample's time after the impact (s, increasing, > 0);
    ``forces`` (n, m, 2): the (new stance, new swing) forces (N) held from the previous
    sample (the impact, for the first) to each sample."""
    n, m = times.shape
    out = np.empty((n, m, 2))
    q_p = p.copy()
    q_p[P_UEXT] = 1.0
    q_p[P_UMAX] = 1e300
    y = np.zeros(N_Y)
    for k in range(n):
        q, qd = pre_impact_state(strikes[k], p[P_R], p[P_L3])
        kept = qd[7] if keep_stance_rate else 0.0
        qd_plus = impact(q, qd, p, kept)
        y[:] = 0.0
        y[0:N_Q] = relabel(q)
        y[N_Q : 2 * N_Q] = relabel(qd_plus)
        t = 0.0
        for j in range(m):
            q_p[P_U1] = forces[k, j, 0]
            q_p[P_U2] = forces[k, j, 1]
            for _ in range(_MAX_RESTARTS):  # an event (the swing foot's scuff) only restarts
                status, t_new, y_new = integrate_held(t, y, q_p, times[k, j])
                y[:] = y_new
                t = t_new
                if status == STATUS_TIME_UP:
                    break
            t = times[k, j]
            out[k, j, 0] = y[N_Q + 2]
            out[k, j, 1] = y[N_Q + 6]
    return out
