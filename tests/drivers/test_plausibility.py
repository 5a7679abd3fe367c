"""What valid frames may say of the body: impossible ones are rejected like bad ones."""

from __future__ import annotations

import math

from drivers.codec import BoardState, LegAngles
from drivers.plausibility import Implausible, Plausibility
from sim_model.params import MODEL2

P = Plausibility.of(MODEL2)


def angles(th1: float, th2: float) -> LegAngles:
    return LegAngles(th1, th2, 0.0, 0.0)


def lengths(l1: float, l2: float) -> BoardState:
    return BoardState(l1, l2, 0.0, 0.0, 0.0)


def test_leg_angles_beyond_the_mechanical_range_are_implausible() -> None:
    assert P.angles(angles(0.3, -0.3)) is None
    assert P.angles(angles(1.2, -1.0)) is None  # a fall: the monitor must still see it
    assert P.angles(angles(math.pi / 2 + 0.3, 0.0)) == Implausible.ANGLE
    assert P.angles(angles(0.0, -2.5)) == Implausible.ANGLE


def test_a_strike_of_the_stance_foot_or_of_a_raised_foot_is_implausible() -> None:
    bs, la = lengths(0.42, 0.40), angles(-0.2, 0.2)  # legs spread: both feet down
    assert P.strike(2, stance=1, bs=bs, la=la) is None
    assert P.strike(1, stance=1, bs=bs, la=la) == Implausible.STRIKE
    assert P.strike(1, stance=None, bs=bs, la=la) is None  # not tracking: no judgement
    # mid-swing: the swing leg shortened by the stroke, straight under the hip
    raised = lengths(0.42, 0.30), angles(0.05, 0.0)
    assert P.strike(2, stance=1, bs=raised[0], la=raised[1]) == Implausible.STRIKE


def test_bounces_show_as_implausible_strikes_in_lockstep(rig_factory) -> None:
    from drivers.virtual.faults import FaultPlan

    rig = rig_factory(faults=FaultPlan(bounce=3), record=True)
    rig.arm_and_launch()
    assert rig.until(lambda: len(rig.accepted) >= 6, 5.0)
    n = rig.client.decoder.stats["implausible_strike"]
    assert n >= 1
    # recorded as rejected frames, never handed to the controller
    assert sum(f[4] == "implausible_strike" for f in rig.frames) == n
    feet = [ev.foot for ev in rig.accepted]
    assert all(a != b for a, b in zip(feet, feet[1:], strict=False))
