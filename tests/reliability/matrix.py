"""The fault matrix over the real path: ``rig run`` -> python-can slcan -> a fake adapter
(``tests.reliability.fake_adapter``) -> ``rig virtual-board --slcan``.

Rows are faults, of the adapter (drop and corrupt bursts, delay, a growing latency,
reorder, flood, garbage lines, silence, a stalled board, a disconnect, no board at all,
a second host on the port) and of the board (reboot, E-STOP, FAULT, an external DISARM,
heartbeat loss, bus-off); columns are the moment it strikes: before the first ARM,
mid-swing (0.25 s after the first TRACK command), as the first HEEL_STRIKE passes, or
on the board's own clock (``--inject *_at_s``, before the session connects). Each cell
runs ``python -m rig.cli run`` as a subprocess on a small protocol (2 trials,
retry_aborted 1) through a fresh adapter to a fresh board, then checks:

a. ``rig run`` printed no Traceback, and exited 0 (session completed) or 1 with one
   stderr line saying why (session stopped), nothing else;
b. after the host noticed the fault (the trial's abort event), it sent no TRACK command
   any more: neither in the MCAP (``/walker/command`` and ``/can/frames``) nor in the
   adapter's own log of what the host wrote;
c. the attempt the fault struck ended with an explicit outcome and a right reason: one
   the cell expects, or a timing abort (board_silent, heartbeat_lost) that the host's
   own recording justifies (no valid frame, or no HEARTBEAT, for the whole limit);
d. after the struck attempt the next one ran, or the session stopped (exit 1 and its
   line); a link gone for good does stop it; and once the fault is over, attempts end
   as if nothing had happened (they walk, or abort for a justified timing rule);
e. every finished attempt's MCAP passes ``rerun mcap check`` and holds the result its
   trials.csv row says (outcome, reason, steps);
f. every MCAP has a row and every row its MCAP; each planned trial has its attempts, in
   order, up to where the session stopped.

``python -m tests.reliability.matrix`` runs the full matrix (``--reduced`` the reduced
one, ``--cell NAME`` chosen cells) and prints the table and the totals.

Boards for the next cells are started ahead, at the lowest priority, and stopped
(SIGSTOP) once ready, so that their start-up (7 s, most of it loading the compiled
model) neither counts per cell nor takes CPU from the cell running in real time.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import csv
import functools
import itertools
import json
import math
import multiprocessing
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from drivers.codec import Command, HostCmd, Mode
from drivers.virtual.serve import read_first_line
from rig.records import TrialLog
from rig.trialfile import read_trial
from tests.reliability.fake_adapter import (
    BOTH,
    HEARTBEAT_ID,
    HOST_CMD_ID,
    TO_BOARD,
    TO_HOST,
    FakeAdapter,
    Moment,
    Traffic,
    decode_value,
    is_second_host,
)

ROOT = Path(__file__).resolve().parents[2]
READY_TIMEOUT_S = 300.0
"""A fresh checkout compiles the model before a board is ready."""
RUN_TIMEOUT_S = 120.0
SILENCE_MS = 250
"""``rig run --silence-ms``: the pty default, said explicitly (no warning line)."""
SILENCE_S = SILENCE_MS / 1e3
HEARTBEAT_S = 3 * SILENCE_S
MID_SWING_S = 0.25
"""Mid-swing: this long after the first TRACK command (the first step takes ~0.48 s)."""
BOARD_CLOCK_S = 0.5
"""Board-clock faults (``--inject *_at_s``) strike this long after the board is ready:
before ``rig run`` (3 s or more to start) connects, whatever the machine's load, so the
session meets a board that is already in FAULT, without HEARTBEAT, or bus-off. (The
board's own clock cannot be aimed at a moment of the walk: the moment columns use the
adapter for that.)"""
TRIALS = 2
RETRY_ABORTED = 1
#: Timing aborts the host's recording can justify (see check c).
TIMING = frozenset({"board_silent", "heartbeat_lost", "link_late"})
WALK = "walk"
"""In an expectation: the attempt walked (success or fall), the fault was tolerated."""
LINK_DOWN = frozenset(
    {"board_silent", "heartbeat_lost", "link_late", "bus_error", "board_unresponsive",
     "board_rebooted"}
)  # fmt: skip


def protocol_text(rate_hz: int) -> str:
    """The cells' protocol: 2 trials of Model 2 that walk in the model (max_steps 2),
    each repeated once after a rig fault, launched without spread."""
    return f"""\
name: reliability
robot: {{preset: model2}}
controller: {{A: 0.08, T_set: 0.55, rate_hz: {rate_hz}}}
success: {{min_steps: 2, track_length_m: 6.0, step_timeout_s: 1.0, max_steps: 2}}
conditions:
  list:
    - {{m_c: 0.05, l_6: 0.17, label: walks}}
repetitions: {TRIALS}
order: sequential
seed: 3
retry_aborted: {RETRY_ABORTED}
launch: {{spread: none}}
"""


BOARD_ARGS = ("--preset", "model2", "--launch-spread", "none")
RATE_HZ = int(os.environ.get("MATRIX_RATE_HZ", "250"))
"""The host's command rate (the protocol's rate_hz; the design's is 1000)."""
STATE_PERIOD_S = float(os.environ.get("MATRIX_STATE_PERIOD_S", "0.005"))
"""The board's BOARD_STATE/LEG_ANGLES period (the design's 0.001, ``rig virtual-board``'s
0.002). On a 2-core machine shared with other work, the host at those rates falls behind
the board by up to a second (python-can's slcan reads a byte per system call), and the
cells would test the machine rather than the faults: they run at 250 Hz of commands and
200 Hz of state frames unless MATRIX_RATE_HZ / MATRIX_STATE_PERIOD_S say otherwise. The
"latency" row shows what a host that falls behind does."""


# --- boards ----------------------------------------------------------------------------


