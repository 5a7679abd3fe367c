"""The walker's pose as line strips and points, in the ground frame (x forward, z up).

Pure numpy (no Rerun), so the geometry is testable on its own. The geometry is the
model's (sim_model/params.py): e(theta) = (sin theta, cos theta); the stance foot's arc
centre sits at (contact_x, R) directly above its contact point; the hip is at
centre + (l_3 + l_stance) e(theta_stance); the swing arc centre is
hip - (l_3 + l_swing) e(theta_swing). Leg numbers are the robot's physical legs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_model.params import WalkerParams

#: Each physical leg's colour, used in the drawing and in every series of that leg.
LEG_COLOURS: dict[int, tuple[int, int, int]] = {1: (255, 140, 0), 2: (30, 144, 255)}
#: Lighter shades for the desired (commanded) series of each leg.
LEG_COLOURS_DESIRED: dict[int, tuple[int, int, int]] = {1: (255, 205, 140), 2: (150, 200, 255)}

#: The 2D views' background (the walker, the tally, the CAN light).
BACKGROUND: tuple[int, int, int] = (24, 24, 28)

#: Half-span of the drawn foot arc around the leg axis (rad).
FOOT_HALF_SPAN_RAD = 0.35
FOOT_POINTS = 15
#: Counterweight drawn with radius COUNTERWEIGHT_SCALE * m_c^(1/3) (m, for m_c in kg).
COUNTERWEIGHT_SCALE_M = 0.1

# Drawn radii (m): the outer tube thicker than the telescopic part.
TUBE_RADIUS_M = 0.022
TELESCOPE_RADIUS_M = 0.010
FOOT_RADIUS_M = 0.008
ARM_RADIUS_M = 0.005
HIP_RADIUS_M = 0.03
FOOTPRINT_RADIUS_M = 0.02


def e(theta: float) -> np.ndarray:
    """Unit vector of a leg axis at angle theta from the upward vertical."""
    return np.array([math.sin(theta), math.cos(theta)])


@dataclass(frozen=True)
class Pose:
    """What the drawing needs of a StateSample (any object with these fields will do)."""

    theta1_rad: float
    theta2_rad: float
    l1_m: float
    l2_m: float
    stance_leg: int

    @classmethod
    def of(cls, s: object) -> Pose:
        return cls(s.theta1_rad, s.theta2_rad, s.l1_m, s.l2_m, int(s.stance_leg))  # type: ignore[attr-defined]

    def theta(self, leg: int) -> float:
        return self.theta1_rad if leg == 1 else self.theta2_rad

    def length(self, leg: int) -> float:
        return self.l1_m if leg == 1 else self.l2_m


@dataclass(frozen=True)
class LegDrawing:
    """One leg: every array is (n, 2) in metres, ground frame."""

    leg: int
    arc_centre: np.ndarray
    tube: np.ndarray
    """Outer tube: from the hip l_1 down the leg axis."""
    telescope: np.ndarray
    """Telescopic part: from the foot arc's middle up to the telescopic joint's zero."""
    foot: np.ndarray
    """The foot arc: +-FOOT_HALF_SPAN_RAD of the radius-R circle, pointing down."""
    arm: np.ndarray | None
    """Counterweight arm, hip to mass (None without a counterweight)."""
    mass: np.ndarray | None
    """Counterweight position (2,) (None without a counterweight)."""
    mass_radius_m: float


@dataclass(frozen=True)
class WalkerDrawing:
    hip: np.ndarray
    legs: dict[int, LegDrawing]


def hip_position(p: WalkerParams, pose: Pose, contact_x_m: float) -> np.ndarray:
    """The hip, from the stance foot's contact point up its leg."""
    st = pose.stance_leg
    centre = np.array([contact_x_m, p.R_m])
    return centre + (p.l_3_m + pose.length(st)) * e(pose.theta(st))


def foot_arc(p: WalkerParams, centre: np.ndarray, theta: float) -> np.ndarray:
    phi = np.linspace(-FOOT_HALF_SPAN_RAD, FOOT_HALF_SPAN_RAD, FOOT_POINTS) + theta
    return centre - p.R_m * np.column_stack([np.sin(phi), np.cos(phi)])


def counterweight_radius(m_c_kg: float) -> float:
    return COUNTERWEIGHT_SCALE_M * max(m_c_kg, 0.0) ** (1.0 / 3.0)


def draw_walker(p: WalkerParams, pose: Pose, contact_x_m: float) -> WalkerDrawing:
    """Both legs, hip and counterweights for one pose."""
    hip = hip_position(p, pose, contact_x_m)
    legs = {}
    for leg in (1, 2):
        th = pose.theta(leg)
        ax = e(th)
        centre = hip - (p.l_3_m + pose.length(leg)) * ax
        arm = mass = None
        if p.m_c_kg > 0.0:
            mass = hip + p.l_6_m * e(th + p.theta_c_rad)
            arm = np.vstack([hip, mass])
        legs[leg] = LegDrawing(
            leg=leg,
            arc_centre=centre,
            tube=np.vstack([hip, hip - p.l_1_m * ax]),
            telescope=np.vstack([centre - p.R_m * ax, centre + p.l_3_m * ax]),
            foot=foot_arc(p, centre, th),
            arm=arm,
            mass=mass,
            mass_radius_m=counterweight_radius(p.m_c_kg),
        )
    return WalkerDrawing(hip=hip, legs=legs)


def ground_line(track_length_m: float = 4.0, margin_m: float = 0.5) -> np.ndarray:
    return np.array([[-margin_m, 0.0], [track_length_m + margin_m, 0.0]])


def to_view(points: np.ndarray) -> np.ndarray:
    """Ground frame (z up) to Rerun's 2D view frame (y down)."""
    out = np.array(points, dtype=np.float32)
    out[..., 1] *= -1.0
    return out
