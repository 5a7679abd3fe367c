"""The reference path: scipy's solve_ivp (DOP853) with its own event location.

Slow and simple: this is what checks the fast path. It drives the same
right-hand side (compiled, or plain Python under NUMBA_DISABLE_JIT=1).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from sim_model.dynamics import rhs
from sim_model.events import N_EVENTS, step_events
from sim_model.integrators.fast import STATUS_STEP_TOO_SMALL, STATUS_TIME_UP


def _event(k: int, p: np.ndarray):
    out = np.empty(N_EVENTS)

    def g(t: float, y: np.ndarray) -> float:
        step_events(t, y, p, out)
        return out[k]

    g.terminal = True
    g.direction = -1
    return g


def integrate_step(t0, y0, p, t_bound, rtol, atol, rhs_fn=rhs, peak_force=True):
    """Same contract as ``sim_model.integrators.fast.integrate_step``.

    ``rhs_fn`` may be ``sim_model.dynamics.rhs_paper`` (the benchmark's baseline);
    ``peak_force=False`` skips the peak-force pass (returned as nan).
    """

    def f(t: float, y: np.ndarray) -> np.ndarray:
        dy = np.empty_like(y)
        rhs_fn(t, y, p, dy)
        return dy

    sol = solve_ivp(
        f,
        (t0, t_bound),
        np.asarray(y0, dtype=float),
        method="DOP853",
        rtol=rtol,
        atol=atol,
        events=[_event(k, p) for k in range(N_EVENTS)],
    )
    scratch = np.empty(len(y0))
    peak = 0.0 if peak_force else float("nan")
    for i in range(sol.t.size if peak_force else 0):
        u = rhs_fn(sol.t[i], sol.y[:, i], p, scratch)
        peak = max(peak, abs(u[0]), abs(u[1]))
    n_acc = sol.t.size - 1
    if sol.status == 1:
        hits = [(ev[0], k) for k, ev in enumerate(sol.t_events) if ev.size]
        t_ev, k = min(hits)
        return k, float(t_ev), sol.y_events[k][0].copy(), sol.nfev, n_acc, peak
    if sol.status == 0:
        return STATUS_TIME_UP, float(sol.t[-1]), sol.y[:, -1].copy(), sol.nfev, n_acc, peak
    return STATUS_STEP_TOO_SMALL, float(sol.t[-1]), sol.y[:, -1].copy(), sol.nfev, n_acc, peak