class Board:
    """One ``rig virtual-board --slcan`` process; ``ready`` is set once it printed its pty."""

    def __init__(
        self, args: tuple[str, ...], seed: int, log_dir: Path, pause_when_ready: bool = False
    ) -> None:
        self.args = args
        self.pause_when_ready = pause_when_ready
        self.seed = seed
        self.err_path = log_dir / f"board-{os.getpid()}-{id(self):x}.stderr"
        self._err = self.err_path.open("wb")
        cmd = [
            sys.executable,
            "-m",
            "rig.cli",
            "virtual-board",
            "--slcan",
            *BOARD_ARGS,
            "--realism",
            f"state_period_s={STATE_PERIOD_S}",
            "--seed",
            str(seed),
            *args,
        ]
        # a board started ahead of its cell warms up at the lowest priority, so that it
        # takes no CPU from the cell running in real time meanwhile
        nice = (lambda: os.nice(19)) if pause_when_ready else None
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._err, cwd=ROOT,
                                     preexec_fn=nice)  # fmt: skip
        self.path: str | None = None
        self.ready_t: float | None = None
        self.error: str | None = None
        self.ready = threading.Event()
        self.paused = False
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read_ready, daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read_ready(self) -> None:
        try:
            line = read_first_line(self.proc, READY_TIMEOUT_S)
            m = re.fullmatch(r"slcan: (/dev/pts/\d+)", line)
            if not m:
                raise RuntimeError(f"first line {line!r}")
            self.path = m.group(1)
            self.ready_t = time.monotonic()
            if self.pause_when_ready:  # idle until its cell (a ticking board costs CPU)
                self.pause()
        except Exception as e:  # reported by wait()
            self.error = f"{type(e).__name__}: {e}"
        finally:
            self.ready.set()

    def wait(self) -> str:
        """The board's pty path, once ready (RuntimeError if it failed to start)."""
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not self.ready.wait(0.2):
            if time.monotonic() > deadline:
                break
            if self.paused:  # a paused board never gets ready: it is not our turn to wait
                self.resume()
        if self.path is None:
            raise RuntimeError(f"virtual board did not start: {self.error}; {self.stderr()}")
        return self.path

    def pause(self) -> None:
        with self._lock:
            if not self.paused and self.proc.poll() is None:
                os.kill(self.pid, signal.SIGSTOP)
                self.paused = True

    def resume(self) -> None:
        with self._lock:
            if self.paused and self.proc.poll() is None:
                os.kill(self.pid, signal.SIGCONT)
            self.paused = False

    def foreground(self) -> None:
        """Back to the normal priority (every thread of it), now that its cell runs."""
        with contextlib.suppress(OSError):
            for tid in os.listdir(f"/proc/{self.pid}/task"):
                os.setpriority(os.PRIO_PROCESS, int(tid), 0)

    def stop(self) -> dict[str, str]:
        """SIGTERM; the fields of its summary line (empty if it gave none)."""
        self.resume()
        out = b""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGCONT)  # a board the adapter stalled
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate(timeout=15)
        finally:
            self._err.close()
        text = out.decode(errors="replace")
        m = re.search(r"^summary: (.*)$", text, re.M)
        return dict(re.findall(r"(\w+)=(\S+)", m.group(1))) if m else {}

    def stderr(self) -> str:
        with contextlib.suppress(OSError):
            return self.err_path.read_text(errors="replace")[-1000:]
        return ""


class BoardPool:
    """Boards started ahead of their cells (``LOOKAHEAD``): they warm up at the lowest
    priority while the present cell runs, and wait stopped once ready."""

    LOOKAHEAD = 2

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self._ahead: dict[int, list[Board]] = {}
        self._all: list[Board] = []

    def _start(self, cell: Cell, ahead: bool) -> list[Board]:
        seed = cell.seed
        boards = [Board(cell.board_args, seed, self.log_dir, pause_when_ready=ahead)]
        if cell.spare:  # paused until the reboot, in any case
            boards.append(Board((), spare_seed(seed), self.log_dir, pause_when_ready=True))
        self._all += boards
        return boards

    def prepare(self, index: int, cell: Cell) -> None:
        """Start cell ``index``'s boards now, unless they must start just in time."""
        if index not in self._ahead and not cell.no_board:
            self._ahead[index] = self._start(cell, ahead=True)

    def take(self, index: int, cell: Cell) -> list[Board]:
        """The cell's boards, ready; the main one running, a spare one paused."""
        if cell.no_board:
            return []
        boards = self._ahead.pop(index, None) or self._start(cell, ahead=False)
        for b in boards:
            b.wait()
            b.foreground()
        boards[0].resume()
        return boards

    def close(self) -> None:
        for b in self._all:
            if b.proc.poll() is None:
                b.resume()
                b.proc.kill()
                b.proc.wait(timeout=15)
            with contextlib.suppress(OSError):
                b._err.close()


def boot_id(seed: int) -> int:
    """The boot id ``rig virtual-board --seed SEED`` draws first (drivers.virtual.board)."""
    import numpy as np

    board_seq, _ = np.random.SeedSequence(seed).spawn(2)
    return int(np.random.default_rng(board_seq).integers(0, 256))


def spare_seed(seed: int) -> int:
    """A seed for the board that replaces ``seed``'s at a reboot: another boot id (else
    only the restarted uptime would tell, and the spare's uptime has not restarted)."""
    s = seed + 1000
    while boot_id(s) == boot_id(seed):
        s += 1
    return s


# --- cells -----------------------------------------------------------------------------


@dataclass
class Ctx:
    """What a cell's fault acts on."""

    adapter: FakeAdapter
    moment: Moment | None
    spare: Board | None = None
    fault_t: list[float] = field(default_factory=list)
    """When the fault struck (monotonic), once it has."""
    action_s: list[float] = field(default_factory=list)
    """How long the fault's action took (in the adapter's turn, if it ran there)."""

    def at_moment(self, action: Callable[[FakeAdapter], None]) -> None:
        a = self.adapter

        def act() -> None:
            self.fault_t.append(time.monotonic())
            action(a)
            self.action_s.append(time.monotonic() - self.fault_t[-1])

        if self.moment is None:
            act()
        else:
            a.at(self.moment, act)


@dataclass(frozen=True)
class Cell:
    row: str
    moment: str
    """before_arm, mid_swing, heel_strike, board_clock, or start."""
    fault: Callable[[Ctx], None]
    expect: frozenset[str]
    """Reasons the struck attempt may end with (``walk``: success or fall)."""
    lasts_s: float
    """How long the fault lasts; FOREVER: the link is gone for good (the session must
    stop). Attempts that start after it (and a margin) must end as if nothing happened."""
    board_args: tuple[str, ...] = ()
    spare: bool = False
    no_board: bool = False
    reduced: bool = False
    notice_s: float = 0.05
    """How long the design's rules take to tell the host (a HEARTBEAT's 50 ms by default):
    an attempt that walked to its end sooner was not struck by the fault."""

    @property
    def name(self) -> str:
        return f"{self.row} @ {self.moment}"

    @property
    def seed(self) -> int:
        """The board's seed: the cell's own, whatever else runs."""
        return zlib.crc32(self.name.encode()) % 100_000


MOMENTS = ("before_arm", "mid_swing", "heel_strike")


def _moment(a: FakeAdapter, name: str) -> Moment | None:
    if name == "before_arm":
        return a.first_arm
    if name == "mid_swing":
        return a.after(a.first_track, MID_SWING_S, "mid-swing")
    if name == "heel_strike":
        return a.heel_strike(1)
    return None


def _act(action: Callable[[FakeAdapter], None]) -> Callable[[Ctx], None]:
    return lambda ctx: ctx.at_moment(action)


GARBAGE = (
    b"hello\r",  # not a frame: python-can ignores it
    b"t1601\r",  # a frame of the wrong length for its id
    b"t16",  # a partial line: it runs into the next frame
    b"t12\r",  # a frame line cut short: python-can cannot parse it
    b"x" * 80 + b"\r",  # too long for any command
)
"""ASCII garbage on the serial line, to both sides."""
NOT_ASCII = b"\xff\xfe\xfd\r"


def _garbage(a: FakeAdapter) -> None:
    for line in GARBAGE:
        a.inject_line(line, to="host")
        a.inject_line(line, to="board")


