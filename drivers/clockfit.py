"""Board time to host time: a running linear fit, so heel-strike times are board-accurate.

Each HEARTBEAT gives a pair (board uptime, host receive time). The board's crystal
runs fast or slow by tens of ppm and the bus adds a small, varying latency, so the
host fits ``host = a + b * board`` by least squares over a sliding window of recent
pairs. Receive times include the transport latency, so mapped times are late by
its mean (about 0.2 ms on the virtual robot); differences between board times
(step periods) carry no latency at all.
"""

from __future__ import annotations

from collections import deque

#: Board timestamps in HEEL_STRIKE are 32-bit microseconds: they wrap every 71.6 min.
WRAP_US = 1 << 32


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
        """Host seconds per board second, minus one, in ppm (the board crystal's error)."""
        return (1.0 / self._b - 1.0) * 1e6 if self._b else 0.0

    def reset(self) -> None:
        """Forget everything: after a board reboot its clock restarts."""
        self._pairs.clear()
        self._a, self._b = 0.0, 1.0

    def add(self, board_s: float, host_s: float) -> None:
        self._pairs.append((board_s, host_s))
        n = len(self._pairs)
        if n == 1:
            self._a, self._b = host_s - board_s, 1.0
            return
        mx = sum(p[0] for p in self._pairs) / n
        my = sum(p[1] for p in self._pairs) / n
        sxx = sum((p[0] - mx) ** 2 for p in self._pairs)
        if sxx < 1e-9:  # all pairs at one board time: offset only
            self._a, self._b = my - mx, 1.0
            return
        sxy = sum((p[0] - mx) * (p[1] - my) for p in self._pairs)
        b = sxy / sxx
        if not 0.99 < b < 1.01:  # a 1 % crystal error is not a crystal: keep offset only
            b = 1.0
        self._a, self._b = my - b * mx, b

    def to_host(self, board_s: float) -> float:
        return self._a + self._b * board_s
