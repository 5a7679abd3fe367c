"""Faults the virtual robot can inject, so that every safety rule has a test.

A ``FaultPlan`` is plain data: rates (probability per frame, each direction) and
scheduled events (times in seconds since the robot was created). It comes from
Python, from a protocol's ``faults:`` section, or from the command line
(``rig virtual-board --inject drop=0.01,bounce=1``, parsed by ``FaultPlan.parse``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.virtual.settings import parse_settings


@dataclass(frozen=True)
class FaultPlan:
    drop: float = 0.0
    """Probability that a frame (either direction) is lost."""
    delay: float = 0.0
    """Probability that a frame is delayed by ``delay_s`` (and so arrives out of order)."""
    delay_s: float = 0.005
    corrupt: float = 0.0
    """Probability that one bit of a frame's payload is flipped."""
    duplicate: float = 0.0
    """Probability that a frame is delivered twice."""
    bounce: int = 0
    """Extra switch closures after each heel strike that outlast the debounce (a worn
    switch): each is reported as a second, spurious HEEL_STRIKE ``bounce_after_s`` later."""
    bounce_after_s: float = 0.012
    stuck_switch: int = 0
    """Foot (1 or 2) whose heel switch is stuck open and never reports; 0: none."""
    reset_at_s: float = math.inf
    """The board reboots at this time (new boot id, setpoints and state lost)."""
    heartbeat_loss_at_s: float = math.inf
    """The board stops sending HEARTBEAT (other frames go on)."""
    silent_at_s: float = math.inf
    """The board stops sending anything (its CAN transmitter dies)."""
    bus_off_at_s: float = math.inf
    """The board's CAN controller goes bus-off: it neither sends nor receives again."""
    fault_at_s: float = math.inf
    """The board latches an OVERCURRENT fault at this time."""

    def __post_init__(self) -> None:
        for name in ("drop", "delay", "corrupt", "duplicate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"fault {name}={v} is a probability: use 0..1")
        if self.stuck_switch not in (0, 1, 2):
            raise ValueError(f"fault stuck_switch={self.stuck_switch}: use 1 or 2 (0: none)")
        if self.bounce < 0:
            raise ValueError(f"fault bounce={self.bounce} must be >= 0")

    @classmethod
    def parse(cls, text: str) -> FaultPlan:
        """``"drop=0.01,bounce=1,reset_at_s=2"`` -> FaultPlan; ValueError names a bad item."""
        return cls(**parse_settings(cls, [text], "--inject"))