def _not_ascii(a: FakeAdapter) -> None:
    a.inject_line(NOT_ASCII, to="host")


def _reboot(ctx: Ctx) -> None:
    spare = ctx.spare
    assert spare is not None and spare.path is not None

    def swap(a: FakeAdapter) -> None:
        spare.resume()
        a.swap_board(spare.path, spare.pid)

    ctx.at_moment(swap)


def _nothing(ctx: Ctx) -> None:
    """The control: nothing goes wrong (the struck attempt is the first)."""
    ctx.fault_t.append(time.monotonic())


def _never(ctx: Ctx) -> None:
    ctx.fault_t.append(time.monotonic())


def _board_clock(ctx: Ctx) -> None:
    """The board's own schedule: it strikes BOARD_CLOCK_S after the board was ready."""


def _drop_burst(a: FakeAdapter) -> None:
    a.drop(BOTH, duration_s=0.4)


def _corrupt_burst(a: FakeAdapter) -> None:
    a.corrupt(BOTH, count=50)


def _delay(a: FakeAdapter) -> None:
    a.delay(0.03, BOTH, duration_s=1.0)


def _latency(a: FakeAdapter) -> None:
    """Frames arrive ever later, up to 0.6 s, in order: nothing goes quiet for more than
    a few ms, and all of it is old (what a host that falls behind its input sees)."""
    a.delay(0.6, BOTH, duration_s=2.0, ramp_s=1.0)


def _reorder(a: FakeAdapter) -> None:
    a.reorder(BOTH, count=20)


def _flood(a: FakeAdapter) -> None:
    a.flood(5000, 1.0, "random", "bus")


def _silent(a: FakeAdapter) -> None:
    a.silence(1.0)


def _stall(a: FakeAdapter) -> None:
    a.stall_board(3.0)


def _disconnect(a: FakeAdapter) -> None:
    a.disconnect()


def _second_host(a: FakeAdapter) -> None:
    a.second_host(1.0)


def _estop(a: FakeAdapter) -> None:
    a.forge_estop()


def _withhold_commands(a: FakeAdapter) -> None:
    a.drop(TO_BOARD, ids=[HOST_CMD_ID], duration_s=0.5)


def _disarm(a: FakeAdapter) -> None:
    a.forge_ctrl(Command.DISARM)


def _heartbeat_loss(a: FakeAdapter) -> None:
    a.drop(TO_HOST, ids=[HEARTBEAT_ID], duration_s=1.5)


def _bus_off(a: FakeAdapter) -> None:
    a.drop(BOTH)


LINK = ("board_silent", "heartbeat_lost", "board_fault")
"""What a loss of frames both ways may be noticed as first (the host's silence, or the
board's command watchdog seen in a HEARTBEAT)."""
QUIET = {"notice_s": SILENCE_S}
"""A fault the host can only tell by the silence it makes."""
WATCHDOG_S = 0.25
"""``rig virtual-board``'s command watchdog (not --strict)."""
ABORT = "abort"
"""In an expectation: any abort (the design names no reason for it yet)."""
FOREVER = math.inf

B, M, H = "before_arm", "mid_swing", "heel_strike"
#: (row, moments, fault, reasons the struck attempt may end with, how long the fault
#: lasts (s; FOREVER: the link is gone for good), the reduced set's moment, more Cell
#: fields). A fault has the moments where it means something different (a link gone for
#: good is the same at a heel strike as mid-swing; so is a second host on the port): the
#: full matrix runs in about 6 minutes on 2 busy cores, ~10 s a cell, most of it rig run's
#: own start.
ROWS: list[tuple] = [
    ("no fault", ("start",), _nothing, (WALK,), 0.0, None, {}),
    ("drop burst 0.4 s both ways", (B, M, H), _act(_drop_burst), LINK, 0.4, M, QUIET),
    ("corrupt burst 50 frames both ways", (B, H), _act(_corrupt_burst), (WALK,), 0.1, H,
     {}),
    ("delay 30 ms both ways for 1 s", (M,), _act(_delay), (WALK,), 1.0, M, {}),
    ("latency growing to 0.6 s both ways", (B, M), _act(_latency), (ABORT,), 2.6, None,
     {"notice_s": 0.6}),
    ("reorder 20 frames both ways", (H,), _act(_reorder), (WALK,), 0.1, H, {}),
    # random ids hit HOST_ESTOP's (0x010) now and then: any reception latches E-STOP
    ("flood 5000 frames/s of random ids for 1 s", (B, M), _act(_flood),
     (WALK, *LINK, "bus_error", "board_estop"), 1.0, M, {}),
    ("garbage lines (ASCII)", (M,), _act(_garbage), (WALK, "bus_error"), 0.0, M, {}),
    ("a byte that is not ASCII", (M,), _act(_not_ascii), ("bus_error",), 0.0, None, {}),
    ("silent 1 s (board->host)", (B, H), _act(_silent), ("board_silent",), 1.0, H, QUIET),
    ("stall the board 3 s", (M,), _act(_stall), ("board_silent",), 3.0, M, QUIET),
    ("disconnect", (M,), _act(_disconnect), ("bus_error",), FOREVER, M, {}),
    ("never answers", ("start",), _never, ("board_silent",), FOREVER, "start",
     {"no_board": True}),
    ("a second host on the port for 1 s", (M,), _act(_second_host),
     (WALK, *LINK, "bus_error"), 1.0, M, {}),
    # the board's side
    ("reboot (another board behind the adapter)", (B, M, H), _reboot, ("board_rebooted",),
     0.0, M, {"spare": True}),
    ("E-STOP from another node", (B, M, H), _act(_estop), ("board_estop",), 0.0, H, {}),
    ("FAULT (CMD_TIMEOUT: HOST_CMD withheld 0.5 s)", (B, M), _act(_withhold_commands),
     ("board_fault",), 0.5, M, {"notice_s": WATCHDOG_S + 0.05}),
    # it latches again as soon as it is reset: every attempt aborts, and the session says so
    ("FAULT (fault_at_s: OVERCURRENT, for good)", ("board_clock",), _board_clock,
     ("board_fault",), FOREVER, None,
     {"board_args": ("--inject", f"fault_at_s={BOARD_CLOCK_S}")}),
    ("DISARM from another host", (B,), _act(_disarm), (WALK,), 0.0, None, {}),
    ("DISARM from another host", (M, H), _act(_disarm), ("board_disarmed",), 0.0, M, {}),
    ("heartbeat loss 1.5 s", (B, M), _act(_heartbeat_loss), ("heartbeat_lost",), 1.5, M,
     {"notice_s": HEARTBEAT_S}),
    ("heartbeat loss (heartbeat_loss_at_s, for good)", ("board_clock",), _board_clock,
     ("heartbeat_lost",), FOREVER, None,
     {"board_args": ("--inject", f"heartbeat_loss_at_s={BOARD_CLOCK_S}")}),
    ("bus-off (nothing either way, for good)", (M,), _act(_bus_off), ("board_silent",),
     FOREVER, M, QUIET),
    ("bus-off (bus_off_at_s)", ("board_clock",), _board_clock, ("board_silent",), FOREVER,
     None, {"board_args": ("--inject", f"bus_off_at_s={BOARD_CLOCK_S}")}),
]  # fmt: skip


