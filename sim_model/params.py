"""Walker parameters: the paper's Table I, with units in every field name.

The paper's figures of the model are lost, so the geometry is the reconstruction
of MODEL-NOTES.md (see the README, "Model geometry"). Every length is measured
along a leg's axis, whose unit vector is e(theta) = (sin theta, cos theta):

- the foot is a semicircle of radius ``R_m`` centred at (x_i, z_i) (the paper's q_i);
- the hip is at (x_i, z_i) + (l_3 + l_2) e, where l_2 is the telescopic length;
- m_1 (outer leg, moves with the hip) sits l_4 below the hip;
- m_2 (telescopic part and foot) sits l_5 above the arc centre;
- the hip mass m_H is at the hip (half of it carried by each leg);
- the counterweight m_c hangs on a rigid arm of length l_6 from the hip, at
  theta_c from the leg axis's upward extension, positive forward:
  hip + l_6 e(theta + theta_c).

Angles are measured from the upward vertical, positive when the hip is ahead
(+x, the walking direction) of the foot.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from sim_model.units import unit_of

if TYPE_CHECKING:  # numpy only where the model runs: a protocol is checked without it
    import numpy as np

STANCE_RULES = ("finish", "hold")
#: The heel-strike laws (``WalkerParams.impact_rule``).
IMPACT_RULES = ("lock", "keep_stance_rate")

# Limits of the walker's parameters, declared with them (as Drake declares a named
# vector's doc, unit and range): the protocol checker, the recorder and the report read
# them here. Table IV (the experimental machine) gives the masses and the stroke; the
# rest are physical sense (lengths >= 0, gains > 0), so that the virtual robot can still
# explore (R, m_1, l_4 ...) beyond the real machine.

#: Stroke of the telescopic joint (Table IV: l_l2 0.3 m, +0 -0.12).
STROKE_MAX_M = 0.12
#: Counterweight limits. Table IV says "voluntarily mass"; these are the attachment's.
M_C_MAX_KG = 2.0
L_6_MAX_M = 0.30
#: A step timeout within which this walker (stepping every 0.4-0.7 s) can step at all,
#: and past which a stalled walker is waited on for nothing.
STEP_TIMEOUT_MIN_S = 0.2
STEP_TIMEOUT_MAX_S = 10.0


@dataclass(frozen=True)
class Range:
    """What a parameter may be. The unit is its name's (``sim_model.units``)."""

    lo: float | None = 0.0
    hi: float | None = None
    lo_open: bool = False
    """The lower bound itself is not allowed (a mass that must be there, a gain)."""
    allow_inf: bool = False
    """inf means "none" (no force limit)."""
    choices: tuple[str, ...] = ()
    """For a text parameter: what it may be."""


def _param(default: float | str, doc: str, **limits) -> Any:
    return field(default=default, metadata={"doc": doc, "range": Range(**limits)})


_POSITIVE = {"lo": 0.0, "lo_open": True}


