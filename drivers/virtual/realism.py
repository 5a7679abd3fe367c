"""How real the virtual robot is: every imperfection is a parameter with a documented default.

The defaults are those of a small lab robot of the paper's kind (IMU-grade angle
sensing, encoder lengths, brushless linear actuators, a microswitch in each heel);
``Realism.ideal()`` turns every imperfection off, which is what the model itself assumes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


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
    """Actuator force saturation (N); the DBC's U1/U2 range is +-500 N."""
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
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and (math.isnan(v) or v < 0):
                raise ValueError(f"realism.{f.name} must be >= 0, got {v}")
        if self.control_period_s <= 0 or self.heartbeat_period_s <= 0:
            raise ValueError("realism: control and heartbeat periods must be > 0")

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