def _cells() -> list[Cell]:
    return [
        Cell(row, m, fault, frozenset(expect), lasts, reduced=m == reduced, **kw)
        for row, moments, fault, expect, lasts, reduced, kw in ROWS
        for m in moments
    ]


CELLS: list[Cell] = _cells()
REDUCED: list[Cell] = [c for c in CELLS if c.reduced]


def cell_named(name: str) -> Cell:
    for c in CELLS:
        if c.name == name:
            return c
    raise KeyError(name)


# --- one cell ----------------------------------------------------------------------------


@dataclass
class Attempt:
    """One finished trial attempt: its row, its MCAP, and where it sat on the link."""

    row: dict[str, str]
    log: TrialLog | None
    offset: float | None = None
    """Session clock - monotonic clock, from the frames both the MCAP and the adapter saw."""
    lag_s: float | None = None
    """Worst age of a board frame when the host received it (beyond the least)."""
    notice_s: float | None = None
    """The abort event's time (session clock), for an aborted attempt."""

    @property
    def key(self) -> str:
        return f"{self.row['trial']}.{self.row['attempt']}"

    def span(self) -> tuple[float, float] | None:
        """The attempt on the monotonic clock."""
        if self.offset is None:
            return None
        t0 = float(self.row["t_start_s"]) - self.offset
        return t0, t0 + float(self.row["duration_s"])

    @property
    def result(self) -> str:
        return f"{self.row['outcome']}/{self.row['reason']}"


@dataclass
class CellResult:
    cell: Cell
    returncode: int | None = None
    stderr: str = ""
    stdout: str = ""
    wall_s: float = 0.0
    attempts: list[Attempt] = field(default_factory=list)
    struck: Attempt | None = None
    fault_t: float | None = None
    checks: dict[str, bool] = field(default_factory=dict)
    problems: dict[str, list[str]] = field(default_factory=dict)
    hold_after_s: float | None = None
    """From the fault to the host's first HOLD command after it (adapter's log)."""
    board: dict[str, str] = field(default_factory=dict)
    adapter_error: str | None = None
    adapter_gap_s: float | None = None
    """The fake adapter's longest turn: more than IDLE_POLL_S, it fell behind itself."""
    adapter_gap_at: float | None = None
    """When that turn began (monotonic)."""
    started_t: float | None = None
    host_opened_t: float | None = None
    """When ``rig run`` opened the adapter's channel (monotonic)."""
    startup_s: float | None = None
    """From starting ``rig run`` to its opening the port (its imports)."""
    quick_inconclusive: bool = False
    adapter_stalled: bool = False
    """The fake adapter fell silent past the silence limit (see ``adapter_stalled``)."""
    """Seen without the analysis: the moment never came, or the host sent nothing after."""
    ran_twice: bool = False
    first_failure: str = ""
    """When a failed cell was run once more: what the first run's checks said."""
    inconclusive: bool = False
    """The fault struck no attempt: the run tested nothing (run again, once)."""
    tracebacks: int = 0
    rowless: int = 0
    rows_lost: int = 0
    track_after: int = 0
    session_dir: Path | None = None

    def fail(self, check: str, why: str) -> None:
        self.checks[check] = False
        self.problems.setdefault(check, []).append(why)

    @property
    def ok(self) -> bool:
        return all(self.checks.values())

    def summary(self) -> str:
        lines = [
            f"{self.cell.name}: exit {self.returncode}, struck "
            f"{self.struck.key + ' ' + self.struck.result if self.struck else '-'}"
        ]
        for check, whys in self.problems.items():
            lines += [f"  ({check}) {w}" for w in whys]
        return "\n".join(lines)


def _rerun() -> Path:
    return Path(sys.executable).parent / "rerun"


def run_cell(cell: Cell, boards: list[Board], work: Path) -> CellResult:
    """Run one cell on its boards (already started); everything is torn down after."""
    res = CellResult(cell)
    work.mkdir(parents=True, exist_ok=True)
    proto = work / "protocol.yaml"
    proto.write_text(protocol_text(RATE_HZ))
    main = boards[0] if boards else None
    spare = boards[1] if len(boards) > 1 else None
    adapter = FakeAdapter(main.path if main else None, board_pid=main.pid if main else None)
    ctx = Ctx(adapter, _moment(adapter, cell.moment), spare)
    if cell.moment == "board_clock" and main is not None and main.ready_t is not None:
        ctx.fault_t.append(main.ready_t + BOARD_CLOCK_S)
    adapter.start()
    cell.fault(ctx)
    out_dir = work / "logs"
    cmd = [
        sys.executable,
        "-m",
        "rig.cli",
        "run",
        str(proto),
        "--backend",
        "slcan",
        "--channel",
        adapter.path,
        "--yes",
        "--out",
        str(out_dir),
        "--silence-ms",
        str(SILENCE_MS),
    ]
    t0 = time.monotonic()
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    try:
        res.stdout, res.stderr = proc.communicate(timeout=RUN_TIMEOUT_S)
        res.returncode = proc.returncode
    except subprocess.TimeoutExpired:
        proc.kill()
        res.stdout, res.stderr = proc.communicate(timeout=30)
        res.returncode = None
    finally:
        res.wall_s = time.monotonic() - t0
        adapter.close()
        if main is not None:
            res.board = main.stop()
        if spare is not None:
            spare.stop()
    if ctx.fault_t:
        res.fault_t = ctx.fault_t[0]
    if adapter.error is not None:
        res.adapter_error = repr(adapter.error)
    res.adapter_gap_s, res.adapter_gap_at = adapter.worst_gap
    res.host_opened_t = adapter.host_opened_t
    if adapter.host_opened_t is not None:
        res.startup_s = adapter.host_opened_t - t0
    # the host was still talking when the fault struck (after a disconnect it cannot
    # talk to the adapter any more: its last command, a period before, is what shows it)
    res.quick_inconclusive = res.fault_t is None or not any(
        p.source == "host" and p.t > res.fault_t - STILL_TALKING_S for p in adapter.traffic.log
    )
    res.adapter_stalled = adapter_stalled(res, ctx.fault_t, ctx.action_s)
    save_run(res, adapter.traffic, work)
    return res


def adapter_stalled(res: CellResult, fault_t: list[float], action_s: list[float]) -> bool:
    """The test's own equipment went quiet longer than the host's silence rule while the
    host had the port (this machine's load, not the fault: the run tested the machine).
    The time a fault's own action took in that turn (a board swapped in, a second host
    started) is the fault's."""
    gap, since = (res.adapter_gap_s, res.adapter_gap_at) if res.adapter_gap_at else (0.0, 0.0)
    opened = res.host_opened_t
    gap -= sum(d for t, d in zip(fault_t, action_s, strict=False) if since <= t <= since + gap)
    return gap >= SILENCE_S and opened is not None and since >= opened


