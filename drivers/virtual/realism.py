"""How real the virtual robot is: every imperfection is a parameter with a documented default.

The defaults are those of a small lab robot of the paper's kind (IMU-grade angle
sensing, encoder lengths, brushless linear actuators, a microswitch in each heel);
``Realism.ideal()`` turns every imperfection off, which is what the model itself assumes;
``realism_from_items`` reads the command line's ``--realism name=value`` items.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from drivers.settings import parse_settings


@dataclass(frozen=True)
class Limit:
    """The range of one setting, and why: ``lo <= v <= hi`` (``lo < v`` if ``lo_open``).

    ``inf`` is allowed only where it means "none" (``inf_is_none``); NaN never is. The
    same ranges are checked by the classes themselves (``check``, one-line ValueError, for
    the command line) and by a protocol's ``virtual:`` and ``faults:`` sections (with the
    line; ``rig.protocol``).
    """

    lo: float
    hi: float
    unit: str = ""
    why: str = ""
    lo_open: bool = False
    inf_is_none: bool = False
    integer: bool = False

    def describe(self) -> str:
        """``0.0001..0.01 s``, ``more than 0 and at most 1e+06 N, or inf (none)``."""
        unit = f" {self.unit}" if self.unit else ""
        if math.isinf(self.hi):
            text = f"{self.lo:g}{unit} or more"
        elif self.lo_open:
            text = f"more than {self.lo:g} and at most {self.hi:g}{unit}"
        else:
            text = f"{self.lo:g}..{self.hi:g}{unit}"
        return text + (", or inf (none)" if self.inf_is_none else "")

    def check(self, what: str, v: object) -> None:
        """ValueError, one line naming ``what`` (``realism.watchdog_s``), unless v is in range."""
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"{what}={v!r} is not a number")
        if self.integer and not isinstance(v, int):
            raise ValueError(f"{what}={v!r} must be an integer ({self.describe()})")
        if isinstance(v, float) and math.isnan(v):
            raise ValueError(f"{what}=nan is not a number ({self.describe()})")
        if v == math.inf and self.inf_is_none:
            return
        low = v <= self.lo if self.lo_open else v < self.lo
        if low or v > self.hi:
            raise ValueError(f"{what}={v!r} is out of range: use {self.describe()}")


def check_limits(obj: object, limits: dict[str, Limit], prefix: str) -> None:
    """Check every field of a dataclass against its Limit (a field without one is an error:
    every setting has a range)."""
    for f in dataclasses.fields(obj):
        if f.name not in limits:
            raise ValueError(f"{prefix}{f.name} has no documented range")
        limits[f.name].check(f"{prefix}{f.name}", getattr(obj, f.name))


#: The range of every Realism field: physical for a small lab robot, and such that the
#: virtual robot always advances (a period of 1e-9 s would take 10^9 loops per second
#: simulated) and its frames stay representable. protocols/README.md lists them.
REALISM_LIMITS: dict[str, Limit] = {
    "control_period_s": Limit(
        1e-4, 0.01, "s", "the board's loop, 10 kHz to 100 Hz (1e-9 s: 10^9 loops a second)"
    ),
    "state_period_s": Limit(1e-4, 1.0, "s", "state frames every loop (10 kHz) down to 1 Hz"),
    "heartbeat_period_s": Limit(0.005, 1.0, "s", "HEARTBEAT at 200 Hz down to 1 Hz"),
    "watchdog_s": Limit(0.001, 5.0, "s", "the command watchdog, 1 ms to 5 s (a slow host)"),
    "length_noise_m": Limit(0.0, 0.01, "m", "1 cm is a twelfth of the stroke"),
    "angle_noise_rad": Limit(0.0, 0.1, "rad", "0.1 rad (6 deg) is far worse than any IMU"),
    "rate_noise_rad_s": Limit(0.0, 1.0, "rad/s", "1 rad/s is a leg's own swing rate"),
    "force_limit_n": Limit(
        0.0,
        1e6,
        "N",
        "a saturation above 0; 1 MN is beyond any actuator; inf: none",
        lo_open=True,
        inf_is_none=True,
    ),
    "actuator_bandwidth_hz": Limit(
        1.0,
        1e9,
        "Hz",
        "below 1 Hz the legs barely move within a step; inf: no lag",
        inf_is_none=True,
    ),
    "can_latency_s": Limit(0.0, 0.1, "s", "100 ms is five times the design's watchdog"),
    "switch_debounce_s": Limit(0.0, 0.05, "s", "50 ms is a tenth of a step"),
    "switch_bounces": Limit(0, 10, "", "a worn microswitch bounces a few times", integer=True),
    "switch_bounce_s": Limit(0.0, 0.01, "s", "a bounce is shorter than the debounce"),
    "clock_drift_ppm": Limit(0.0, 1000.0, "ppm", "an RC oscillator's error (crystals: 100)"),
    "clock_offset_s": Limit(0.0, 1e6, "s", "11 days of uptime: float seconds keep microseconds"),
    "integrator_rtol": Limit(1e-10, 1e-3, "", "tighter crawls (atol is 1e-10); looser: no physics"),
}


@dataclass(frozen=True)
class Realism:
    control_period_s: float = 0.001
    """The board's loop period: it reads sensors, runs eqs. 14-20 and sends BOARD_STATE
    and LEG_ANGLES once per period (1 kHz)."""
    state_period_s: float = 0.001
    """BOARD_STATE and LEG_ANGLES are sent every this long (rounded to whole control
    periods; the loop itself stays at control_period_s). The real board's 1 kHz;
    ``rig virtual-board`` sends at 500 Hz unless --strict, because python-can's slcan
    driver reads a byte per system call and 2000 frames/s take most of a core."""
    heartbeat_period_s: float = 0.05
    """HEARTBEAT period (20 Hz)."""
    watchdog_s: float = 0.020
    """Without a valid HOST_CMD for this long the board drops to HOLD (latches CMD_TIMEOUT)."""
    length_noise_m: float = 2e-4
    """1-sigma Gaussian noise on the measured leg lengths (encoder and backlash)."""
    angle_noise_rad: float = 1e-3
    """1-sigma noise on the measured leg angles (IMU)."""
    rate_noise_rad_s: float = 1e-2
    """1-sigma noise on the measured leg angular rates (IMU gyro)."""
    force_limit_n: float = 450.0
    """Actuator force saturation (N); the DBC's U1/U2 range is +-500 N; inf: none."""
    actuator_bandwidth_hz: float = 80.0
    """First-order lag (-3 dB frequency) between commanded and delivered force; inf: none."""
    can_latency_s: float = 2e-4
    """One-way transport latency of every frame, both directions (s)."""
    switch_debounce_s: float = 0.002
    """A heel switch must stay closed this long before the board reports the strike
    (timestamped at the first closing edge, as an input capture would)."""
    switch_bounces: int = 2
    """Contact bounces after each strike (each shorter than the debounce, so filtered)."""
    switch_bounce_s: float = 3e-4
    """Duration of each bounce (open) interval."""
    clock_drift_ppm: float = 40.0
    """The board's crystal error: board time = offset + (1 + drift) * true time."""
    clock_offset_s: float = 3.2
    """Board uptime at the moment the virtual robot is created (s)."""
    integrator_rtol: float = 1e-8
    """Relative tolerance of the physics integration (per control period)."""

    def __post_init__(self) -> None:
        check_limits(self, REALISM_LIMITS, "realism.")

    @classmethod
    def ideal(cls) -> Realism:
        """No noise, no latency, no bounce, no drift, unlimited force and bandwidth."""
        return cls(
            length_noise_m=0.0,
            angle_noise_rad=0.0,
            rate_noise_rad_s=0.0,
            force_limit_n=math.inf,
            actuator_bandwidth_hz=math.inf,
            can_latency_s=0.0,
            switch_bounces=0,
            clock_drift_ppm=0.0,
        )

    def replace(self, **changes) -> Realism:
        return dataclasses.replace(self, **changes)


def realism_from_items(items: list[str] | None, base: Realism | None = None) -> Realism:
    """``["can_latency_s=5e-4", "switch_bounces=0"]`` (``--realism``) -> ``base`` with those
    settings changed; ValueError names a bad one."""
    base = base or Realism()
    return base.replace(**parse_settings(Realism, items or [], "--realism"))
