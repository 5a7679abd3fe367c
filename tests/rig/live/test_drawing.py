import math

import numpy as np
import pytest

from rig.contact import rolled_contact_x
from rig.live import drawing
from rig.live.drawing import Pose, draw_walker, e, hip_position
from sim_model.params import MODEL1, MODEL2


def test_hip_is_up_the_stance_leg_from_its_contact_point():
    p = MODEL2
    pose = Pose(theta1_rad=0.2, theta2_rad=-0.3, l1_m=0.40, l2_m=0.35, stance_leg=1)
    hip = hip_position(p, pose, contact_x_m=1.5)
    expect = np.array([1.5, p.R_m]) + (p.l_3_m + 0.40) * np.array([math.sin(0.2), math.cos(0.2)])
    np.testing.assert_allclose(hip, expect)
    d = draw_walker(p, pose, 1.5)
    np.testing.assert_allclose(d.hip, expect)
    np.testing.assert_allclose(d.legs[1].arc_centre, [1.5, p.R_m], atol=1e-12)


def test_stance_leg_two_uses_its_own_angle_and_length():
    p = MODEL2
    pose = Pose(theta1_rad=-0.3, theta2_rad=0.2, l1_m=0.35, l2_m=0.40, stance_leg=2)
    d = draw_walker(p, pose, 0.7)
    np.testing.assert_allclose(d.legs[2].arc_centre, [0.7, p.R_m], atol=1e-12)
    np.testing.assert_allclose(d.hip, [0.7, p.R_m] + (p.l_3_m + 0.40) * e(0.2))
    np.testing.assert_allclose(d.legs[1].arc_centre, d.hip - (p.l_3_m + 0.35) * e(-0.3))


@pytest.mark.parametrize("a", [0.1, 0.25, 0.4])
def test_double_support_puts_both_arc_centres_at_height_R(a):
    p = MODEL2
    pose = Pose(theta1_rad=a, theta2_rad=-a, l1_m=p.l_2max_m, l2_m=p.l_2max_m, stance_leg=1)
    d = draw_walker(p, pose, 2.0)
    for leg in (1, 2):
        assert d.legs[leg].arc_centre[1] == pytest.approx(p.R_m, abs=1e-12)
        # and the drawn arc never goes below the ground
        assert d.legs[leg].foot[:, 1].min() >= -1e-12
    stride = d.legs[2].arc_centre[0] - d.legs[1].arc_centre[0]
    assert stride == pytest.approx(2 * (p.l_3_m + p.l_2max_m) * math.sin(a))


def test_foot_arc_spans_plus_minus_035_rad_below_its_centre():
    p = MODEL2
    d = draw_walker(p, Pose(0.0, 0.0, 0.4, 0.4, 1), 0.0)
    foot = d.legs[1].foot
    c = d.legs[1].arc_centre
    r = np.linalg.norm(foot - c, axis=1)
    np.testing.assert_allclose(r, p.R_m)
    ang = np.arctan2(foot[:, 0] - c[0], -(foot[:, 1] - c[1]))
    assert ang.min() == pytest.approx(-drawing.FOOT_HALF_SPAN_RAD)
    assert ang.max() == pytest.approx(drawing.FOOT_HALF_SPAN_RAD)
    assert (foot[:, 1] < c[1]).all()


def test_counterweight_hangs_at_theta_plus_theta_c_and_scales_with_mass():
    p = MODEL2
    d = draw_walker(p, Pose(0.1, -0.1, 0.42, 0.42, 1), 0.0)
    for leg, th in ((1, 0.1), (2, -0.1)):
        ld = d.legs[leg]
        np.testing.assert_allclose(ld.mass, d.hip + p.l_6_m * e(th + p.theta_c_rad))
        np.testing.assert_allclose(ld.arm[0], d.hip)
        assert ld.mass_radius_m == pytest.approx(0.1 * 0.05 ** (1 / 3))
    heavy = draw_walker(p.replace(m_c=0.4), Pose(0.1, -0.1, 0.42, 0.42, 1), 0.0)
    assert heavy.legs[1].mass_radius_m == pytest.approx(2 * d.legs[1].mass_radius_m)


def test_no_counterweight_without_mass():
    d = draw_walker(MODEL1, Pose(0.1, -0.1, 0.42, 0.42, 1), 0.0)
    assert d.legs[1].mass is None and d.legs[1].arm is None


def test_tube_hangs_from_the_hip_and_telescope_rides_on_the_foot():
    p = MODEL2
    d = draw_walker(p, Pose(0.2, -0.2, 0.35, 0.42, 1), 0.0)
    ld = d.legs[1]
    np.testing.assert_allclose(ld.tube[0], d.hip)
    assert np.linalg.norm(ld.tube[1] - ld.tube[0]) == pytest.approx(p.l_1_m)
    np.testing.assert_allclose(ld.telescope[0], ld.arc_centre - p.R_m * e(0.2))
    np.testing.assert_allclose(ld.telescope[1], ld.arc_centre + p.l_3_m * e(0.2))


def test_rolling_contact_and_view_flip():
    assert rolled_contact_x(1.0, -0.2, 0.3, 0.5) == pytest.approx(1.25)
    v = drawing.to_view(np.array([[1.0, 2.0]]))
    np.testing.assert_allclose(v, [[1.0, -2.0]])
