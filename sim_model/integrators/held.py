"""One control period under held forces: classical RK4, with events located by bisection.

The virtual robot's board holds its actuator forces for one period (1 ms), so within a
period the motion is the passive walker's under constant forces: no stiff feedback
loop inside the step, time scales of tens of milliseconds. One RK4 step per period is
then accurate: over 300 periods the state stays within 1e-8 of DOP853 at rtol 1e-12
(``tests/sim_model/test_held_integrator.py``), at a quarter of the adaptive method's
cost (7 us against 27 us per period), which matters at 1000 calls per simulated second.

Events (``sim_model.events``) fire as in ``fast.integrate_step``: when an event
function goes from >= 0 to <= 0 over a sub-step; the crossing is then located by
bisection, integrating from the sub-step's start to the trial time.
"""

from __future__ import annotations

import numpy as np

from sim_model._jit import jit
from sim_model.dynamics import rhs
from sim_model.events import N_EVENTS, step_events
from sim_model.integrators.fast import STATUS_TIME_UP

N_SUB = 1
"""RK4 steps per call."""


@jit
def _rk4(t, y, h, p, k1, k2, k3, k4, ys, out):
    rhs(t, y, p, k1)
    for i in range(y.size):
        ys[i] = y[i] + 0.5 * h * k1[i]
    rhs(t + 0.5 * h, ys, p, k2)
    for i in range(y.size):
        ys[i] = y[i] + 0.5 * h * k2[i]
    rhs(t + 0.5 * h, ys, p, k3)
    for i in range(y.size):
        ys[i] = y[i] + h * k3[i]
    rhs(t + h, ys, p, k4)
    for i in range(y.size):
        out[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@jit
def integrate_held(t0, y0, p, t1):
    """Integrate from (t0, y0) to t1 or the first event: (status, t, y), as ``fast``."""
    n = y0.size
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    ys = np.empty(n)
    y = y0.copy()
    y_new = np.empty(n)
    g_old = np.empty(N_EVENTS)
    g_new = np.empty(N_EVENTS)
    step_events(t0, y, p, g_old)
    h = (t1 - t0) / N_SUB
    t = t0
    for s in range(N_SUB):
        t_new = t1 if s == N_SUB - 1 else t + h
        hs = t_new - t
        _rk4(t, y, hs, p, k1, k2, k3, k4, ys, y_new)
        step_events(t_new, y_new, p, g_new)
        first = -1
        t_first = t_new
        for k in range(N_EVENTS):
            if g_old[k] >= 0.0 and g_new[k] <= 0.0:
                lo = 0.0
                hi = hs
                g = np.empty(N_EVENTS)
                while hi - lo > 1e-13:
                    mid = 0.5 * (lo + hi)
                    _rk4(t, y, mid, p, k1, k2, k3, k4, ys, y_new)
                    step_events(t + mid, y_new, p, g)
                    if g[k] <= 0.0:
                        hi = mid
                    else:
                        lo = mid
                if first < 0 or t + hi < t_first:
                    first = k
                    t_first = t + hi
        if first >= 0:
            _rk4(t, y, t_first - t, p, k1, k2, k3, k4, ys, y_new)
            return first, t_first, y_new
        y[:] = y_new
        g_old[:] = g_new
        t = t_new
    return STATUS_TIME_UP, t1, y
