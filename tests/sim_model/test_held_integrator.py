"""The virtual robot's per-period integrator against the adaptive DOP853 reference."""

from __future__ import annotations

import numpy as np
import pytest

from sim_model.integrators import fast
from sim_model.integrators.held import integrate_held
from sim_model.montecarlo import launch_centre
from sim_model.params import MODEL2, P_U1, P_U2, P_UEXT


def _start(u1: float, u2: float):
    q, qd = launch_centre(MODEL2).full_state(MODEL2)
    y = np.zeros(18)
    y[:8], y[8:16] = q, qd
    p = MODEL2.to_array()
    p[P_UEXT], p[P_U1], p[P_U2] = 1.0, u1, u2
    return y, p


def test_held_forces_track_dop853_over_300_periods() -> None:
    y, p = _start(150.0, -80.0)
    ya, yb, t = y.copy(), y.copy(), 0.0
    for _ in range(300):
        sa, _, ya = integrate_held(t, ya, p, t + 1e-3)
        sb, _, yb, *_ = fast.integrate_step(t, yb, p, t + 1e-3, 1e-12, 1e-14)
        assert sa == sb == fast.STATUS_TIME_UP
        t += 1e-3
    assert np.max(np.abs(ya - yb)) < 1e-7


@pytest.mark.parametrize("u", [(0.0, -400.0), (300.0, 300.0), (150.0, -80.0), (-50.0, 200.0)])
def test_events_are_located_where_dop853_finds_them(u) -> None:
    """Held forces until the step ends: the same event, at the same time, in both."""
    y, p = _start(*u)
    t = 0.0
    for _ in range(3000):
        s, te, ya = integrate_held(t, y, p, t + 1e-3)
        if s != fast.STATUS_TIME_UP:
            break
        y, t = ya, t + 1e-3
    assert s != fast.STATUS_TIME_UP, "the step never ended"
    sb, tb, yb, *_ = fast.integrate_step(t, y, p, t + 1e-3, 1e-12, 1e-14)
    assert s == sb
    assert abs(te - tb) < 1e-9
    assert np.max(np.abs(ya - yb)) < 1e-8
