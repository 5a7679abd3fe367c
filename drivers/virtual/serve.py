"""The virtual robot as a program (``rig virtual-board``): warmed up, in real time, behind
an slcan pseudo-terminal, until SIGINT or SIGTERM; and the ready line its clients wait for.

``run_virtual_board`` prints ``slcan: /dev/pts/N`` as its first stdout line once the board
ticks (the model compiled and warmed up), a line on stderr saying how to connect, and, when
stopped, one ``summary: key=value ...`` line on stdout. ``read_first_line`` is the other
side: a client (a test, ``benchmarks/can_loop.py``) waiting for the ready line. Nothing is
imported here until a board runs: the command line builds its help from this module.
"""

from __future__ import annotations

import os
import select
import sys
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import subprocess

    from drivers.virtual.truth import VirtualTruth
    from sim_model.params import WalkerParams

#: The command watchdog unless ``strict``: the board is a program on a host that stalls
#: for tens of milliseconds, and the host's silence rule on a pseudo-terminal is as
#: tolerant (``rig.backends.SIMULATED_SILENCE_S``).
TOLERANT_WATCHDOG_S = 0.25
#: ... and its state frames at 500 Hz: python-can's slcan driver reads a byte per system
#: call, and the host then spends most of a core on 2000 frames/s.
TOLERANT_REALISM = {"watchdog_s": TOLERANT_WATCHDOG_S, "state_period_s": 0.002}


class ServeError(Exception):
    """The board cannot be served (one line: what failed); not the caller's input."""


@dataclass(frozen=True)
class VirtualBoardOptions:
    """What ``rig virtual-board`` was asked for."""

    params: WalkerParams
    preset: str = "model2"
    """The preset ``params`` came from: named in the ready line."""
    seed: int = 0
    """Of the launches, the sensor noise and the faults."""
    strict: bool = False
    """The design's 20 ms watchdog and 1 kHz state frames, instead of TOLERANT_REALISM."""
    inject: tuple[str, ...] = ()
    """``--inject`` items (FaultPlan settings), e.g. ``("drop=0.01,bounce=1",)``."""
    realism: tuple[str, ...] = ()
    """``--realism`` items, applied over the tolerant (or strict) defaults."""
    launch_spread: str = "nominal"
    """The launch distribution around the launch centre (``sim_model.launch.SPREADS``)."""
    truth: VirtualTruth | None = None
    """The robot's hidden truth (``drivers.virtual.truth``): what it is that the host and
    the model do not know. Its launch, if it has one, replaces ``launch_spread``'s."""
    truth_source: str = ""
    """Where the truth came from (a file), named in the ready line; not its values."""


def run_virtual_board(options: VirtualBoardOptions) -> int:
    """Serve the board until SIGINT or SIGTERM; returns the exit status (0).

    ValueError (one line) for a bad fault, realism setting or launch spread, before
    anything starts; ServeError if no pseudo-terminal can be opened.
    """
    import signal
    import threading

    from drivers.virtual.board import VirtualBoard
    from drivers.virtual.faults import FaultPlan
    from drivers.virtual.realism import Realism, realism_from_items
    from drivers.virtual.realtime import run_realtime, warm_up
    from drivers.virtual.slcan import PtySlcanPort, SlcanBoardBus
    from sim_model.launch import SPREADS

    faults = FaultPlan.parse(",".join(options.inject))
    # a simulation on a host that is not real-time: a tolerant command watchdog, unless
    # strict or the user sets it (the design's 20 ms is for real hardware)
    base = Realism() if options.strict else Realism(**TOLERANT_REALISM)
    realism = realism_from_items(list(options.realism), base)
    if options.launch_spread not in SPREADS:
        raise ValueError(
            f"launch spread {options.launch_spread!r}: choose from {', '.join(SPREADS)}"
        )
    warm_up(options.params, realism)
    try:
        port = PtySlcanPort()
    except OSError as e:
        raise ServeError(f"cannot open a pseudo-terminal: {e.strerror}") from None
    stop = threading.Event()
    caught: list[str] = []

    def on_signal(signum, frame) -> None:
        caught.append(signal.Signals(signum).name)
        stop.set()

    bus = SlcanBoardBus(port)
    saved = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        board = VirtualBoard(
            bus,
            options.params,
            realism=realism,
            faults=faults,
            launch=SPREADS[options.launch_spread],
            seed=options.seed,
            truth=options.truth,
        )
        print(f"slcan: {port.path}", flush=True)
        print(_ready_line(options, realism, port.path), file=sys.stderr, flush=True)
        rt = run_realtime(board, stop, board.dt)
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
        bus.shutdown()
    st = bus.stats
    rejected = board.decoder.stats
    reasons = ",".join(f"{r.value}:{n}" for r, n in sorted(rejected.items()) if n) or "none"
    sent = ",".join(f"{name}:{n}" for name, n in sorted(bus.sent_by_name().items())) or "none"
    print(
        f"summary: stopped_by={caught[0] if caught else 'none'} sent={st.tx_frames} "
        f"received={st.rx_frames} rejected={sum(rejected.values())} reasons={reasons} "
        f"fault_dropped={board.frames_dropped} unheard={st.tx_dropped + st.tx_overflow} "
        f"garbage={st.garbage} connects={st.connects} sent_by_frame={sent} ticks={rt.ticks} "
        f"late_p99_us={rt.late_p99_s * 1e6:.0f} late_max_us={rt.late_max_s * 1e6:.0f} "
        f"resyncs={rt.resyncs}",
        flush=True,
    )
    return 0


def _ready_line(options: VirtualBoardOptions, realism, path: str) -> str:
    """What the board is (its timing, tolerant or strict) and how to connect to it."""
    timing = (
        f"command watchdog {realism.watchdog_s * 1e3:g} ms, "
        f"state frames at {1 / realism.state_period_s:g} Hz"
    )
    if not options.strict:
        timing = (
            f"a simulation on a host that is not real-time: {timing}; "
            "--strict for the design's 20 ms and 1 kHz"
        )
    hidden = ""
    if options.truth is not None and not options.truth.empty:
        hidden = f", a hidden truth from {options.truth_source or 'the caller'}"
    return (
        f"virtual board ({options.preset}, seed {options.seed}{hidden}; {timing}) "
        f"ready on {path}; "
        f"connect with: rig run PROTOCOL --backend slcan --channel {path}  (Ctrl-C to stop)"
    )


def read_first_line(proc: subprocess.Popen, timeout_s: float) -> str:
    """The first stdout line of a ``rig virtual-board --slcan`` process (``slcan: PATH``),
    which it prints once the model is compiled and the board ticks: the ready signal.
    TimeoutError if none comes in time, RuntimeError if the process exits first."""
    fd = proc.stdout.fileno()
    buf = b""
    deadline = time.monotonic() + timeout_s
    while not buf.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"the virtual board said nothing within {timeout_s:g} s ({buf!r})")
        if select.select([fd], [], [], left)[0]:
            chunk = os.read(fd, 1)
            if not chunk:
                raise RuntimeError(f"the virtual board exited ({proc.wait()}) before it was ready")
            buf += chunk
    return buf.decode().strip()


__all__ = [
    "TOLERANT_REALISM",
    "TOLERANT_WATCHDOG_S",
    "ServeError",
    "VirtualBoardOptions",
    "read_first_line",
    "run_virtual_board",
]