@dataclass(frozen=True)
class WalkerParams:
    """Mechanics, controller and failure thresholds of one walker condition.

    Each field's doc and range are its metadata (``describe``, ``range_of``)."""

    # --- masses (Table I; ranges Table IV) ---
    m_1_kg: float = _param(
        5.60, "m_i1: outer leg, fixed to the hip side of the telescopic joint.", **_POSITIVE
    )
    m_2_kg: float = _param(
        1.55, "m_i2: telescopic part and foot (Table IV: 1.6 +0 -0.5 kg).", lo=1.1, hi=1.6
    )
    m_H_kg: float = _param(
        0.56, "m_H: hip mass, counted once for the robot (Table IV: 0 to 2.2 kg).", lo=0.0, hi=2.2
    )
    m_l_kg: float = _param(
        0.0, "m_l: extra leg mass, placed with m_1 (Table IV: 0 to 3.5 kg).", lo=0.0, hi=3.5
    )
    m_c_kg: float = _param(
        0.0, "m_c: one counterweight (each leg carries one).", lo=0.0, hi=M_C_MAX_KG
    )
    # --- lengths (Table I) ---
    l_1_m: float = _param(
        0.56, "l_i1: outer leg length (drawing only; no mass depends on it).", **_POSITIVE
    )
    l_2max_m: float = _param(
        0.42, "l_i2max: full telescopic length, held by the stance leg.", **_POSITIVE
    )
    l_3_m: float = _param(0.10, "l_i3: from the foot-arc centre to the telescopic joint's zero.")
    l_4_m: float = _param(0.30, "l_i4: m_1 below the hip.")
    l_5_m: float = _param(0.03, "l_i5: m_2 above the foot-arc centre.")
    l_6_m: float = _param(
        0.17, "l_i6: counterweight arm length from the hip.", lo=0.0, hi=L_6_MAX_M
    )
    theta_c_rad: float = _param(
        1.18,
        "theta_c: counterweight arm angle from the upward leg axis, positive forward.",
        lo=-math.pi,
        hi=math.pi,
    )
    theta_c_offset_rad: float = _param(
        0.0,
        "The counterweight arms' mounting error, added to every theta_c: what the lab set "
        "is theta_c, what the robot has is theta_c + this (0 in the paper).",
        lo=-0.5,
        hi=0.5,
    )
    R_m: float = _param(0.50, "R: radius of the semicircular feet.", **_POSITIVE)
    g_m_s2: float = _param(9.81, "g: gravity.", **_POSITIVE)
    # --- rod inertias about each body's own mass point (not in the paper) ---
    I_1_kg_m2: float = _param(0.0, "Outer leg's inertia about m_1 (not in the paper).")
    I_2_kg_m2: float = _param(0.0, "Telescopic part's inertia about m_2 (not in the paper).")
    # --- controller (eqs. 13-20) ---
    A_m: float = _param(
        0.08,
        "A: swing-leg shortening amplitude of eq. 13 (at most the stroke).",
        lo=0.0,
        hi=STROKE_MAX_M,
    )
    T_set_s: float = _param(0.55, "T_set: duration of the eq. 13 swing trajectory.", **_POSITIVE)
    K_P_1_s2: float = _param(
        3600.0, "K_P: proportional gain of eq. 20 (same for both legs).", **_POSITIVE
    )
    K_D_1_s: float = _param(
        120.0, "K_D: derivative gain of eq. 20 (critically damped with K_P).", **_POSITIVE
    )
    u_max_N: float = _param(
        math.inf,
        "Actuator force limit; the paper's controller has none (inf).",
        **_POSITIVE,
        allow_inf=True,
    )
    actuator_bandwidth_hz: float = _param(
        math.inf,
        "Actuators' first-order lag (-3 dB frequency) from commanded to delivered force, "
        "u' = 2 pi f (c - u); inf: none, the paper's ideal actuator. Only the Monte Carlo "
        "walks (``hybrid.walk_outcomes``) see it; limit cycles are the ideal actuator's.",
        **_POSITIVE,
        allow_inf=True,
    )
    stance_rule: str = _param(
        "finish",
        "What the new stance leg does after a heel strike that comes before T_set: "
        "``finish`` keeps following eq. 13 on the clock it started as swing leg (so it "
        "completes its extension); ``hold`` holds the length it had at impact.",
        lo=None,
        choices=STANCE_RULES,
    )
    impact_rule: str = _param(
        "lock",
        "The telescopic joints at a heel strike: ``lock`` (eq. 12 read literally) locks "
        "both, so the new stance leg's extension rate is lost in the impact; "
        "``keep_stance_rate`` locks only the old stance leg and lets the new one leave the "
        "impact at the rate its trajectory commands (the reconstruction notes' reference).",
        lo=None,
        choices=IMPACT_RULES,
    )
    stroke_m: float = _param(
        0.12,
        "Telescopic stroke below l_2max (Table IV: 0.3 m +0 -0.12); setpoints are clamped to it.",
        lo=0.0,
        lo_open=True,
        hi=STROKE_MAX_M,
    )
    # --- failure thresholds of the hybrid simulator ---
    theta_fall_rad: float = _param(
        1.0,
        "Stance leg angle beyond which the walker has fallen forward.",
        lo=0.0,
        lo_open=True,
        hi=math.pi / 2,
    )
    hip_min_m: float = _param(0.70, "Hip height below which the walker has collapsed.")
    step_timeout_s: float = _param(
        1.5,
        "A step that lasts longer than this has failed (the walker stalled).",
        lo=STEP_TIMEOUT_MIN_S,
        hi=STEP_TIMEOUT_MAX_S,
    )

    def __post_init__(self) -> None:
        if self.stance_rule not in STANCE_RULES:
            raise ValueError(
                f"stance_rule {self.stance_rule!r} is not one of {', '.join(STANCE_RULES)}"
            )
        if self.impact_rule not in IMPACT_RULES:
            raise ValueError(
                f"impact_rule {self.impact_rule!r} is not one of {', '.join(IMPACT_RULES)}"
            )

    @property
    def total_mass_kg(self) -> float:
        """Whole robot: two legs, the hip mass and two counterweights."""
        return 2.0 * (self.m_1_kg + self.m_l_kg + self.m_2_kg + self.m_c_kg) + self.m_H_kg

    @property
    def l_2min_m(self) -> float:
        return self.l_2max_m - self.stroke_m

    def replace(self, **changes: float | str) -> WalkerParams:
        """A copy with fields changed; paper symbols (``m_c``, ``l_6``, ``T_set``) work too."""
        return dataclasses.replace(self, **{resolve_name(k): v for k, v in changes.items()})

    def to_array(self, tau0_s: float = 1e9, l_hold_m: float = 0.0) -> np.ndarray:
        """Pack into the float array the compiled dynamics read (indices P_*)."""
        import numpy as np

        a = np.zeros(N_P)
        a[P_M1] = self.m_1_kg + self.m_l_kg
        a[P_M2] = self.m_2_kg
        a[P_MH] = self.m_H_kg
        a[P_MC] = self.m_c_kg
        a[P_L3] = self.l_3_m
        a[P_L4] = self.l_4_m
        a[P_L5] = self.l_5_m
        a[P_L6] = self.l_6_m
        a[P_THC] = self.theta_c_rad + self.theta_c_offset_rad
        a[P_R] = self.R_m
        a[P_G] = self.g_m_s2
        a[P_I1] = self.I_1_kg_m2
        a[P_I2] = self.I_2_kg_m2
        a[P_LMAX] = self.l_2max_m
        a[P_A] = self.A_m
        a[P_T] = self.T_set_s
        a[P_KP] = self.K_P_1_s2
        a[P_KD] = self.K_D_1_s
        a[P_UMAX] = self.u_max_N if math.isfinite(self.u_max_N) else 1e300
        a[P_HOLD] = 1.0 if self.stance_rule == "hold" else 0.0
        a[P_TAU0] = tau0_s
        a[P_LHOLD] = l_hold_m
        a[P_THFALL] = self.theta_fall_rad
        a[P_HIPMIN] = self.hip_min_m
        a[P_IMPACT] = 1.0 if self.impact_rule == "keep_stance_rate" else 0.0
        bw = self.actuator_bandwidth_hz
        a[P_TAU_ACT] = 1.0 / (2.0 * math.pi * bw) if math.isfinite(bw) else 0.0
        return a


