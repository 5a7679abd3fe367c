"""CAN health, from the frames alone: rates per frame, rejected frames, command jitter.

The one owner of the rate-key format (``rx_0x160``, shown as ``rx BOARD_STATE``). The
dashboard feeds it every frame, live or replaying a trial file (which holds every frame
both ways), so both show the same health; every ``period_s`` of frame time it gives a
``Health`` snapshot.
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from dataclasses import dataclass

from rig.records import CanFrame

PERIOD_S = 0.5
#: HOST_CMD's id: its periods are the command stream's jitter.
HOST_CMD_ID = 0x140


def rate_key(direction: str, arbitration_id: int) -> str:
    return f"{direction}_0x{arbitration_id:03x}"


@functools.lru_cache(maxsize=256)
def frame_label(key: str) -> str:
    """A rate key ``rx_0x160`` as ``rx BOARD_STATE`` (the DBC's frame name)."""
    direction, _, fid = key.partition("_")
    try:
        from drivers.codec import default_codec

        name = default_codec().database.get_message_by_frame_id(int(fid, 16)).name
    except Exception:  # noqa: BLE001 (an unknown id keeps its number)
        return key.replace("_", " ", 1) if fid else key
    return f"{direction} {name}"


@dataclass(frozen=True)
class Health:
    t_host_s: float
    """The end of the window (session clock)."""
    rates_hz: dict[str, float]
    """Frames per second in the window, by rate key."""
    rejected: dict[str, int]
    """Rejected frames so far in the trial, by reason."""
    jitter_p99_s: float
    """99th percentile of |command period - the window's median period|."""


class CanHealth:
    """Counts frames into windows of ``period_s``; not thread-safe (the caller locks)."""

    def __init__(self, period_s: float = PERIOD_S) -> None:
        self.period_s = period_s
        self.restart()

    def restart(self) -> None:
        """A new trial: counts from zero, the window opens at its first frame."""
        self._start: float | None = None
        self._counts: Counter = Counter()
        self._rejected: Counter = Counter()
        self._tx: list[float] = []

    def add(self, f: CanFrame) -> Health | None:
        """Count one frame; a snapshot when it closes a window."""
        t = f.t_host_s
        if self._start is None:
            self._start = t
        out = None
        if t >= self._start + self.period_s:
            out = self._snapshot(self._start + self.period_s)
            self._start += self.period_s * math.floor((t - self._start) / self.period_s)
        self._counts[f.direction, f.arbitration_id] += 1
        if f.status != "ok":
            self._rejected[f.status] += 1
        if f.direction == "tx" and f.arbitration_id == HOST_CMD_ID:
            self._tx.append(t)
        return out

    def _snapshot(self, end: float) -> Health:
        span = self.period_s
        rates = {rate_key(d, fid): n / span for (d, fid), n in self._counts.items()}
        jitter = 0.0
        if len(self._tx) > 2:
            periods = sorted(b - a for a, b in zip(self._tx, self._tx[1:], strict=False))
            median = periods[len(periods) // 2]
            errors = sorted(abs(p - median) for p in periods)
            jitter = errors[min(len(errors) - 1, math.ceil(0.99 * len(errors)) - 1)]
        self._counts.clear()
        self._tx.clear()
        return Health(end, rates, dict(self._rejected), jitter)