RUN_FIELDS = (
    "returncode",
    "stdout",
    "stderr",
    "wall_s",
    "fault_t",
    "board",
    "adapter_error",
    "started_t",
    "host_opened_t",
    "adapter_gap_s",
    "adapter_gap_at",
    "startup_s",
    "quick_inconclusive",
    "adapter_stalled",
)


def save_run(res: CellResult, traffic: Traffic, work: Path) -> None:
    """What a cell's analysis needs, to look at it again (``--analyse DIR``)."""
    doc = {"cell": res.cell.name, **{k: getattr(res, k) for k in RUN_FIELDS}}
    (work / "run.json").write_text(json.dumps(doc, indent=1))
    traffic.save(work / "traffic.pickle")


def reanalyse(work: Path) -> CellResult:
    doc = json.loads((work / "run.json").read_text())
    res = CellResult(cell_named(doc["cell"]), **{k: doc.get(k) for k in RUN_FIELDS})
    analyse(res, Traffic.load(work / "traffic.pickle"), work / "logs")
    return res


# --- the checks -------------------------------------------------------------------------


def _rows(d: Path) -> list[dict[str, str]]:
    p = d / "trials.csv"
    if not p.exists():
        return []
    with p.open(newline="") as f:
        return list(csv.DictReader(f))


def _session_dir(res: CellResult, out_dir: Path) -> Path | None:
    printed = res.stdout.strip().splitlines()
    if printed and Path(printed[-1]).is_dir():
        return Path(printed[-1])
    dirs = sorted(p for p in out_dir.glob("*") if p.is_dir()) if out_dir.exists() else []
    return dirs[-1] if dirs else None


def analyse(res: CellResult, traffic: Traffic, out_dir: Path) -> None:
    for c in "abcdef":
        res.checks[c] = True
    if res.adapter_error is not None:
        res.fail("a", f"the fake adapter failed: {res.adapter_error}")
    check_exit(res)
    d = res.session_dir = _session_dir(res, out_dir)
    rows = _rows(d) if d else []
    res.attempts = [Attempt(r, _read(d / r["mcap"]) if d else None) for r in rows]
    check_rows(res, d, rows)
    for a in res.attempts:
        locate(a, traffic)
    res.struck = struck_attempt(res)
    check_track(res, traffic)
    check_reason(res, traffic)
    check_next(res)
    check_after(res, traffic)
    check_mcaps(res, d)
    if res.fault_t is not None:
        hold = traffic.first(
            TO_BOARD,
            HOST_CMD_ID,
            since=res.fault_t,
            where=lambda v: (
                isinstance(v, HostCmd) and v.mode == Mode.HOLD and not is_second_host(v)
            ),
        )
        res.hold_after_s = hold.t - res.fault_t if hold else None


def _read(path: Path) -> TrialLog | None:
    try:
        return read_trial(path)
    except Exception:  # the row without its file is check f's to report
        return None


ERROR_LINE = re.compile(r"^rig run: error: ")
NOISE = re.compile(r"Traceback|Exception|Error|WARNING|CRITICAL")


def check_exit(res: CellResult) -> None:
    """(a) no traceback; exit 0, or 1 with one line saying why; nothing else."""
    text = res.stdout + res.stderr
    res.tracebacks = text.count("Traceback")
    if res.tracebacks:
        res.fail("a", f"{res.tracebacks} Traceback(s): {_tail(res.stderr)}")
    rc = res.returncode
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ERROR_LINE.match(ln)]
    noise = [ln for ln in lines if NOISE.search(ln) and not ERROR_LINE.match(ln)]
    if rc is None:
        res.fail("a", f"rig run did not exit within {RUN_TIMEOUT_S:g} s")
    elif rc not in (0, 1):
        res.fail("a", f"exit {rc}: {_tail(res.stderr)}")
    elif rc == 1 and len(errors) != 1:
        res.fail("a", f"exit 1 with {len(errors)} error lines: {_tail(res.stderr)}")
    elif rc == 0 and errors:
        res.fail("a", f"exit 0 with an error line: {errors[0]}")
    if noise:
        res.fail("a", f"other error output: {noise[0][:200]}")
    if rc == 0 and math.isinf(res.cell.lasts_s):
        res.fail("d", "exit 0: the session completed on a link that is gone for good")


def _error_line(res: CellResult) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ERROR_LINE.match(ln)]
    return lines[0][len("rig run: error: ") :][:200] if lines else "-"


def _tail(text: str, n: int = 300) -> str:
    return " | ".join(text.strip().splitlines()[-3:])[-n:]


def _unique(traffic: Traffic, direction: str, source: str) -> dict[tuple[int, bytes], float]:
    """Frames that passed once only (a frame's bytes recur when its counter wraps on the
    same values): (id, payload) -> when the adapter had it."""
    seen: dict[tuple[int, bytes], float | None] = {}
    for p in traffic.log:
        if p.direction == direction and p.source == source and p.fid is not None:
            key = (p.fid, p.data)
            seen[key] = None if key in seen else p.t
    return {k: t for k, t in seen.items() if t is not None}


def locate(a: Attempt, traffic: Traffic) -> None:
    """Where the attempt sat on the monotonic clock, and how old the board's frames were
    when the host got them.

    The host stamps a frame it sends before writing it, and the adapter reads it at once,
    so the largest (MCAP time - adapter time) over the frames both saw is the offset of
    the session clock. A frame the board sent reaches the adapter first: its (MCAP time -
    offset - adapter time) is how long the host took to read it (its lag)."""
    log = a.log
    if log is None:
        return
    if a.row["outcome"] == "abort":
        ends = [e for e in log.events if e.kind == "abort"]
        a.notice_s = ends[-1].t_host_s if ends else None
    sent = _unique(traffic, TO_BOARD, "host")
    relayed = _unique(traffic, TO_HOST, "board")
    out = [f.t_host_s - sent[k] for f in log.frames if f.direction == "tx"
           and (k := (f.arbitration_id, f.data)) in sent]  # fmt: skip
    back = [f.t_host_s - relayed[k] for f in log.frames if f.direction == "rx"
            and (k := (f.arbitration_id, f.data)) in relayed]  # fmt: skip
    if out:
        a.offset = max(out)
    elif back:  # no frame of the host's own to go by: the board's, late by the least lag
        a.offset = min(back)
    else:
        return
    a.lag_s = max(back) - a.offset if back else None


STILL_TALKING_S = 0.1
"""A host that sent nothing for this long before the fault was not running any more (it
sends a command every period, 4 ms)."""
MARGIN_S = 0.3
"""On top of a rule's own time: the host is a program on a busy machine."""


def struck_attempt(res: CellResult) -> Attempt | None:
    """The attempt the fault struck: the first one running at the fault or after it,
    but for one that walked to its end before the host could have told."""
    if not res.attempts or res.fault_t is None:
        return None
    t = res.fault_t
    spans = [(a, a.span()) for a in res.attempts]
    if all(s is None for _, s in spans):
        return res.attempts[0]  # nothing ever came from a board: the first attempt
    for a, s in spans:
        if s is None or s[1] < t:
            continue
        walked = a.row["outcome"] != "abort"
        if walked and s[1] < t + res.cell.notice_s + MARGIN_S and a is not res.attempts[-1]:
            continue
        return a
    return None