# Indices into the packed parameter array.
(
    P_M1,
    P_M2,
    P_MH,
    P_MC,
    P_L3,
    P_L4,
    P_L5,
    P_L6,
    P_THC,
    P_R,
    P_G,
    P_I1,
    P_I2,
    P_LMAX,
    P_A,
    P_T,
    P_KP,
    P_KD,
    P_UMAX,
    P_HOLD,
    P_TAU0,
    P_LHOLD,
    P_THFALL,
    P_HIPMIN,
    P_UEXT,
    P_U1,
    P_U2,
    P_IMPACT,
    P_TAU_ACT,
) = range(29)
N_P = 29
#: P_UEXT = 1 makes the dynamics apply the forces P_U1, P_U2 (N, stance then swing)
#: instead of the eq. 19 controller: the virtual robot's plant, driven by its board's
#: own digital loop (``sim_model.dynamics.board_force``) with a zero-order hold.
#: P_TAU_ACT: the actuators' lag time constant 1 / (2 pi f) (s); 0 is no lag (f = inf),
#: so that the array stays finite.

#: The paper's symbols, as users type them, mapped to the dataclass fields.
SYMBOLS: dict[str, str] = {
    "m_i1": "m_1_kg",
    "m_1": "m_1_kg",
    "m_i2": "m_2_kg",
    "m_2": "m_2_kg",
    "m_H": "m_H_kg",
    "m_h": "m_H_kg",
    "m_l": "m_l_kg",
    "m_c": "m_c_kg",
    "l_i1": "l_1_m",
    "l_1": "l_1_m",
    "l_i2max": "l_2max_m",
    "l_2max": "l_2max_m",
    "l_i3": "l_3_m",
    "l_3": "l_3_m",
    "l_i4": "l_4_m",
    "l_4": "l_4_m",
    "l_i5": "l_5_m",
    "l_5": "l_5_m",
    "l_i6": "l_6_m",
    "l_6": "l_6_m",
    "theta_c": "theta_c_rad",
    "theta_c_offset": "theta_c_offset_rad",
    "R": "R_m",
    "g": "g_m_s2",
    "A": "A_m",
    "T_set": "T_set_s",
    "K_P": "K_P_1_s2",
    "K_D": "K_D_1_s",
    "u_max": "u_max_N",
    "I_1": "I_1_kg_m2",
    "I_2": "I_2_kg_m2",
}

