"""In-process lockstep: the virtual board and the host on python-can's ``virtual`` bus,
driven tick by tick by one simulated clock. Deterministic for a seed, faster than real time.
"""

from __future__ import annotations

import itertools
import os
import queue
from dataclasses import dataclass

import can
from can.interfaces.virtual import VirtualBus

from drivers.clock import SimClock
from drivers.virtual.board import VirtualBoard
from drivers.virtual.faults import FaultPlan
from drivers.virtual.realism import Realism
from sim_model.montecarlo import LaunchDistribution
from sim_model.params import WalkerParams

_channels = itertools.count(1)


class LockstepBus(VirtualBus):
    """python-can's VirtualBus, with ``send`` copying a frame by its constructor, and a
    non-blocking ``recv(0)`` that does not wait on the queue's condition variable.

    The stock ``send`` deep-copies every message (about 5 us of the 7 us a send
    costs); at three frames per simulated millisecond that alone would cap the
    lockstep speed-up. The channel registry, the queues and ``recv`` are python-can's.
    Timestamps are preserved: in lockstep they are simulated time.
    """

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if timeout == 0:  # lockstep polls: skip the queue's condition-variable wait
            try:
                return self.queue.get_nowait(), False
            except queue.Empty:
                return None, False
        return super()._recv_internal(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        data = bytes(msg.data)
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            bus_queue.put_nowait(
                can.Message(
                    timestamp=msg.timestamp,
                    arbitration_id=msg.arbitration_id,
                    is_extended_id=msg.is_extended_id,
                    is_remote_frame=msg.is_remote_frame,
                    is_error_frame=msg.is_error_frame,
                    dlc=msg.dlc,
                    data=data,
                    channel=self.channel_id,
                    is_rx=bus_queue is not self.queue,
                    check=False,
                )
            )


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
    board_bus = LockstepBus(channel=channel, preserve_timestamps=True)
    host_bus = LockstepBus(channel=channel, preserve_timestamps=True)
    board = VirtualBoard(
        board_bus, params, realism=realism, faults=faults, launch=launch, seed=seed
    )
    clock.register(board)
    return Lockstep(clock, board, host_bus, board_bus)
