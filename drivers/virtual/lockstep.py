"""In-process lockstep: the virtual board and the host on python-can's ``virtual`` bus,
driven tick by tick by one simulated clock. Deterministic for a seed, faster than real time.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass

import can

from drivers.clock import SimClock
from drivers.virtual.board import VirtualBoard
from drivers.virtual.faults import FaultPlan
from drivers.virtual.realism import Realism
from sim_model.montecarlo import LaunchDistribution
from sim_model.params import WalkerParams

_channels = itertools.count(1)


@dataclass
class Lockstep:
    clock: SimClock
    board: VirtualBoard
    host_bus: can.BusABC
    """The bus the host's BoardClient uses."""
    board_bus: can.BusABC

    def close(self) -> None:
        self.clock.unregister(self.board)
        self.host_bus.shutdown()
        self.board_bus.shutdown()

    def __enter__(self) -> Lockstep:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_lockstep(
    params: WalkerParams,
    *,
    realism: Realism | None = None,
    faults: FaultPlan | None = None,
    launch: LaunchDistribution | None = None,
    seed: int = 0,
) -> Lockstep:
    """A simulated clock with the virtual board registered on it, and the host's bus.

    Register the host's BoardClient on the same clock (``BoardClient(bus, clock)``
    does so in ``start()``) after the board, so that each tick the board runs first.
    """
    realism = realism or Realism()
    clock = SimClock(tick_s=realism.control_period_s)
    channel = f"walker-lockstep-{os.getpid()}-{next(_channels)}"
    kw = dict(interface="virtual", channel=channel, preserve_timestamps=True)
    board_bus = can.Bus(**kw)
    host_bus = can.Bus(**kw)
    board = VirtualBoard(
        board_bus, params, realism=realism, faults=faults, launch=launch, seed=seed
    )
    clock.register(board)
    return Lockstep(clock, board, host_bus, board_bus)