FIELDS = {f.name: f for f in dataclasses.fields(WalkerParams)}


def range_of(name: str) -> Range:
    """The declared range of a field (or paper symbol)."""
    return FIELDS[resolve_name(name)].metadata["range"]


def describe(name: str) -> str:
    """A field's one-line description, with its unit: ``m_c: one counterweight ... [kg]``."""
    f = FIELDS[resolve_name(name)]
    unit = unit_of(f.name)
    return f"{f.metadata['doc']}{f' [{unit}]' if unit else ''}"


def resolve_name(name: str) -> str:
    """Field name for a paper symbol or a field name; KeyError with the choices otherwise."""
    if name in FIELDS:
        return name
    if name in SYMBOLS:
        return SYMBOLS[name]
    raise KeyError(
        f"unknown walker parameter {name!r}; use a paper symbol ({', '.join(sorted(SYMBOLS))}) "
        f"or a field name ({', '.join(FIELDS)})"
    )


def parse_value(name: str, text: str) -> float | str:
    """Convert a command-line value for field ``name`` to its type."""
    field = FIELDS[resolve_name(name)]
    if field.type == "str":
        return text
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{name}={text!r} is not a number") from None


#: Model 1: the previous walker, without counterweights.
MODEL1 = WalkerParams(m_c_kg=0.0)
#: Model 2: Table I, with counterweights.
MODEL2 = WalkerParams(m_c_kg=0.05, l_6_m=0.17, theta_c_rad=1.18)

#: Reading B of the paper's scrambled Table I (MODEL-NOTES, "A second reading"): the hip
#: mass at Table IV's 2.2 kg and a 0.2 kg counterweight, everything else as Table I. A
#: reading, not a measurement: it is the one found under which Model 2 walks faster than
#: Model 1 (10.2 %; the paper 10.4 %) with all eight speed and energy trend signs of Figs.
#: 5-8, both gaits stable (tests/sim_model/test_readings.py checks each figure).
MODEL1_B = WalkerParams(m_H_kg=2.2, m_c_kg=0.0)
MODEL2_B = WalkerParams(m_H_kg=2.2, m_c_kg=0.2, l_6_m=0.17, theta_c_rad=1.18)

PRESETS: dict[str, WalkerParams] = {
    "model1": MODEL1,
    "model2": MODEL2,
    "model1_b": MODEL1_B,
    "model2_b": MODEL2_B,
}
#: The two readings of Table I, each a (Model 1, Model 2) pair.
READINGS: dict[str, tuple[str, str]] = {
    "table_i": ("model1", "model2"),
    "b": ("model1_b", "model2_b"),
}


def preset(name: str) -> WalkerParams:
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}") from None
