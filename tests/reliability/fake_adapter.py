"""A fake USB-CAN adapter between the host and the virtual board, that misbehaves on cue.

The host (python-can's real ``slcan`` interface, as ``rig run --backend slcan`` uses it)
opens ``FakeAdapter.path``, a pseudo-terminal whose other end the adapter holds, and
talks LAWICEL slcan to it exactly as to a CANable or a LAWICEL CANUSB: every command
line ends in ``\\r`` and is answered ``\\r`` (OK) or ``\\a`` (error); ``V``/``v``/``N``/``F``
answer with their value; ``S0``..``S9`` set the bitrate (refused while open), ``O``/``L``
open the channel, ``C`` closes it; frames flow only while the channel is open at the
bus's 1 Mbit/s (``S8``). Behind it, the adapter opens the virtual board's
``/dev/pts/N`` as a host would (``C``, ``S8``, ``O``) and relays frames both ways: what
the host writes goes onto the "bus" (to the board), what the board sends is received
from the bus and written to the host. Both directions are bounded like a real adapter's
buffers: a frame that does not fit is lost (``overflow``; ``F`` then reports the
overrun bit), never queued for ever.

On command from the test (every public method is thread-safe), at any moment:

- per direction (``to_board``, ``to_host``, ``both``), per id or for all frames, for a
  number of frames or a time: ``drop``, ``corrupt`` (a flipped payload bit: a bad CRC),
  ``delay`` (order kept), ``reorder`` (consecutive frames of one id swapped),
  ``duplicate``; ``silence`` (stop relaying board->host);
- ``flood`` (thousands of frames/s: random ids, the board's ids with random payloads,
  or valid-looking board frames with a correct CRC and random counters);
- ``inject_line`` (garbage, partial lines: raw bytes to either side), ``inject_frame``
  (any frame, to the host, the board or the whole bus), and ``forge_ctrl``/``forge_estop``:
  another host on the bus sending HOST_CTRL (valid CRC, the host's session id and the
  next counter after the host's own, built with ``drivers.codec``) or HOST_ESTOP;
- ``stall_board`` (SIGSTOP the board process for N s, then SIGCONT), ``disconnect``
  (close the pty master: the host's next read or write fails with an I/O error),
  ``swap_board`` (another board process behind the adapter: the host sees a reboot);
- ``FakeAdapter(None)`` is an adapter with no board behind it: it answers the host's
  setup commands and nothing ever comes from the bus.

``second_host`` starts another program on the same port (``SecondHost``): it sends
python-can's setup (``C``, ``S8``, ``O``) and its own HOST_CMD stream, and reads the
port too, so it takes bytes meant for the host, as a forgotten logger or a second
``rig run`` on the same adapter would.

Everything that passes is logged (``log``: ``Passage`` records with monotonic
timestamps, the frames as received and what became of them), and moments in the
traffic are events a test can wait on or attach actions to (``Moment``): the host's
first ARM, its first TRACK command, the k-th HEEL_STRIKE, a delay after any of them.
An action attached to a frame moment runs before that frame is relayed, so it can act
on it (drop the ARM, go silent just before a heel strike passes).
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import heapq
import itertools
import os
import pickle
import random
import select
import signal
import termios
import threading
import time
import tty
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from drivers.codec import (
    BoardState,
    Command,
    Decoded,
    EstopReason,
    FrameDecoder,
    HostCmd,
    HostCtrl,
    HostEstop,
    LegAngles,
    Mode,
    default_codec,
)

TO_BOARD = "to_board"
TO_HOST = "to_host"
BOTH = "both"
DIRECTIONS = (TO_BOARD, TO_HOST)

OK = b"\r"
ERROR = b"\a"
MAX_LINE = 64
BITRATES = {
    f"S{i}": r
    for i, r in enumerate(
        (10_000, 20_000, 50_000, 100_000, 125_000, 250_000, 500_000, 750_000, 1_000_000, 83_300)
    )
}
BUS_BITRATE = 1_000_000
BACKLOG_BYTES = 4096
"""Bytes the adapter buffers toward each side (a USB adapter's FIFO); beyond: lost."""
IDLE_POLL_S = 0.05
RELAY_NICE = -10
"""The relay thread's nice value (needs CAP_SYS_NICE; otherwise it keeps the default)."""

HOST_CTRL_ID = 0x020
HOST_ESTOP_ID = 0x010
HEARTBEAT_ID = 0x030
HOST_CMD_ID = 0x140
HEEL_STRIKE_ID = 0x150
BOARD_STATE_ID = 0x160
LEG_ANGLES_ID = 0x170
BOARD_IDS = (HEARTBEAT_ID, HEEL_STRIKE_ID, BOARD_STATE_ID, LEG_ANGLES_ID)
ALL_IDS = None

SECOND_HOST_MARK_M = 0.31234
"""The second host's HOST_CMD setpoints: no real host streams this (IDLE at 0.31234 m)."""


# --- what passed -------------------------------------------------------------------------


@dataclass(frozen=True)
class Passage:
    """One thing that reached the adapter (or that the test injected), and its fate."""

    t: float
    """time.monotonic() when the adapter handled it (the host's RealClock)."""
    seq: int
    direction: str
    """``to_board`` (from the host) or ``to_host`` (from the board or the bus)."""
    source: str
    """``host``, ``board``, ``test`` (injected, flood, forged)."""
    fid: int | None
    """The frame's id; None for a line that is not a frame."""
    data: bytes
    """The payload as received (for a non-frame line: the raw line)."""
    fate: str
    """``relayed``, ``dropped``, ``corrupted``, ``delayed``, ``reordered``,
    ``duplicated``, ``injected``, ``overflow``, ``closed`` (the channel was not open),
    ``garbage`` (not a frame), ``gone`` (the other side is disconnected)."""
    extended: bool = False


@dataclass
class Rule:
    """A fault applied to the frames passing one way (or both)."""

    action: str
    direction: str
    ids: frozenset[int] | None = None
    count: int | None = None
    """Frames left to affect (None: no limit)."""
    until: float | None = None
    """Monotonic deadline (None: none)."""
    delay_s: float = 0.0
    ramp_s: float = 0.0
    """A delay grows from 0 to ``delay_s`` over this long (0: at once)."""
    start: float = 0.0
    hits: int = 0

    def delay_now(self, now: float) -> float:
        if self.ramp_s <= 0:
            return self.delay_s
        return self.delay_s * min(1.0, (now - self.start) / self.ramp_s)

    def live(self, now: float) -> bool:
        return (self.count is None or self.count > 0) and (self.until is None or now < self.until)

    def matches(self, direction: str, fid: int, now: float) -> bool:
        return (
            self.live(now)
            and self.direction in (direction, BOTH)
            and (self.ids is None or fid in self.ids)
        )

    def hit(self) -> None:
        self.hits += 1
        if self.count is not None:
            self.count -= 1


@dataclass
class Moment:
    """An instant in the traffic; ``event`` is set when it comes, ``t`` is its time."""

    name: str
    event: threading.Event = field(default_factory=threading.Event)
    t: float | None = None
    actions: list[Callable[[], None]] = field(default_factory=list)

    def wait(self, timeout_s: float) -> bool:
        return self.event.wait(timeout_s)

    @property
    def fired(self) -> bool:
        return self.event.is_set()


@dataclass
class _FrameMoment:
    moment: Moment
    direction: str
    fid: int | None
    predicate: Callable[[object], bool]
    nth: int = 1
    seen: int = 0


def _open_raw(path: str) -> int:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    with contextlib.suppress(termios.error):
        tty.setraw(fd, termios.TCSANOW)
    return fd


def _frame_line(fid: int, data: bytes, extended: bool = False) -> bytes:
    head = f"T{fid:08X}" if extended else f"t{fid:03X}"
    return f"{head}{len(data):d}{data.hex().upper()}\r".encode()


def _parse_frame(line: bytes) -> tuple[int, bytes, bool] | None:
    """``tIIILDD..`` / ``TIIIIIIIILDD..`` (as bytes, without the ``\\r``) -> (id, data,
    extended), or None for anything else."""
    try:
        s = line.decode("ascii")
    except UnicodeDecodeError:
        return None
    if not s or s[0] not in "tT":
        return None
    n = 8 if s[0] == "T" else 3
    head, dlc_s, body = s[1 : 1 + n], s[1 + n : 2 + n], s[2 + n :]
    try:
        fid, dlc = int(head, 16), int(dlc_s)
        data = bytes.fromhex(body)
    except ValueError:
        return None
    if len(head) != n or dlc > 8 or len(data) != dlc or len(body) != 2 * dlc:
        return None
    return fid, data, s[0] == "T"


class _Side:
    """One pseudo-terminal end the adapter reads and writes (non-blocking, bounded)."""

    def __init__(self, fd: int | None, backlog: int = BACKLOG_BYTES) -> None:
        self.fd = fd
        self.inbuf = bytearray()
        self.out = bytearray()
        self.backlog = backlog
        self.overflows = 0

    def fits(self, n: int) -> bool:
        return len(self.out) + n <= self.backlog

    def read(self) -> bytes | None:
        """What arrived (b"" if nothing); None when the other end is gone."""
        if self.fd is None:
            return None
        try:
            return os.read(self.fd, 65536)
        except BlockingIOError:
            return b""
        except OSError as e:
            if e.errno in (errno.EIO, errno.EBADF):
                return None
            raise

    def flush(self) -> None:
        while self.out and self.fd is not None:
            try:
                n = os.write(self.fd, bytes(self.out))
            except BlockingIOError:
                return
            except OSError as e:
                if e.errno in (errno.EIO, errno.EBADF):
                    self.out.clear()
                    return
                raise
            del self.out[:n]

    def close(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = None
        self.out.clear()


class Traffic:
    """What passed an adapter, in order (``log``: Passage records), with queries; it can
    be saved and loaded to look at a run again."""

    def __init__(self, log: list[Passage] | None = None) -> None:
        self.log: list[Passage] = log if log is not None else []

    def passages(
        self,
        direction: str | None = None,
        fid: int | None = None,
        source: str | None = None,
        since: float | None = None,
    ) -> list[Passage]:
        log = list(self.log)  # a copy: the relay thread may be appending
        return [
            p
            for p in log
            if (direction is None or p.direction == direction)
            and (fid is None or p.fid == fid)
            and (source is None or p.source == source)
            and (since is None or p.t >= since)
        ]

    def first(
        self,
        direction: str,
        fid: int,
        since: float | None = None,
        where: Callable[[object], bool] | None = None,
    ) -> Passage | None:
        """The first frame of ``fid`` passing ``direction`` after ``since`` whose decoded
        value satisfies ``where`` (e.g. the first HOST_CMD with mode HOLD)."""
        for p in self.passages(direction, fid, since=since):
            if where is None or where(decode_value(p.fid, p.data, p.extended)):
                return p
        return None

    def host_commands(self) -> list[tuple[Passage, HostCmd]]:
        """Every HOST_CMD the host (not a second host) wrote, decoded, in order."""
        out = []
        for p in self.passages(TO_BOARD, HOST_CMD_ID, source="host"):
            v = decode_value(p.fid, p.data)
            if isinstance(v, HostCmd) and not is_second_host(v):
                out.append((p, v))
        return out

    def save(self, path) -> None:
        with open(path, "wb") as f:
            pickle.dump([dataclasses.astuple(p) for p in self.log], f)

    @classmethod
    def load(cls, path) -> Traffic:
        with open(path, "rb") as f:
            return cls([Passage(*t) for t in pickle.load(f)])


def decode_value(fid: int, data: bytes, extended: bool = False):
    """A frame's content (``drivers.codec`` dataclass) without counter checks; None when
    it is not a walker frame, or its CRC or length is wrong."""
    dec = FrameDecoder(default_codec())
    r = dec.decode(fid, data, extended)
    return r.value if isinstance(r, Decoded) else None


class FakeAdapter:
    """See the module docstring. ``board_path`` None: an adapter with no board behind it."""

    def __init__(
        self,
        board_path: str | None = None,
        *,
        board_pid: int | None = None,
        ack_frames: bool = False,
        serial_number: str = "FA01",
        seed: int = 0,
    ) -> None:
        self.codec = default_codec()
        self.ack_frames = ack_frames
        self.serial_number = serial_number
        self.rng = random.Random(seed)
        self._lock = threading.RLock()
        master, slave = os.openpty()
        tty.setraw(slave, termios.TCSANOW)
        self.path: str = os.ttyname(slave)
        # the adapter keeps a slave open (and never reads it), so that the master does not
        # fail while no host has the port open; closing the master is the disconnect
        self._slave_keep = slave
        os.set_blocking(master, False)
        self._host = _Side(master)
        self._board = _Side(_open_raw(board_path) if board_path else None)
        self.board_path = board_path
        self.board_pid = board_pid
        self.host_open = False
        self.host_listen_only = False
        self.host_bitrate: int | None = None
        self.host_connected = True
        self.host_opened_t: float | None = None
        """When the host first opened the channel (its program had started)."""
        self.overrun = False
        self.traffic = Traffic()
        """Everything that passed, in order (``log``), with queries."""
        self._seq = itertools.count()
        self._rules: list[Rule] = []
        self._held: dict[tuple[str, int], tuple[bytes, bool]] = {}
        self._timers: list[tuple[float, int, Callable[[], None]]] = []
        self._frame_moments: list[_FrameMoment] = []
        self._stalled: set[int] = set()
        self._delay_tail: dict[str, float] = {}
        self.host_session_id: int | None = None
        self.host_ctrl_counter: int | None = None
        self.board_errors = 0
        """``\\a`` answers from the board (a line it did not take)."""
        self.second_hosts: list[SecondHost] = []
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-adapter", daemon=True)
        self.error: BaseException | None = None
        """An exception that ended the relay thread (a bug in this tool)."""
        self.worst_gap: tuple[float, float] = (0.0, 0.0)
        """The relay's longest turn (s) and when it began: how well it kept up itself (a
        turn waits at most IDLE_POLL_S for something to do)."""
        if self._board.fd is not None:
            self._board.out += b"C\rS8\rO\r"  # as python-can opens an adapter
        # moments every test can use
        self.first_arm = self.moment_on_frame(
            "first ARM",
            TO_BOARD,
            HOST_CTRL_ID,
            lambda v: isinstance(v, HostCtrl) and v.command == Command.ARM,
        )
        self.first_track = self.moment_on_frame(
            "first TRACK",
            TO_BOARD,
            HOST_CMD_ID,
            lambda v: isinstance(v, HostCmd) and v.mode == Mode.TRACK,
        )

    # --- lifecycle -------------------------------------------------------------------

    def start(self) -> FakeAdapter:
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop relaying, resume a stalled board, close every file descriptor."""
        for h in self.second_hosts:
            h.stop()
        self._stop.set()
        self._wake()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        with self._lock:
            for pid in list(self._stalled):
                self._cont(pid)
            self._host.close()
            self._board.close()
            for fd in (self._slave_keep, self._wake_r, self._wake_w):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._slave_keep = -1

    def __enter__(self) -> FakeAdapter:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # --- faults (thread-safe) -----------------------------------------------------------

    def _rule(
        self,
        action: str,
        direction: str,
        ids: Iterable[int] | None,
        count: int | None,
        duration_s: float | None,
        delay_s: float = 0.0,
    ) -> Rule:
        if direction not in (TO_BOARD, TO_HOST, BOTH):
            raise ValueError(f"direction {direction!r}: use to_board, to_host or both")
        with self._lock:
            until = None if duration_s is None else time.monotonic() + duration_s
            r = Rule(
                action, direction, None if ids is None else frozenset(ids), count, until, delay_s
            )
            self._rules.append(r)
        self._wake()
        return r

    def drop(
        self,
        direction: str = BOTH,
        ids: Iterable[int] | None = None,
        count: int | None = None,
        duration_s: float | None = None,
    ) -> Rule:
        """Lose frames: the next ``count`` (each way), or for ``duration_s``, or until cleared."""
        return self._rule("drop", direction, ids, count, duration_s)

    def corrupt(
        self,
        direction: str = BOTH,
        ids: Iterable[int] | None = None,
        count: int | None = None,
        duration_s: float | None = None,
    ) -> Rule:
        """Flip one payload bit (never the CRC byte itself): the receiver sees a bad CRC."""
        return self._rule("corrupt", direction, ids, count, duration_s)

    def delay(
        self,
        seconds: float,
        direction: str = BOTH,
        ids: Iterable[int] | None = None,
        count: int | None = None,
        duration_s: float | None = None,
        ramp_s: float = 0.0,
    ) -> Rule:
        """Deliver frames ``seconds`` late, in their order; with ``ramp_s``, the delay
        grows to ``seconds`` over that long, so that the stream never pauses (a link, or
        a host, falling behind: every frame arrives, ever later)."""
        rule = self._rule("delay", direction, ids, count, duration_s, seconds)
        with self._lock:
            rule.ramp_s, rule.start = ramp_s, time.monotonic()
        return rule

    def reorder(
        self,
        direction: str = BOTH,
        ids: Iterable[int] | None = None,
        count: int | None = None,
        duration_s: float | None = None,
    ) -> Rule:
        """Swap consecutive frames of the same id (the later one overtakes)."""
        return self._rule("reorder", direction, ids, count, duration_s)

    def duplicate(
        self,
        direction: str = BOTH,
        ids: Iterable[int] | None = None,
        count: int | None = None,
        duration_s: float | None = None,
    ) -> Rule:
        """Deliver frames twice."""
        return self._rule("duplicate", direction, ids, count, duration_s)

    def silence(self, duration_s: float | None = None) -> Rule:
        """Stop relaying board->host (for ``duration_s``, or until cleared)."""
        return self.drop(TO_HOST, duration_s=duration_s)

    def clear(self, rule: Rule | None = None) -> None:
        """End one rule (or all of them)."""
        with self._lock:
            if rule is None:
                self._rules.clear()
            elif rule in self._rules:
                self._rules.remove(rule)

    def flood(
        self, rate_hz: float, duration_s: float, kind: str = "random", to: str = "bus"
    ) -> None:
        """Frames at ``rate_hz`` for ``duration_s``: ``random`` ids and payloads, the
        ``board``'s ids with random payloads (bad CRCs), or ``valid``-looking board state
        frames (correct CRC, random counters). ``to``: host, board or bus (both)."""
        if kind not in ("random", "board", "valid"):
            raise ValueError(f"flood kind {kind!r}: use random, board or valid")
        step = 0.002
        with self._lock:
            start = time.monotonic()
            end = start + duration_s
            sent = [0]

            def tick() -> None:  # as many as are due by now: a late tick catches up
                due = int(rate_hz * (min(time.monotonic(), end) - start))
                for _ in range(due - sent[0]):
                    fid, data = self._flood_frame(kind)
                    self._inject(fid, data, to, "flood")
                sent[0] = max(sent[0], due)
                if time.monotonic() < end:
                    self._after(step, tick)

            self._after(0.0, tick)
        self._wake()

    def _flood_frame(self, kind: str) -> tuple[int, bytes]:
        r = self.rng
        if kind == "random":
            return r.randrange(0x800), r.randbytes(r.randrange(9))
        fid = r.choice((BOARD_STATE_ID, LEG_ANGLES_ID) if kind == "valid" else BOARD_IDS)
        if kind == "board":
            length = self.codec.database.get_message_by_frame_id(fid).length
            return fid, r.randbytes(length)
        if fid == BOARD_STATE_ID:
            frame = BoardState(
                r.uniform(0.3, 0.42),
                r.uniform(0.3, 0.42),
                r.uniform(-1, 1),
                r.uniform(-400, 400),
                r.uniform(-400, 400),
            )
        else:
            frame = LegAngles(
                r.uniform(-0.5, 0.5), r.uniform(-0.5, 0.5), r.uniform(-3, 3), r.uniform(-3, 3)
            )
        return self.codec.encode(frame, r.randrange(16))

    def inject_line(self, raw: bytes, to: str = "host") -> None:
        """Raw bytes (garbage, a partial line, a frame line) written as they are."""
        with self._lock:
            side = self._host if to == "host" else self._board
            direction = TO_HOST if to == "host" else TO_BOARD
            self._log(direction, "test", None, raw, "injected")
            side.out += raw
        self._wake()

    def inject_frame(self, fid: int, data: bytes, to: str = "bus") -> None:
        """A frame from another node: to the ``host``, the ``board`` or the ``bus`` (both)."""
        with self._lock:
            self._inject(fid, data, to, "test")
        self._wake()

    def forge_ctrl(
        self, command: Command, session_id: int | None = None, counter: int | None = None
    ) -> tuple[int, bytes]:
        """HOST_CTRL from another host on the bus: valid CRC, the host's session id and the
        counter after the host's last HOST_CTRL (unless given), to the board and the host."""
        with self._lock:
            sid = session_id if session_id is not None else (self.host_session_id or 0)
            if counter is None:
                last = self.host_ctrl_counter
                counter = 0 if last is None else (last + 1) % 16
            fid, data = self.codec.encode(HostCtrl(command, sid), counter)
            self._inject(fid, data, "bus", "test")
        self._wake()
        return fid, data

    def forge_estop(self, reason: EstopReason = EstopReason.HOST_FAULT) -> tuple[int, bytes]:
        """HOST_ESTOP from another node (no CRC on purpose: any reception latches)."""
        fid, data = self.codec.encode(HostEstop(reason))
        self.inject_frame(fid, data, "bus")
        return fid, data

    def stall_board(self, seconds: float) -> None:
        """SIGSTOP the board process, SIGCONT it ``seconds`` later."""
        pid = self.board_pid
        if pid is None:
            raise ValueError("stall_board needs the board's pid")
        with self._lock:
            os.kill(pid, signal.SIGSTOP)
            self._stalled.add(pid)
            self._after(seconds, lambda: self._cont(pid))
        self._wake()

    def _cont(self, pid: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGCONT)
        self._stalled.discard(pid)

    def disconnect(self) -> None:
        """Close the host's pty master (an unplugged adapter): the host's I/O fails."""
        with self._lock:
            self._host.close()
            self.host_connected = False
            with contextlib.suppress(OSError):
                os.close(self._slave_keep)
            self._slave_keep = -1
        self._wake()

    def swap_board(self, board_path: str, board_pid: int | None = None) -> None:
        """Another board behind the adapter from now on (the old one is let go): to the
        host, the board reset (a new boot id, its counters and state from the start)."""
        with self._lock:
            self._board.close()
            self._board = _Side(_open_raw(board_path))
            self._board.out += b"C\rS8\rO\r"
            self.board_path, self.board_pid = board_path, board_pid
        self._wake()

    def second_host(self, duration_s: float, rate_hz: float = 500.0) -> SecondHost:
        """Another program opens the same port, sets it up and streams (see SecondHost)."""
        h = SecondHost(self.path, duration_s, rate_hz)
        self.second_hosts.append(h)
        h.start()
        return h

    # --- moments -------------------------------------------------------------------------

    def moment_on_frame(
        self,
        name: str,
        direction: str,
        fid: int | None,
        predicate: Callable[[object], bool] = lambda v: True,
        nth: int = 1,
    ) -> Moment:
        """The ``nth`` frame of id ``fid`` (None: any) passing ``direction`` whose decoded
        value (None when it is not a valid walker frame) satisfies ``predicate``; its
        actions run before that frame is relayed."""
        m = Moment(name)
        with self._lock:
            self._frame_moments.append(_FrameMoment(m, direction, fid, predicate, nth))
        return m

    def heel_strike(self, nth: int = 1) -> Moment:
        """The ``nth`` HEEL_STRIKE frame from the board after the host's first TRACK."""
        return self.moment_on_frame(
            f"HEEL_STRIKE {nth}",
            TO_HOST,
            HEEL_STRIKE_ID,
            lambda v: self.first_track.fired,
            nth,
        )

    def after(self, base: Moment, delay_s: float, name: str | None = None) -> Moment:
        """``delay_s`` after ``base``."""
        m = Moment(name or f"{delay_s:g} s after {base.name}")

        def arm_timer() -> None:
            self._after(delay_s, lambda: self._fire(m))

        self.at(base, arm_timer)
        return m

    def at(self, moment: Moment, action: Callable[[], None]) -> None:
        """Run ``action`` (in the relay thread) when ``moment`` comes (at once if it has)."""
        with self._lock:
            if moment.fired:
                self._after(0.0, action)
            else:
                moment.actions.append(action)
        self._wake()

    def _fire(self, m: Moment) -> None:
        if m.fired:
            return
        m.t = time.monotonic()
        m.event.set()
        for action in m.actions:
            action()

    # --- queries -------------------------------------------------------------------------

    @property
    def log(self) -> list[Passage]:
        return self.traffic.log

    def passages(self, *args, **kw) -> list[Passage]:
        return self.traffic.passages(*args, **kw)

    def first(self, *args, **kw) -> Passage | None:
        return self.traffic.first(*args, **kw)

    def host_commands(self) -> list[tuple[Passage, HostCmd]]:
        return self.traffic.host_commands()

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    # --- the relay -------------------------------------------------------------------------

    def _wake(self) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self._wake_w, b"x")

    def _after(self, delay_s: float, fn: Callable[[], None]) -> None:
        heapq.heappush(self._timers, (time.monotonic() + delay_s, next(self._seq), fn))

    def _log(
        self,
        direction: str,
        source: str,
        fid: int | None,
        data: bytes,
        fate: str,
        extended: bool = False,
    ) -> None:
        self.traffic.log.append(
            Passage(time.monotonic(), next(self._seq), direction, source, fid, data, fate, extended)
        )

    def _run(self) -> None:
        # a USB adapter is hardware: it does not stall with the machine's load. This
        # thread (only this one: Linux nice values are per thread) is raised above the
        # programs under test where the system allows it
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), RELAY_NICE)
        try:
            last = time.monotonic()
            while not self._stop.is_set():
                self._once()
                now = time.monotonic()
                if now - last > self.worst_gap[0]:
                    self.worst_gap = (now - last, last)
                last = now
        except BaseException as e:  # a bug in the tool: keep it for the test to report
            self.error = e

    def _once(self) -> None:
        with self._lock:
            now = time.monotonic()
            timeout = IDLE_POLL_S
            if self._timers:
                timeout = max(0.0, min(timeout, self._timers[0][0] - now))
            rfds = [self._wake_r] + [s.fd for s in (self._host, self._board) if s.fd is not None]
            wfds = [s.fd for s in (self._host, self._board) if s.fd is not None and s.out]
        try:
            r, _, _ = select.select(rfds, wfds, [], timeout)
        except (OSError, ValueError):  # an fd closed meanwhile (disconnect, swap)
            r = []
        with self._lock:
            if self._wake_r in r:
                with contextlib.suppress(BlockingIOError):
                    os.read(self._wake_r, 4096)
            for side, handle in ((self._host, self._host_line), (self._board, self._board_line)):
                if side.fd is not None and side.fd in r:
                    data = side.read()
                    if data is None:  # the other end went away
                        if side is self._board:
                            side.close()
                        continue
                    side.inbuf += data
                    self._lines(side, handle)
            now = time.monotonic()
            while self._timers and self._timers[0][0] <= now:
                _, _, fn = heapq.heappop(self._timers)
                fn()
            for side in (self._host, self._board):
                side.flush()

    @staticmethod
    def _lines(side: _Side, handle: Callable[[bytes], None]) -> None:
        buf = side.inbuf
        while True:
            ends = [i for i in (buf.find(b"\r"), buf.find(b"\n")) if i >= 0]
            if not ends:
                if len(buf) > MAX_LINE:
                    handle(bytes(buf))
                    buf.clear()
                return
            end = min(ends)
            line = bytes(buf[:end])
            del buf[: end + 1]
            handle(line)

    # --- the host's side: an slcan adapter -------------------------------------------------

    def _reply(self, data: bytes) -> None:
        if self._host.fd is not None:
            self._host.out += data

    def _host_line(self, line: bytes) -> None:
        if not line:
            return  # python-can sends an empty line for "no data bitrate": nothing to say
        if line[:1] in (b"t", b"T", b"r", b"R"):
            parsed = _parse_frame(line)
            if parsed is None:
                self._log(TO_BOARD, "host", None, line, "garbage")
                self._reply(ERROR)
                return
            fid, data, ext = parsed
            if not self.host_open or self.host_listen_only or self.host_bitrate != BUS_BITRATE:
                self._log(TO_BOARD, "host", fid, data, "closed", ext)
                self._reply(ERROR)
                return
            if self.ack_frames:
                self._reply(b"Z\r" if ext else b"z\r")
            self._learn(fid, data)
            self._frame(TO_BOARD, "host", fid, data, ext)
            return
        reply = self._command(line.decode("ascii", "replace"))
        if reply is None:
            self._log(TO_BOARD, "host", None, line, "garbage")
            self._reply(ERROR)
        else:
            self._reply(reply)

    def _command(self, line: str) -> bytes | None:
        if line in ("O", "L"):
            self.host_open, self.host_listen_only = True, line == "L"
            if self.host_opened_t is None:
                self.host_opened_t = time.monotonic()
            return OK
        if line == "C":
            self.host_open = False
            return OK
        if line in BITRATES:
            if self.host_open:
                return ERROR
            self.host_bitrate = BITRATES[line]
            return OK
        if line[:1] == "s" and len(line) == 5:
            self.host_bitrate = BUS_BITRATE
            return OK
        if line in ("Z0", "Z1", "Y2", "Y5") or line[:1] in ("M", "m", "X", "Q", "U"):
            return OK
        if line == "V":
            return b"V1122\r"
        if line == "v":
            return b"v1122\r"
        if line == "N":
            return f"N{self.serial_number}\r".encode()
        if line == "F":
            flags = 0x08 if self.overrun else 0
            self.overrun = False
            return f"F{flags:02X}\r".encode()
        return None

    def _learn(self, fid: int, data: bytes) -> None:
        """The host's session id and HOST_CTRL counter, for a forger to follow."""
        if fid == HOST_CTRL_ID:
            v = decode_value(fid, data)
            if isinstance(v, HostCtrl):
                self.host_session_id = v.session_id
                self.host_ctrl_counter = data[1] & 0x0F

    # --- the board's side: the bus ---------------------------------------------------------

    def _board_line(self, line: bytes) -> None:
        errors = line.count(ERROR)
        if errors:
            self.board_errors += errors
            line = line.replace(ERROR, b"")
        if not line:
            return  # an OK to one of our commands
        parsed = _parse_frame(line)
        if parsed is None:
            self._log(TO_HOST, "board", None, line, "garbage")
            return
        fid, data, ext = parsed
        self._frame(TO_HOST, "board", fid, data, ext)

    # --- one frame through the faults ------------------------------------------------------

    def _frame(self, direction: str, source: str, fid: int, data: bytes, ext: bool) -> None:
        for fm in self._frame_moments:
            if fm.direction != direction or fm.moment.fired or fm.fid not in (None, fid):
                continue
            if fm.predicate(decode_value(fid, data, ext)):
                fm.seen += 1
                if fm.seen >= fm.nth:
                    self._fire(fm.moment)
        if direction == TO_HOST and not self._host_receives():
            self._log(direction, source, fid, data, "closed", ext)
            return
        now = time.monotonic()
        deliveries = [(now, data)]
        fate = "relayed"
        for rule in self._rules:
            if not rule.matches(direction, fid, now):
                continue
            rule.hit()
            if rule.action == "drop":
                deliveries, fate = [], "dropped"
                break
            if rule.action == "corrupt" and len(data) > 1:
                b = bytearray(data)
                i = self.rng.randrange(1, len(b))
                b[i] ^= 1 << self.rng.randrange(8)
                deliveries = [(w, bytes(b)) for w, _ in deliveries]
                fate = "corrupted"
            elif rule.action == "delay":
                when = max(now + rule.delay_now(now), self._delay_tail.get(direction, 0.0))
                self._delay_tail[direction] = when
                deliveries = [(when, d) for _, d in deliveries]
                fate = "delayed"
            elif rule.action == "duplicate":
                deliveries = deliveries + deliveries
                fate = "duplicated"
            elif rule.action == "reorder":
                held = self._held.pop((direction, fid), None)
                if held is None:
                    self._held[direction, fid] = (deliveries[0][1], ext)
                    key = (direction, fid)
                    self._after(0.05, lambda key=key: self._release(key))
                    deliveries = []
                else:  # this one overtakes the one held back
                    deliveries = deliveries + [(now, held[0])]
                fate = "reordered"
        tail = self._delay_tail.get(direction, 0.0)
        if tail > now:  # frames delayed before this one are still on their way: a link
            deliveries = [(max(w, tail), d) for w, d in deliveries]  # keeps its order
        self._log(direction, source, fid, data, fate, ext)
        for when, d in deliveries:
            if when <= now:
                self._deliver(direction, fid, d, ext)
            else:  # at that very time: frames due together go in their order
                heapq.heappush(
                    self._timers,
                    (when, next(self._seq), lambda d=d: self._deliver(direction, fid, d, ext)),
                )

    def _host_receives(self) -> bool:
        return self._host.fd is not None and self.host_open and self.host_bitrate == BUS_BITRATE

    def _release(self, key: tuple[str, int]) -> None:
        held = self._held.pop(key, None)
        if held is not None:
            self._deliver(key[0], key[1], held[0], held[1])

    def _inject(self, fid: int, data: bytes, to: str, source: str) -> None:
        targets = {"host": (TO_HOST,), "board": (TO_BOARD,), "bus": DIRECTIONS}[to]
        for direction in targets:
            self._log(direction, source, fid, data, "injected")
            self._deliver(direction, fid, data, False)

    def _deliver(self, direction: str, fid: int, data: bytes, ext: bool) -> None:
        line = _frame_line(fid, data, ext)
        if direction == TO_HOST:
            side = self._host
            if not self._host_receives():
                return  # a closed channel receives nothing
        else:
            side = self._board
            if side.fd is None:
                return
        if not side.fits(len(line)):
            side.overflows += 1
            self.overrun = self.overrun or direction == TO_HOST
            self._log(direction, "adapter", fid, data, "overflow", ext)
            return
        side.out += line


