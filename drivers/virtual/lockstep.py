"""In-process lockstep: the virtual board and the host on python-can's ``virtual`` bus,
driven tick by tick by one simulated clock. Deterministic for a seed, faster than real time.
"""

from __future__ import annotations

import itertools
import os
import queue
from dataclasses import dataclass

import can
from can.interfaces.virtual import VirtualBus, channels_lock

from drivers.clock import SimClock
from drivers.virtual.board import VirtualBoard
from drivers.virtual.faults import FaultPlan
from drivers.virtual.realism import Realism
from drivers.virtual.truth import VirtualTruth
from sim_model.launch import LaunchDistribution
from sim_model.params import WalkerParams

_channels = itertools.count(1)


class LockstepBus(VirtualBus):
    """python-can's VirtualBus (its channel registry and message semantics), made cheap
    for a loop that passes three frames per simulated millisecond:

    - the receive queue is a ``queue.SimpleQueue`` (C-implemented) instead of a
      ``queue.Queue`` with its condition variables;
    - ``send`` hands a frame to a single receiver without the stock ``deepcopy`` (the
      sender built it for this one send; it is marked rx for the receiver), and copies
      it by constructor when several buses listen;
    - ``recv(0)`` without filters takes the next frame directly.

    Timestamps are preserved: in lockstep they are simulated time.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        with channels_lock:
            fast: queue.SimpleQueue = queue.SimpleQueue()
            self.channel[self.channel.index(self.queue)] = fast
            self.queue = fast  # type: ignore[assignment]

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if timeout == 0 and self._filters is None:
            try:
                return self.queue.get_nowait()
            except queue.Empty:
                return None
        return super().recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        receivers = [q for q in self.channel if q is not self.queue or self.receive_own_messages]
        data = bytes(msg.data)
        for bus_queue in receivers:
            if len(receivers) == 1 and bus_queue is not self.queue:
                out = msg
                out.channel = self.channel_id
                out.is_rx = True
            else:
                out = can.Message(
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
            bus_queue.put_nowait(out)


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
    truth: VirtualTruth | None = None,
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
        board_bus, params, realism=realism, faults=faults, launch=launch, seed=seed, truth=truth
    )
    clock.register(board)
    return Lockstep(clock, board, host_bus, board_bus)
