"""Board time to host time: a running linear fit, so heel-strike times are board-accurate.

Each HEARTBEAT gives a pair (board uptime, host receive time). The board's crystal
runs fast or slow by tens of ppm, and each arrival is late by a latency that is never
negative but sometimes long (a busy host, a stalled process), which would drag a
least-squares line. So the host fits ``host = a + b * board`` along the lower envelope
of a sliding window of pairs: the slope through the earliest arrival of each half of
the window, the offset through the earliest arrival of all. Mapped
times are then late by the smallest latency seen, not by the mean or by a stall;
differences between board times (step periods) carry no latency at all.
"""

from __future__ import annotations

from collections import deque

#: Board timestamps in HEEL_STRIKE are 32-bit microseconds: they wrap every 71.6 min.
WRAP_US = 1 << 32
#: A crystal is off by tens of ppm; a fitted slope beyond this is a disturbed fit.
MAX_DRIFT = 5e-4


class ClockFit:
    def __init__(self, window: int = 64) -> None:
        self._pairs: deque[tuple[float, float]] = deque(maxlen=window)
        self._a = 0.0
        self._b = 1.0

    @property
    def n(self) -> int:
        return len(self._pairs)

    @property
    def drift_ppm(self) -> float:
        """How fast the board's clock runs against the host's, in ppm (positive: fast)."""
        return (1.0 / self._b - 1.0) * 1e6 if self._b else 0.0

    def reset(self) -> None:
        """Forget everything: after a board reboot its clock restarts."""
        self._pairs.clear()
        self._a, self._b = 0.0, 1.0

    def add(self, board_s: float, host_s: float) -> None:
        pairs = self._pairs
        pairs.append((board_s, host_s))
        n = len(pairs)
        b = 1.0
        if n >= 16:
            # slope through the earliest arrival of each half of the window
            half = n // 2
            p0 = min(list(pairs)[:half], key=lambda p: p[1] - p[0])
            p1 = min(list(pairs)[half:], key=lambda p: p[1] - p[0])
            if p1[0] - p0[0] > 0.5:
                b = (p1[1] - p0[1]) / (p1[0] - p0[0])
            if not 1 - MAX_DRIFT < b < 1 + MAX_DRIFT:
                b = 1.0
        # latency is never negative: the line runs along the earliest arrivals
        self._a = min(p[1] - b * p[0] for p in pairs)
        self._b = b

    def to_host(self, board_s: float) -> float:
        return self._a + self._b * board_s