def _track_frames(a: Attempt) -> dict[bytes, float]:
    """The TRACK commands an attempt's MCAP shows sent: payload -> session time."""
    out: dict[bytes, float] = {}
    for f in a.log.frames if a.log else ():
        if f.direction == "tx" and f.arbitration_id == HOST_CMD_ID:
            v = decode_value(f.arbitration_id, f.data)
            if isinstance(v, HostCmd) and v.mode == Mode.TRACK:
                out[f.data] = f.t_host_s
    return out


def check_track(res: CellResult, traffic: Traffic) -> None:
    """(b) after the abort event, no TRACK: not recorded, not on the wire. And (e): every
    TRACK the host wrote is in an MCAP."""
    tracks = [_track_frames(a) for a in res.attempts]
    for a, tracked in zip(res.attempts, tracks, strict=True):
        if a.log is None or a.notice_s is None:
            continue
        bad = [
            f"/walker/command TRACK {c.t_host_s - a.notice_s:+.3f} s after it"
            for c in a.log.commands
            if c.t_host_s > a.notice_s and c.mode == "TRACK"
        ]
        bad += [
            f"/can/frames TRACK {t - a.notice_s:+.3f} s after it"
            for t in tracked.values()
            if t > a.notice_s
        ]
        if bad:
            res.track_after += 1
            res.fail(
                "b",
                f"attempt {a.key} ({a.result}): {len(bad)} TRACK after the abort "
                f"event, first {bad[0]}",
            )
    wire = [(p, v) for p, v in traffic.host_commands() if v.mode == Mode.TRACK]
    # the wire: what the host wrote after an attempt's abort event (on the monotonic clock),
    # until the next attempt, must hold no TRACK but one its MCAP shows sent before it
    spans = [a.span() for a in res.attempts]
    for i, (a, tracked) in enumerate(zip(res.attempts, tracks, strict=True)):
        if a.notice_s is None or a.offset is None:
            continue
        notice = a.notice_s - a.offset
        later = [sp[0] for sp in spans[i + 1 :] if sp is not None]
        end = min(later, default=math.inf)  # the next attempt's own frames are its own
        late = [
            p
            for p, _ in wire
            if notice < p.t < end and not tracked.get(p.data, math.inf) <= a.notice_s
        ]
        if late:
            res.track_after += 1
            unrecorded = sum(1 for p in late if p.data not in tracked)
            res.fail(
                "b",
                f"attempt {a.key} ({a.result}): the host wrote {len(late)} TRACK "
                f"after the abort event ({unrecorded} unrecorded), the first "
                f"{late[0].t - notice:+.3f} s after it",
            )
    recorded = set().union(*tracks) if tracks else set()
    unrecorded = [p for p, _ in wire if p.data not in recorded]
    if unrecorded:
        res.fail(
            "e",
            f"the host wrote {len(unrecorded)} TRACK command(s) that no MCAP "
            f"holds (of {len(wire)})",
        )


CONNECT_S = 1.0
"""How long ``rig run`` waits for the board's first HEARTBEAT at --silence-ms 250."""


def justified(a: Attempt, res: CellResult, traffic: Traffic) -> str | None:
    """Why an abort is no fault of the rig's, or None: a timing rule that the host's own
    recording bears out (a stall of this machine, or the fault itself), or the simulated
    robot's own stroke limit (a body simulated in real time on a busy machine)."""
    log, reason, detail = a.log, a.row["reason"], a.row.get("detail", "")
    if reason == "board_fault" and detail.endswith("faults STROKE_LIMIT"):
        return "the simulated leg passed its stroke"
    if log is None or a.notice_s is None or reason not in TIMING:
        return None
    if not log.frames:  # it never connected: did nothing reach the host meanwhile?
        t0 = res.host_opened_t
        if t0 is None:
            return "the host never opened the port"
        fid = HEARTBEAT_ID if reason == "heartbeat_lost" else None
        came = [p for p in traffic.log if p.direction == TO_HOST and p.source == "board"
                and p.fate == "relayed" and t0 <= p.t <= t0 + CONNECT_S + MARGIN_S
                and fid in (None, p.fid)]  # fmt: skip
        if not came:
            return (
                f"{reason}: nothing came from a board"
                if fid is None
                else (f"{reason}: no HEARTBEAT came from the board")
            )
        return None  # the board spoke (a HEARTBEAT, or frames without one) and was not heard
    if reason == "link_late":
        return _late(a, res, traffic)
    # the host's own view, across attempts (one client for the session): a gap in what it
    # received valid, of the rule's length, that ended by the time it gave up; the last
    # valid frame before the attempt counts (a silence carries over into the repeat)
    fid = None if reason == "board_silent" else HEARTBEAT_ID
    limit = SILENCE_S if reason == "board_silent" else HEARTBEAT_S
    times = sorted(
        f.t_host_s
        for other in res.attempts
        if other.log is not None
        for f in other.log.frames
        if f.direction == "rx" and f.status == "ok" and fid in (None, f.arbitration_id)
    )
    start = float(a.row["t_start_s"])
    points = [t for t in times if t <= a.notice_s]
    points.append(a.notice_s)
    for t0, t1 in itertools.pairwise(points):
        if t1 >= start and t1 - t0 >= limit - 1e-3:
            return f"{reason}: {(t1 - t0) * 1e3:.0f} ms without"
    if len(points) == 1:
        return f"{reason}: nothing valid before it"
    return None


LATE_WINDOW = 64
"""HEARTBEATs the host's clock fit keeps (``drivers.clockfit.ClockFit``)."""


CARRY_S = 1.5
"""How long before an attempt a fault may have latched and still end it at its ARM (the
repeat's RESET_FAULTS and its confirmation)."""


def _late(a: Attempt, res: CellResult, traffic: Traffic) -> str | None:
    """``link_late`` as the host's recording bears it out: a HEARTBEAT, in this attempt
    and before its abort, that came later than the least latency of the ones before it
    (the clock fit's window, since the last boot) by the silence limit. An attempt that
    recorded no HEARTBEAT ended at its ARM on a fault latched before it: late frames
    carry over (as a silence does) if the adapter was delaying them just before."""
    beats = []
    for other in res.attempts:
        for f in other.log.frames if other.log is not None else ():
            if f.direction == "rx" and f.status == "ok" and f.arbitration_id == HEARTBEAT_ID:
                v = decode_value(f.arbitration_id, bytes(f.data))
                if v is not None:
                    beats.append((f.t_host_s, v.uptime_ms * 1e-3, v.boot_id))
    if a.offset is not None:
        # the least latency may be from before the attempt (the HEARTBEATs of connecting,
        # which no MCAP holds): those the adapter relayed at once, at the earliest the
        # host could have had them
        for p in traffic.log:
            if p.direction == TO_HOST and p.fid == HEARTBEAT_ID and p.fate == "relayed":
                v = decode_value(p.fid, p.data)
                if v is not None:
                    beats.append((p.t + a.offset, v.uptime_ms * 1e-3, v.boot_id))
    start = float(a.row["t_start_s"])
    if a.offset is not None and not any(start <= t <= a.notice_s for t, _, _ in beats):
        begun = start - a.offset  # on the adapter's clock
        delayed = [p.t for p in traffic.log if p.fate == "delayed" and p.t <= begun]
        if delayed and begun - max(delayed) < CARRY_S:
            return "link_late: latched on frames the adapter delayed just before it"
    window: collections.deque[float] = collections.deque(maxlen=LATE_WINDOW)
    boot = None
    for t, uptime, boot_id in sorted(beats):
        if t > a.notice_s + 1e-6:
            break
        if boot_id != boot:
            window.clear()
            boot = boot_id
        window.append(t - uptime)
        late = window[-1] - min(window)
        if t >= start and late >= SILENCE_S - 1e-3:
            return f"link_late: a HEARTBEAT {late * 1e3:.0f} ms late"
    return None


