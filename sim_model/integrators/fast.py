"""The fast path: one whole step integrated in compiled code.

A numba port of scipy's DOP853 (same coefficients, error norm, step-size
control and 7th-order dense output), driving the walker's right-hand side
directly, with event location by bisection on the dense output. Because it is
the same method as the reference path, the two agree to the tolerance, not
merely to the physics. It is specialised to ``sim_model.dynamics.rhs`` (numba
cannot cache a function that takes another function as an argument).
"""

from __future__ import annotations

import math

import numpy as np
from numba import literally
from scipy.integrate._ivp import dop853_coefficients as _c

from sim_model._jit import jit
from sim_model.dynamics import rhs, rhs_lag, rhs_mech, workspace
from sim_model.events import N_EVENTS, step_event_rates, step_events

_NS = _c.N_STAGES  # 12
_A = np.ascontiguousarray(_c.A)
_B = np.ascontiguousarray(_c.B)
_C = np.ascontiguousarray(_c.C)
_E3 = np.ascontiguousarray(_c.E3)
_E5 = np.ascontiguousarray(_c.E5)
_D = np.ascontiguousarray(_c.D)
_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ERR_EXP = -1.0 / 8.0
_INVPHI = (math.sqrt(5.0) - 1.0) / 2.0
#: The stages of a step in time order, and where they sit in it (0..1): the points
#: where the step knows the derivative. Stage 11 (also at 1) gives way to the
#: derivative at the accepted end, K[12].
_NODES = np.array(sorted(range(_NS - 1), key=lambda s: _C[s]) + [_NS])
_NODE_C = np.ascontiguousarray(np.append(_C[_NODES[:-1]], 1.0))
#: The longest step whose dense output alone may decide an event (``integrate_motion``).
_H_CONFIRM = 2e-3
#: How near zero an event function's extremum inside a step must come to be looked at
#: on a short step: 1 mm of foot clearance, 0.01 rad/s of stance rate, 1 mrad of stance
#: angle, 1 mm of hip height (``sim_model.events``).
_MARGIN = np.array([1e-3, 1e-2, 1e-3, 1e-3])

#: ``_integrate``'s ``mech`` for the motion with the actuators' lag (``integrate_motion_lag``);
#: True (1) is the motion alone, False the motion with the work integrals.
LAG = 2

#: Outcomes of ``integrate_step`` besides an event index.
STATUS_TIME_UP = -1
STATUS_STEP_TOO_SMALL = -2


@jit
def _f(mech, ws, t, y, p, dy):
    """The right-hand side: ``rhs`` (18 states, with the work integrals), or with ``mech``
    ``rhs_mech`` (the 16 mechanical states, on the scratch arrays ``ws``), or with
    ``mech == LAG`` ``rhs_lag`` (the 16 and the two delivered forces).

    ``mech`` is compiled in as a constant (``literally``), here and in ``_integrate``, so
    each path holds only its own code (and ``integrate_step`` compiles as fast as before).
    """
    literally(mech)
    if mech == LAG:
        return rhs_lag(t, y, p, dy, ws)
    if mech:
        return rhs_mech(t, y, p, dy, ws)
    return rhs(t, y, p, dy)


@jit
def _norm(v):
    return math.sqrt(np.sum(v * v) / v.size)


