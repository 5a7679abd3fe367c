"""Time, real or simulated: the one thing lockstep and real-time runs differ in.

Code that waits (the runner, ``BoardClient.wait_for``) calls ``clock.sleep``. On the
real clock that sleeps and background threads do the work. On the simulated clock
``sleep`` *is* the work: it advances time one tick at a time and, at each tick, runs
every registered peer (the virtual board, then the client) in registration order.
That makes a lockstep run deterministic and as fast as the code allows.
"""

from __future__ import annotations

import time
from typing import Protocol


class Peer(Protocol):
    def tick(self, t_s: float) -> None:
        """Do one period's work at simulated time ``t_s``."""


class Clock(Protocol):
    simulated: bool

    def now(self) -> float: ...

    def sleep(self, dt_s: float) -> None: ...


class RealClock:
    """time.monotonic and time.sleep."""

    simulated = False

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0:
            time.sleep(dt_s)


class SimClock:
    """Simulated time advanced in fixed ticks; ``sleep`` runs the peers at every tick.

    Time is kept as an integer tick count so that it never accumulates rounding
    error: ``now() == ticks * tick_s`` exactly as the same float every run.
    """

    simulated = True

    def __init__(self, tick_s: float = 0.001, start_s: float = 0.0) -> None:
        if tick_s <= 0:
            raise ValueError("tick_s must be > 0")
        self.tick_s = tick_s
        self._start_s = start_s
        self._ticks = 0
        self._peers: list[Peer] = []

    def register(self, peer: Peer) -> None:
        self._peers.append(peer)

    def unregister(self, peer: Peer) -> None:
        """Stop ticking ``peer`` (a test's way to make a host or board hang)."""
        self._peers = [p for p in self._peers if p is not peer]

    @property
    def ticks(self) -> int:
        return self._ticks

    def now(self) -> float:
        return self._start_s + self._ticks * self.tick_s

    def step(self) -> float:
        """Advance one tick and run every peer; returns the new time."""
        self._ticks += 1
        t = self.now()
        for peer in list(self._peers):
            peer.tick(t)
        return t

    def sleep(self, dt_s: float) -> None:
        n = max(1, round(dt_s / self.tick_s)) if dt_s > 0 else 0
        for _ in range(n):
            self.step()