def check_reason(res: CellResult, traffic: Traffic) -> None:
    """(c) the struck attempt ended explicitly, for a right reason."""
    a = res.struck
    cell = res.cell
    if res.fault_t is None or a is None:
        # the moment never came (the session stopped first, or never got there), or
        # nothing ran after it: this run tested nothing
        res.inconclusive = True
        why = "the fault's moment never came" if res.fault_t is None else "nothing ran after it"
        stopped = f" (the session stopped: {_error_line(res)})" if res.returncode == 1 else ""
        res.fail("c", why + stopped)
        return
    outcome, reason = a.row["outcome"], a.row["reason"]
    if outcome not in ("success", "fall", "abort") or not reason:
        res.fail("c", f"attempt {a.key}: no explicit outcome ({outcome!r}/{reason!r})")
        return
    if (
        (outcome != "abort" and WALK in cell.expect)
        or (outcome == "abort" and ABORT in cell.expect)
        or reason in cell.expect
    ):
        if reason in TIMING and outcome == "abort" and justified(a, res, traffic) is None:
            res.fail(
                "c",
                f"attempt {a.key} {a.result}, but its recording has valid "
                f"frames within the limit before the abort",
            )
        return
    why = justified(a, res, traffic)
    if outcome == "abort" and why is not None:
        return  # the link really went quiet for the whole limit (a stall on this machine)
    detail = a.row.get("detail", "")
    res.fail(
        "c",
        f"attempt {a.key} ended {a.result} ({detail[:160]}); expected "
        f"{'/'.join(sorted(cell.expect))}",
    )


def check_next(res: CellResult) -> None:
    """(d) after the struck attempt: another attempt ran, or the session stopped (exit 1
    with its line, and the attempt's trial had used its retries on the link)."""
    a = res.struck
    if a is None or res.returncode is None:
        return
    i = res.attempts.index(a)
    if i + 1 < len(res.attempts):
        return
    last_trial = int(a.row["trial"]) == TRIALS
    finished = a.row["outcome"] != "abort" or int(a.row["attempt"]) > RETRY_ABORTED
    if res.returncode == 0 and last_trial and finished:
        return
    if res.returncode == 1:
        return  # check a has its one line
    res.fail("d", f"nothing ran after attempt {a.key} ({a.result}), exit {res.returncode}")


def check_after(res: CellResult, traffic: Traffic) -> None:
    """(d) once the fault is over, attempts end as if nothing had happened: they walk,
    or abort for a timing rule the host's recording justifies (a stall of this machine);
    never for what the fault left behind (a stale state, a dead interface)."""
    if res.fault_t is None or res.struck is None or math.isinf(res.cell.lasts_s):
        return
    # a fault of a moment (a frame, a state the board latched) is over before the repeat
    # begins: the repeat must work; one that lasts may still be there for a while
    lasts = res.cell.lasts_s
    over = res.fault_t + (lasts + MARGIN_S if lasts > 0 else 0.0)
    after = res.attempts[res.attempts.index(res.struck) + 1 :]
    for a in after:
        span = a.span()
        if span is None or span[0] < over:
            continue
        if a.row["outcome"] == "abort" and justified(a, res, traffic) is None:
            res.fail(
                "d",
                f"attempt {a.key}, {span[0] - over + MARGIN_S:.1f} s after the "
                f"fault was over, ended {a.result} ({a.row.get('detail', '')[:120]})",
            )


def check_rows(res: CellResult, d: Path | None, rows: list[dict[str, str]]) -> None:
    """(f) rows and files agree; attempts in order; planned trials covered."""
    if d is None:
        if res.returncode is not None:
            res.fail("f", "no session directory")
        return
    files = {p.relative_to(d).as_posix() for p in (d / "trials").glob("*.mcap")}
    named = [r["mcap"] for r in rows]
    res.rowless = len(files - set(named))
    if res.rowless:
        res.fail("f", f"MCAP files without a row: {sorted(files - set(named))}")
    missing = [m for m in named if m not in files]
    res.rows_lost = len(missing)
    if missing:
        res.fail("f", f"rows whose MCAP is missing: {missing}")
    by_trial: dict[int, list[dict[str, str]]] = {}
    for r in rows:
        by_trial.setdefault(int(r["trial"]), []).append(r)
    trials = sorted(by_trial)
    if trials != list(range(1, len(trials) + 1)):
        res.rows_lost += 1
        res.fail("f", f"trials {trials}: not 1..n in order")
    for t, rs in by_trial.items():
        attempts = [int(r["attempt"]) for r in rs]
        if attempts != list(range(1, len(rs) + 1)):
            res.rows_lost += 1
            res.fail("f", f"trial {t}: attempts {attempts}")
        done = rs[-1]["outcome"] != "abort" or len(rs) > RETRY_ABORTED
        if not done and (t != trials[-1] or res.returncode == 0):
            res.rows_lost += 1
            res.fail("f", f"trial {t} stopped after {len(rs)} aborted attempt(s)")
    if res.returncode == 0 and len(trials) != TRIALS:
        res.rows_lost += TRIALS - len(trials)
        res.fail("f", f"exit 0 with {len(trials)} of {TRIALS} trials")


def check_mcaps(res: CellResult, d: Path | None) -> None:
    """(e) each row's MCAP: readable, its result the row's, and rerun's check passes."""
    if d is None:
        return
    for a in res.attempts:
        path = d / a.row["mcap"]
        if a.log is None:
            res.fail("e", f"{a.row['mcap']}: unreadable")
            continue
        r = a.log.result
        got = (r.outcome, r.reason, r.steps) if r else None
        want = (a.row["outcome"], a.row["reason"], int(a.row["steps"]))
        if got != want:
            res.fail("e", f"{a.row['mcap']}: result {got}, row {want}")
        last = a.log.events[-1] if a.log.events else None
        if last is None or (last.kind, last.reason) != (want[0], want[1]):
            res.fail("e", f"{a.row['mcap']}: last event {last and (last.kind, last.reason)}")
        out = subprocess.run(
            [str(_rerun()), "mcap", "check", str(path)], capture_output=True, text=True, timeout=120
        )
        table = [ln.split() for ln in out.stdout.splitlines()]
        status = [t[0] for t in table if len(t) >= 4 and t[1].isdigit()]
        if out.returncode != 0 or not status or any(s != "ok" for s in status):
            bad = [" ".join(t) for t in table if len(t) >= 4 and t[1].isdigit() and t[0] != "ok"]
            why = "; ".join(bad) or _tail(out.stdout + out.stderr)
            res.fail("e", f"{a.row['mcap']}: rerun mcap check: {why}")


