"""The host's gait controller: eq. 13 per leg on its own clock, reset by heel strikes."""

from __future__ import annotations

import pytest

from drivers.board_client import HeelStrikeEvent
from drivers.codec import Mode
from rig.controller import GaitController
from sim_model.control import swing_trajectory
from sim_model.params import MODEL2


def strike(foot: int, t: float) -> HeelStrikeEvent:
    return HeelStrikeEvent(foot, t + 3.0, t, t + 0.004, 1)


def test_before_launch_it_holds_and_ignores_strikes() -> None:
    ctl = GaitController(MODEL2)
    assert ctl.setpoint(1.0) is None  # the client then holds the measured lengths
    v = ctl.on_heel_strike(strike(2, 1.0))
    assert not v.accepted and v.reason == "before_launch"


def test_swing_follows_eq13_and_the_stance_leg_finishes_its_own() -> None:
    p = MODEL2
    ctl = GaitController(p)
    ctl.launch(10.0)  # leg 1 stance (straight), leg 2 swings from now
    sp = ctl.setpoint(10.2)
    want, vel, _ = swing_trajectory(0.2, p.l_2max_m, p.A_m, p.T_set_s)
    assert sp.mode == Mode.TRACK and sp.stance_leg == 1
    assert sp.l1_d_m == p.l_2max_m
    assert (sp.l2_d_m, sp.swing_vel_ff_m_s) == pytest.approx((want, vel), abs=1e-12)
    assert ctl.on_heel_strike(strike(2, 10.48)).accepted
    sp = ctl.setpoint(10.5)  # leg 2 now stance, still on its clock from 10.0
    assert sp.stance_leg == 2
    leg2 = swing_trajectory(0.5, p.l_2max_m, p.A_m, p.T_set_s)[0]
    leg1 = swing_trajectory(0.02, p.l_2max_m, p.A_m, p.T_set_s)[0]
    assert (sp.l1_d_m, sp.l2_d_m) == pytest.approx((leg1, leg2), abs=1e-12)


def test_bounces_and_stance_foot_strikes_are_ignored() -> None:
    ctl = GaitController(MODEL2)
    ctl.launch(0.0)
    assert ctl.on_heel_strike(strike(1, 0.3)).reason == "stance_foot"
    assert ctl.on_heel_strike(strike(2, 0.48)).accepted
    assert ctl.on_heel_strike(strike(1, 0.52)).reason == "too_soon"
    assert ctl.on_heel_strike(strike(1, 0.97)).accepted
    assert ctl.ignored == 2
