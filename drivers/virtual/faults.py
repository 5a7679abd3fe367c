"""Faults the virtual robot can inject, so that every safety rule has a test.

A ``FaultPlan`` is plain data: rates (probability per frame, each direction) and
scheduled events (times in seconds since the robot was created). It comes from
Python, from a protocol's ``faults:`` section, or from the command line
(``rig virtual-board --inject drop=0.01,bounce=1``, parsed by ``FaultPlan.parse``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.settings import parse_settings
from drivers.virtual.realism import Limit, check_limits

#: Spurious heel strikes per real one (``bounce``): each is a HEEL_STRIKE frame and a
#: counted step, so more than this ends every walk at once (1e8 would queue 10^8 frames).
MAX_BOUNCES = 100
#: The longest ``delay_s`` and ``bounce_after_s``: 1 s is 50 command watchdogs; a frame
#: later than that is a dropped one (use ``drop``).
MAX_FAULT_DELAY_S = 1.0

_PROBABILITY = Limit(0.0, 1.0, "", "a probability per frame")
_AT = Limit(0.0, math.inf, "s", "since the robot was created; inf: never")

#: The range of every FaultPlan field; protocols/README.md lists them.
FAULT_LIMITS: dict[str, Limit] = {
    "drop": _PROBABILITY,
    "delay": _PROBABILITY,
    "delay_s": Limit(0.0, MAX_FAULT_DELAY_S, "s", "50 watchdogs: a later frame is a lost one"),
    "corrupt": _PROBABILITY,
    "duplicate": _PROBABILITY,
    "bounce": Limit(
        0, MAX_BOUNCES, "", "spurious strikes per heel strike, each a counted step", integer=True
    ),
    "bounce_after_s": Limit(0.0, MAX_FAULT_DELAY_S, "s", "later, it is the next step's strike"),
    "stuck_switch": Limit(0, 2, "", "foot 1 or 2; 0: none", integer=True),
    "reset_at_s": _AT,
    "heartbeat_loss_at_s": _AT,
    "silent_at_s": _AT,
    "bus_off_at_s": _AT,
    "fault_at_s": _AT,
}
#: Checked with their own messages (a protocol shows them as they are).
_PROBABILITIES = ("drop", "delay", "corrupt", "duplicate")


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
        for name in _PROBABILITIES:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
                raise ValueError(f"fault {name}={v} is a probability: use 0..1")
        if self.stuck_switch not in (0, 1, 2) or isinstance(self.stuck_switch, bool):
            raise ValueError(f"fault stuck_switch={self.stuck_switch}: use 1 or 2 (0: none)")
        check_limits(self, FAULT_LIMITS, "fault ")

    @classmethod
    def parse(cls, text: str) -> FaultPlan:
        """``"drop=0.01,bounce=1,reset_at_s=2"`` -> FaultPlan; ValueError names a bad item."""
        return cls(**parse_settings(cls, [text], "--inject"))