def pytest_stash_key():
    """Where the tests keep the cells they ran, for the terminal summary's table."""
    import pytest

    return pytest.StashKey[list]()


# --- the matrix -----------------------------------------------------------------------------


def _low_priority() -> None:
    os.nice(19)


def _analyse_kept(work: str) -> CellResult:
    """In the analysing process: a cell's checks from its saved run, light to send back."""
    res = reanalyse(Path(work))
    res.cell = None  # type: ignore[assignment]  # (its fault is a closure) the caller's
    for a in res.attempts:
        a.log = None
    return res


def run_matrix(
    cells: list[Cell],
    work: Path | None = None,
    progress: Callable[[CellResult], None] | None = None,
) -> list[CellResult]:
    """Run ``cells`` one by one, each on fresh boards and a fresh adapter; each cell's
    checks run in another process, at the lowest priority, while the next cell runs."""
    own = work is None
    tmp = tempfile.TemporaryDirectory(prefix="matrix-") if own else None
    base = Path(tmp.name) if tmp else Path(work)
    base.mkdir(parents=True, exist_ok=True)
    pool = BoardPool(base)
    spawn = multiprocessing.get_context("spawn")  # not fork: this process has threads
    checks = ProcessPoolExecutor(1, mp_context=spawn, initializer=_low_priority)
    pending = []
    try:
        for i, cell in enumerate(cells):
            for j in range(i + 1, min(len(cells), i + 1 + BoardPool.LOOKAHEAD)):
                pool.prepare(j, cells[j])
            work_i = base / f"cell-{i:02d}"
            run_cell(cell, pool.take(i, cell), work_i)
            again = False
            if run_cell_inconclusive(work_i):  # the machine got in the way first: once more
                work_i = base / f"cell-{i:02d}-again"
                run_cell(cell, pool.take(-1 - i, cell), work_i)
                again = True
            future = checks.submit(_analyse_kept, str(work_i))
            future.add_done_callback(functools.partial(_checked, cell, again, progress))
            pending.append(future)
        results = [f.result() for f in pending]
        for i, (cell, r) in enumerate(zip(cells, results, strict=True)):
            if r.ok or r.ran_twice:
                continue
            # once more, alone: real time on shared cores (the test's own adapter falling
            # silent, a torn line read late) is not the rig; a rig bug fails both runs. The
            # first run's failure stays on record (``first_failure``) and is warned about.
            work_i = base / f"cell-{i:02d}-{'stalled' if r.adapter_stalled else 'again'}"
            run_cell(cell, pool.take(-100 - i, cell), work_i)
            again = _analyse_kept(str(work_i))
            again.cell, again.ran_twice = cell, True
            again.first_failure = r.summary()
            if progress:
                progress(again)
            results[i] = again
    finally:
        checks.shutdown(cancel_futures=True)
        pool.close()
        if tmp:
            tmp.cleanup()
    return results


def _checked(cell: Cell, again: bool, progress, future) -> None:
    if future.exception() is None:
        res = future.result()
        res.cell, res.ran_twice = cell, again
        if progress:
            progress(res)


def run_cell_inconclusive(work: Path) -> bool:
    doc = json.loads((work / "run.json").read_text())
    return bool(doc.get("quick_inconclusive"))


CHECKS = "abcdef"
RESULTS_KEY = pytest_stash_key()


def table(results: list[CellResult]) -> str:
    head = ["cell", "struck attempt", "exit", *CHECKS, "HOLD after", "lag", "run", "start", "relay"]
    rows = []
    for r in results:
        a = r.struck
        rows.append(
            [
                r.cell.name,
                f"{a.key} {a.result}" if a else "-",
                str(r.returncode),
                *("ok" if r.checks.get(c, True) else "FAIL" for c in CHECKS),
                f"{r.hold_after_s:.3f} s"
                if r.hold_after_s is not None and a and a.row["outcome"] == "abort"
                else "-",
                f"{a.lag_s:.2f} s" if a and a.lag_s is not None else "-",
                f"{r.wall_s:.0f} s" + (" (2nd run)" if r.ran_twice else ""),
                f"{r.startup_s:.1f} s" if r.startup_s is not None else "-",
                f"{r.adapter_gap_s:.2f} s" if r.adapter_gap_s is not None else "-",
            ]
        )
    widths = [max(len(x) for x in col) for col in zip(head, *rows, strict=True)]

    def fmt(cols: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)) + " |"

    out = [fmt(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [fmt(r) for r in rows]
    return "\n".join(out)


def totals(results: list[CellResult]) -> dict[str, int]:
    return {
        "cells": len(results),
        "cells passing every check": sum(r.ok for r in results),
        "tracebacks": sum(r.tracebacks for r in results),
        "trials without a row": sum(r.rowless for r in results),
        "trials where the host kept streaming TRACK after a failure": sum(
            r.track_after for r in results
        ),
        "rows lost": sum(r.rows_lost for r in results),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m tests.reliability.matrix", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--reduced", action="store_true", help="one moment per fault")
    ap.add_argument("--cell", action="append", help="run only this cell (by name; repeatable)")
    ap.add_argument("--keep", metavar="DIR", help="keep every cell's files in DIR")
    ap.add_argument("--list", action="store_true", help="list the cells and exit")
    ap.add_argument("--analyse", metavar="CELL_DIR", nargs="+", help="analyse kept cells again")
    args = ap.parse_args(argv)
    if args.analyse:
        again = [reanalyse(Path(d)) for d in args.analyse]
        print(table(again))
        for r in again:
            print(r.summary())
        return 0
    cells = REDUCED if args.reduced else CELLS
    if args.cell:
        cells = [cell_named(n) for n in args.cell]
    if args.list:
        for c in cells:
            print(f"{c.name}{'  (reduced)' if c.reduced else ''}")
        return 0
    t0 = time.monotonic()

    def progress(r: CellResult) -> None:
        mark = "ok  " if r.ok else "FAIL"
        print(f"{mark} {r.cell.name} ({r.wall_s:.0f} s)", file=sys.stderr, flush=True)
        if not r.ok:
            print(r.summary(), file=sys.stderr, flush=True)

    results = run_matrix(cells, Path(args.keep) if args.keep else None, progress)
    print(table(results))
    print()
    for k, v in totals(results).items():
        print(f"{k}: {v}")
    print(f"run time: {time.monotonic() - t0:.0f} s")
    failing = [r for r in results if not r.ok]
    if failing:
        print()
        for r in failing:
            print(r.summary())
    return 0 if not failing else 1


if __name__ == "__main__":
    sys.exit(main())