def is_second_host(cmd: HostCmd) -> bool:
    """A HOST_CMD of ``SecondHost`` (its mark), not of the host under test."""
    mark = SECOND_HOST_MARK_M
    return abs(cmd.l1_d_m - mark) < 1e-4 and abs(cmd.l2_d_m - mark) < 1e-4


class SecondHost:
    """Another program on the same port: python-can's setup lines, then HOST_CMD IDLE at
    ``rate_hz`` (its own counters; setpoints ``SECOND_HOST_MARK_M``), and it reads the
    port too, taking whatever bytes it gets first."""

    def __init__(self, path: str, duration_s: float, rate_hz: float = 500.0) -> None:
        self.path = path
        self.duration_s = duration_s
        self.period_s = 1.0 / rate_hz
        self.stolen = 0
        """Bytes it read (that the real host then never got)."""
        self.sent = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="second-host", daemon=True)
        self.done = threading.Event()

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        codec = default_codec()
        fd = None
        try:
            fd = _open_raw(self.path)
            os.write(fd, b"C\rS8\r\rO\r")
            end = time.monotonic() + self.duration_s
            counter = 0
            nxt = time.monotonic()
            while not self._stop.is_set() and time.monotonic() < end:
                m = SECOND_HOST_MARK_M
                fid, data = codec.encode(HostCmd(Mode.IDLE, m, m, 0.0, 0), counter)
                counter = (counter + 1) % 16
                with contextlib.suppress(BlockingIOError):
                    os.write(fd, _frame_line(fid, data))
                    self.sent += 1
                with contextlib.suppress(BlockingIOError):
                    self.stolen += len(os.read(fd, 4096))
                nxt += self.period_s
                self._stop.wait(max(0.0, nxt - time.monotonic()))
        except OSError as e:
            if e.errno not in (errno.EIO, errno.EBADF):
                self.error = e
        except BaseException as e:
            self.error = e
        finally:
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
            self.done.set()


__all__ = [
    "BOTH",
    "FakeAdapter",
    "Moment",
    "Passage",
    "Rule",
    "SecondHost",
    "TO_BOARD",
    "TO_HOST",
    "decode_value",
    "is_second_host",
]
