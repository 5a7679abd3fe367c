"""The limit cycle's trajectory (``cycle_trajectory``): the report's phase portrait draws it
as the model's curve, so it must start at the fixed point and end at the heel strike the
step map found."""

from __future__ import annotations

import numpy as np
import pytest

from sim_model.gait import cycle_trajectory, find_limit_cycle
from sim_model.params import MODEL2


@pytest.fixture(scope="module")
def cycle():
    lc = find_limit_cycle(MODEL2)
    return lc, cycle_trajectory(lc, n_points=50)


def test_starts_at_the_fixed_point(cycle):
    lc, tr = cycle
    s = lc.state
    assert tr.t_s[0] == 0.0 and tr.t_s.shape == (50,)
    assert tr.theta(1)[0] == pytest.approx(s.theta_1_rad, abs=1e-12)
    assert tr.dtheta(1)[0] == pytest.approx(s.dtheta_1_rad_s, abs=1e-12)
    assert tr.dtheta(2)[0] == pytest.approx(s.dtheta_2_rad_s, abs=1e-12)
    assert tr.theta(2)[0] == pytest.approx(s.theta_2_rad(MODEL2), abs=1e-12)


def test_ends_at_the_heel_strike(cycle):
    lc, tr = cycle
    assert tr.t_s[-1] == pytest.approx(lc.step.period_s)
    np.testing.assert_allclose(tr.q[-1], lc.step.q_minus, atol=1e-6)
    np.testing.assert_allclose(tr.qd[-1], lc.step.qd_minus, atol=1e-5)
    # the swing leg swings forward: from behind the hip to ahead of it
    assert tr.theta(2)[0] > 0 > tr.theta(2)[-1]
