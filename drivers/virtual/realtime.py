"""The virtual board in real time: one ``tick`` per control period on a wall-clock grid.

Ticks are scheduled on a deadline grid (``time.monotonic``, next deadline = start +
k * period), so lateness never accumulates into drift: after a late tick the next ones
come sooner until the run is back on the grid. The physics advances exactly one period
per tick. The board's time ``t`` is real time, monotonic seconds since the run started,
read when the tick starts (within the tick lateness of the deadline, measured and
returned as p50/p99/max). Not the deadline: while a late run catches up, deadlines
pass faster than real time and host commands still arrive in real time, so a board
clocked by deadlines would see false command-watchdog timeouts. A run that falls
behind by more than ``RESYNC_S`` (the process was suspended, the machine overloaded)
says so on the log and restarts the grid at the present instead of catching up.

Virtual machines stall now and then for milliseconds, sometimes tens of them (every
thread at once); the lateness statistics show it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from drivers.clock import Peer
from drivers.virtual.realism import Realism
from sim_model.params import WalkerParams

log = logging.getLogger(__name__)

RESYNC_S = 0.100
"""Behind the grid by more than this, the run resynchronises (and logs it)."""
_BIN_S = 1e-5
_N_BINS = 20_000
"""Lateness histogram: 10 us bins up to 200 ms (constant memory for a run of any length)."""


@dataclass(frozen=True)
class RealtimeStats:
    ticks: int
    wall_s: float
    period_s: float
    late_p50_s: float
    """Median lateness of a tick's start behind its deadline (s, 10 us resolution)."""
    late_p99_s: float
    late_max_s: float
    """Exact worst lateness."""
    resyncs: int
    """Times the run fell more than RESYNC_S behind and restarted its grid."""

    def summary(self) -> str:
        us = 1e6
        return (
            f"{self.ticks} ticks in {self.wall_s:.1f} s, lateness p50 {self.late_p50_s * us:.0f} us"
            f" p99 {self.late_p99_s * us:.0f} us max {self.late_max_s * us:.0f} us,"
            f" {self.resyncs} resyncs"
        )


class _Lateness:
    def __init__(self) -> None:
        self.hist = np.zeros(_N_BINS + 1, dtype=np.int64)
        self.max_s = 0.0
        self.n = 0

    def add(self, late_s: float) -> None:
        late_s = max(late_s, 0.0)
        self.hist[min(int(late_s / _BIN_S), _N_BINS)] += 1
        self.max_s = max(self.max_s, late_s)
        self.n += 1

    def quantile(self, q: float) -> float:
        if self.n == 0:
            return math.nan
        k = int(np.searchsorted(np.cumsum(self.hist), q * self.n))
        return min((k + 0.5) * _BIN_S, self.max_s)


def run_realtime(
    board: Peer,
    stop_event: threading.Event,
    period_s: float = 0.001,
    *,
    clock=time.monotonic,
    sleep=time.sleep,
) -> RealtimeStats:
    """Tick ``board`` every ``period_s`` of wall time until ``stop_event`` is set."""
    if period_s <= 0:
        raise ValueError("period_s must be > 0")
    late = _Lateness()
    resyncs = 0
    t0 = clock()
    base, k = t0, 0
    while not stop_event.is_set():
        deadline = base + k * period_s
        now = clock()
        if now < deadline:
            sleep(deadline - now)
            now = clock()
        behind = now - deadline
        if behind > RESYNC_S:
            resyncs += 1
            log.warning("virtual board %.0f ms behind real time: resynchronising", behind * 1e3)
            base, k = now, 0
            deadline = now
            behind = 0.0
        late.add(behind)
        board.tick(now - t0 if late.n > 1 else 0.0)  # the run starts at its first tick
        k += 1
    return RealtimeStats(
        ticks=late.n,
        wall_s=clock() - t0,
        period_s=period_s,
        late_p50_s=late.quantile(0.50),
        late_p99_s=late.quantile(0.99),
        late_max_s=late.max_s,
        resyncs=resyncs,
    )


def warm_up(params: WalkerParams, realism: Realism | None = None) -> int:
    """Walk the board in lockstep to its first heel strike, untimed; returns the strikes.

    The first run in a fresh checkout compiles the model (tens of seconds; cached on
    disk afterwards), and a real-time board must not do that in its first periods, nor
    at its first heel strike. Running the real board code (in lockstep, with a host
    streaming the first step of eq. 13) reaches every compiled path it uses: the launch
    centre, the plant under held forces, the actuator law and the impact.
    """
    from drivers.board_client import BoardClient, Setpoint
    from drivers.codec import Mode
    from drivers.virtual.lockstep import open_lockstep
    from sim_model.control import swing_trajectory
    from sim_model.launch import SPREADS

    lmax, A, T = params.l_2max_m, params.A_m, params.T_set_s
    t_launch: list[float] = []

    def first_step(t: float) -> Setpoint | None:
        if not t_launch:
            return None
        l_sw, v_sw, _ = swing_trajectory(t - t_launch[0], lmax, A, T)
        return Setpoint(Mode.TRACK, lmax, l_sw, v_sw, 1)

    with open_lockstep(params, realism=realism, launch=SPREADS["none"]) as ls:
        client = BoardClient(
            ls.host_bus, ls.clock, stroke_m=(params.l_2min_m, params.l_2max_m), source=first_step
        )
        try:
            client.connect()
            client.wait_for(lambda: client.heartbeat.state.name == "IDLE", 1.0)
            client.arm()
            client.wait_for(lambda: client.heartbeat.state.name == "ARMED", 0.2)
            t_launch.append(ls.clock.now())
            client.wait_for(lambda: not client.heel_strikes.empty(), 2.0 * T)
            client.disarm()
            ls.clock.sleep(0.01)
        finally:
            client.close()
        return client.heel_strikes.qsize()


__all__ = ["RESYNC_S", "RealtimeStats", "run_realtime", "warm_up"]