@jit
def _initial_step(t0, y0, f0, p, t_bound, rtol, atol, fev, mech, ws):
    """scipy's select_initial_step (Hairer, Norsett, Wanner II.4)."""
    scale = atol + np.abs(y0) * rtol
    d0 = _norm(y0 / scale)
    d1 = _norm(f0 / scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, t_bound - t0)
    f1 = np.empty_like(y0)
    _f(mech, ws, t0 + h0, y0 + h0 * f0, p, f1)
    fev[0] += 1
    d2 = _norm((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, t_bound - t0)


@jit
def _dense_coefficients(t_old, y_old, y_new, f_new, h, K, p, fev, mech, ws):
    """The 7 rows F of scipy's Dop853DenseOutput (three extra stages)."""
    n = y_old.size
    ys = np.empty(n)
    for s in range(_NS + 1, _c.N_STAGES_EXTENDED):
        _stage_point(y_old, h, K, s, ys)
        _f(mech, ws, t_old + _C[s] * h, ys, p, K[s])
        fev[0] += 1
    F = np.empty((7, n))
    for i in range(n):
        delta_y = y_new[i] - y_old[i]
        F[0, i] = delta_y
        F[1, i] = h * K[0, i] - delta_y
        F[2, i] = 2.0 * delta_y - h * (f_new[i] + K[0, i])
        for r in range(4):
            acc = 0.0
            for j in range(_c.N_STAGES_EXTENDED):
                acc += _D[r, j] * K[j, i]
            F[3 + r, i] = h * acc
    return F


@jit
def _stage_point(y, h, K, s, out):
    """out = y + h * sum_j A[s, j] K[j] (the argument of stage s)."""
    for i in range(y.size):
        acc = 0.0
        for j in range(s):
            acc += _A[s, j] * K[j, i]
        out[i] = y[i] + h * acc


@jit
def _dense_eval(F, t_old, h, y_old, t):
    x = (t - t_old) / h
    y = np.zeros(y_old.size)
    for i in range(7):
        y += F[6 - i]
        if i % 2 == 0:
            y *= x
        else:
            y *= 1.0 - x
    return y + y_old


@jit
def integrate_step(t0, y0, p, t_bound, rtol, atol):
    """Integrate from (t0, y0) until the first event or ``t_bound``.

    Returns (status, t, y, nfev, n_accepted, peak_abs_u): ``status`` is the index
    of the event that ended the integration (see ``sim_model.events``), or
    STATUS_TIME_UP / STATUS_STEP_TOO_SMALL. Events fire when their function goes
    from >= 0 to <= 0 across an accepted step (scipy's rule for direction -1).
    """
    return _integrate(t0, y0, p, t_bound, rtol, atol, np.empty(0), False, workspace())


@jit
def integrate_motion(t0, y0, p, t_bound, rtol, atol, stops, ws):
    """``integrate_step`` of the motion alone: y0 = [q, qdot] (16 states, no work
    integrals, so the error control sees only the motion), on the scratch arrays ``ws``
    (``sim_model.dynamics.workspace()``), with breakpoints.

    ``stops`` (ascending) are times where the right-hand side is not smooth (a
    trajectory of eq. 13 ending: its third derivative jumps); no step straddles one,
    so the step-size control does not have to shrink its way across it.

    Events fire, as with ``integrate_step``, where an event function goes from >= 0 to
    <= 0, but they are also looked for inside each step, not only between its ends:
    where the function's rate (``step_event_rates``, known at every stage of the step)
    changes sign, its extremum there is located on the dense output
    (``_first_crossing``). So a foot that lifts off and sinks back, or dips into the
    ground and out again, within one step (a graze) is not missed as the steps grow
    with a looser tolerance; ``integrate_step`` finds such a dip only when one of its
    steps happens to end inside it. The dense output of a long step is not accurate
    enough to decide a graze of some micrometres, so an event found only between a
    step's ends, or an extremum that comes within ``_MARGIN`` of zero, is believed from
    a step of at most ``_H_CONFIRM`` (2 ms) alone; a longer step is redone at a quarter
    of its length.
    """
    return _integrate(t0, y0, p, t_bound, rtol, atol, stops, True, ws)


@jit
def integrate_motion_lag(t0, y0, p, t_bound, rtol, atol, stops, ws):
    """``integrate_motion`` with the actuators' lag: y0 = [q, qdot, u1, u2] (18 states,
    ``sim_model.dynamics.rhs_lag``). The forces are states of the error control too: at
    rtol 1e-4 their error is ~0.01 N of ~100 N, far below what moves a heel strike."""
    return _integrate(t0, y0, p, t_bound, rtol, atol, stops, LAG, ws)


@jit
def _golden(F, t_old, h, y_old, a, b, k, p, sign):
    """Golden-section search on [a, b] for the minimum of sign * (event function k) on
    the step's dense output, stopped at the first probe where it is <= 0. Returns that
    probe's time (inf if the minimum is above zero) and the minimum found."""
    g = np.empty(N_EVENTS)
    c = b - _INVPHI * (b - a)
    d = a + _INVPHI * (b - a)
    step_events(c, _dense_eval(F, t_old, h, y_old, c), p, g)
    gc = sign * g[k]
    step_events(d, _dense_eval(F, t_old, h, y_old, d), p, g)
    gd = sign * g[k]
    while True:
        if gc <= 0.0:
            return c, gc
        if gd <= 0.0:
            return d, gd
        if b - a <= 1e-13 * max(1.0, abs(b)):
            return math.inf, min(gc, gd)
        if gc < gd:
            b = d
            d = c
            gd = gc
            c = b - _INVPHI * (b - a)
            step_events(c, _dense_eval(F, t_old, h, y_old, c), p, g)
            gc = sign * g[k]
        else:
            a = c
            c = d
            gc = gd
            d = a + _INVPHI * (b - a)
            step_events(d, _dense_eval(F, t_old, h, y_old, d), p, g)
            gd = sign * g[k]


@jit
def _bisect(F, t_old, h, y_old, lo, hi, k, p):
    """The zero of event function k between lo (>= 0) and hi (<= 0), on the dense output."""
    g = np.empty(N_EVENTS)
    while hi - lo > 4e-16 * max(1.0, abs(hi)):
        mid = 0.5 * (lo + hi)
        step_events(mid, _dense_eval(F, t_old, h, y_old, mid), p, g)
        if g[k] <= 0.0:
            hi = mid
        else:
            lo = mid
    return hi


@jit
def _may_cross(g_old, g_new, rates):
    """Whether event function k can go from >= 0 to <= 0 inside the step, from its values
    at the ends and its rates at the stages (``rates``, in time order)."""
    if g_old >= 0.0 and g_new <= 0.0:
        return True
    for j in range(1, rates.size):
        if g_old >= 0.0 and rates[j - 1] < 0.0 and rates[j] > 0.0:
            return True  # a minimum: below zero?
        if g_old < 0.0 and rates[j - 1] > 0.0 and rates[j] < 0.0:
            return True  # a maximum: above zero, and down again after it?
    return False


@jit
def _first_crossing(F, t_old, h, y_old, t_new, g_old, g_new, rates, k, p):
    """The first time in the step where event function k goes from >= 0 to <= 0 (or inf);
    whether that rests on the dense output between the step's ends; and whether an
    extremum came within ``_MARGIN`` of zero without crossing it (a near miss).

    Between the stages where its rate changes sign lie its extrema: a maximum is
    searched for a value >= 0 (the function was above zero), then a minimum for one
    <= 0 (it came down again), on the dense output (``_golden``); the crossing between
    the two is found by bisection. With the function >= 0 at the step's start and
    <= 0 at its end and no dip between, this is the plain sign test.
    """
    last = rates.size - 1
    seen = g_old >= 0.0
    t_pos = t_old
    near = False
    for j in range(1, rates.size):
        a = max(t_pos, t_old + _NODE_C[max(j - 2, 0)] * h)
        b = t_old + _NODE_C[min(j + 1, last)] * h
        if a >= b:
            continue
        if not seen and rates[j - 1] > 0.0 and rates[j] < 0.0:
            tp, best = _golden(F, t_old, h, y_old, a, b, k, p, -1.0)
            if tp != math.inf:
                seen = True
                t_pos = tp
            elif best < _MARGIN[k]:
                near = True  # its maximum came within the margin below zero
        elif seen and rates[j - 1] < 0.0 and rates[j] > 0.0:
            tn, best = _golden(F, t_old, h, y_old, a, b, k, p, 1.0)
            if tn != math.inf:
                return _bisect(F, t_old, h, y_old, t_pos, tn, k, p), True, near
            if best < _MARGIN[k]:
                near = True
    if seen and g_new <= 0.0:
        return _bisect(F, t_old, h, y_old, t_pos, t_new, k, p), t_pos != t_old, near
    return math.inf, False, near


@jit
def _integrate(t0, y0, p, t_bound, rtol, atol, stops, mech, ws):
    """The integrator of ``integrate_step`` and ``integrate_motion`` (``mech``: the
    motion's right-hand side, and events inside steps). Without ``stops`` and ``mech``
    it performs exactly scipy's DOP853 sequence of operations."""
    literally(mech)
    n = y0.size
    K = np.zeros((_c.N_STAGES_EXTENDED, n))
    fev = np.zeros(1, dtype=np.int64)
    t = t0
    y = y0.copy()
    u = _f(mech, ws, t, y, p, K[0])
    fev[0] += 1
    peak = max(abs(u[0]), abs(u[1]))
    h = _initial_step(t, y, K[0], p, t_bound, rtol, atol, fev, mech, ws)
    g_old = np.empty(N_EVENTS)
    g_new = np.empty(N_EVENTS)
    rates = np.empty((_NODES.size, N_EVENTS))
    step_events(t, y, p, g_old)
    n_acc = 0
    rejected = False
    y_new = np.empty(n)
    f_new = np.empty(n)
    ys = np.empty(n)
    js = 0  # the next breakpoint
    while js < stops.size and stops[js] <= t:
        js += 1
    while True:
        h_min = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h < h_min:
            return STATUS_STEP_TOO_SMALL, t, y, fev[0], n_acc, peak
        h_wanted = h
        at_stop = js < stops.size and t + h >= stops[js] and stops[js] < t_bound
        if at_stop:
            h = stops[js] - t
        if t + h > t_bound:
            h = t_bound - t
        # --- one Runge-Kutta step (scipy rk_step) ---
        for s in range(1, _NS):
            _stage_point(y, h, K, s, ys)
            _f(mech, ws, t + _C[s] * h, ys, p, K[s])
        fev[0] += _NS - 1
        for i in range(n):
            acc = 0.0
            for j in range(_NS):
                acc += _B[j] * K[j, i]
            y_new[i] = y[i] + h * acc
        t_new = stops[js] if at_stop else t + h
        u = _f(mech, ws, t_new, y_new, p, f_new)
        u_abs = max(abs(u[0]), abs(u[1]))
        fev[0] += 1
        K[_NS] = f_new
        # --- error norm (scipy DOP853._estimate_error_norm) ---
        e5 = 0.0
        e3 = 0.0
        for i in range(n):
            scale = atol + max(abs(y[i]), abs(y_new[i])) * rtol
            a5 = 0.0
            a3 = 0.0
            for j in range(_NS + 1):
                a5 += _E5[j] * K[j, i]
                a3 += _E3[j] * K[j, i]
            e5 += (a5 / scale) ** 2
            e3 += (a3 / scale) ** 2
        if e5 == 0.0 and e3 == 0.0:
            err = 0.0
        else:
            err = abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)
        if not err < 1.0:  # NaN too: a step that blew up (a stiff lag) is no step
            h *= max(_MIN_FACTOR, _SAFETY * err**_ERR_EXP) if err >= 1.0 else _MIN_FACTOR
            rejected = True
            continue
        factor = _MAX_FACTOR if err == 0.0 else min(_MAX_FACTOR, _SAFETY * err**_ERR_EXP)
        if rejected:
            factor = min(1.0, factor)
        rejected = False
        n_acc += 1
        # --- events on the accepted step ---
        step_events(t_new, y_new, p, g_new)
        first = -1
        t_first = t_new
        first_interior = False
        doubtful = False
        F = np.empty((0, 0))
        if mech:
            for j in range(_NODES.size):
                step_event_rates(y, K[_NODES[j]], p, rates[j])
        for k in range(N_EVENTS):
            if mech:
                if not _may_cross(g_old[k], g_new[k], rates[:, k]):
                    continue
                if F.shape[0] == 0:
                    F = _dense_coefficients(t, y, y_new, f_new, h, K, p, fev, mech, ws)
                t_k, interior, near = _first_crossing(
                    F, t, h, y, t_new, g_old[k], g_new[k], rates[:, k], k, p
                )
                doubtful = doubtful or near
                if t_k == math.inf:
                    continue
            elif g_old[k] >= 0.0 and g_new[k] <= 0.0:
                if F.shape[0] == 0:
                    F = _dense_coefficients(t, y, y_new, f_new, h, K, p, fev, mech, ws)
                t_k = _bisect(F, t, h, y, t, t_new, k, p)
                interior = False
            else:
                continue
            if t_k < t_first or first < 0:
                first = k
                t_first = t_k
                first_interior = interior
        if (doubtful or (first >= 0 and first_interior)) and h > _H_CONFIRM:
            # found between the step's ends only, or missed narrowly: believed from a
            # short step alone
            h = max(0.25 * h, _H_CONFIRM)
            n_acc -= 1
            rejected = True
            continue
        if first >= 0:
            return first, t_first, _dense_eval(F, t, h, y, t_first), fev[0], n_acc, peak
        peak = max(peak, u_abs)
        t = t_new
        y[:] = y_new
        K[0] = f_new
        g_old[:] = g_new
        if t >= t_bound:
            return STATUS_TIME_UP, t, y, fev[0], n_acc, peak
        if at_stop:
            # past the breakpoint: go on with the step size wanted before it
            while js < stops.size and stops[js] <= t:
                js += 1
            h = max(h * factor, h_wanted)
        else:
            h *= factor
