"""The host's side of the walker board's CAN link, over any python-can bus.

``BoardClient`` owns the link's safety rules (DESIGN.md section 3):

- a HOST_CMD stream at ``rate_hz`` (default 1 kHz), whose period jitter is measured;
  each period it asks ``source(t)`` for the setpoint, so a controller that resets its
  trajectory at a heel strike does so at the very next command;
- setpoints clamped to the leg's stroke, and flushed on every ARM (until the
  controller gives a new one the stream holds the measured lengths);
- supervision: no valid board frame for 50 ms is ``board_silent``, no HEARTBEAT for
  150 ms is ``heartbeat_lost``, a HEARTBEAT that arrives more than 50 ms later than the
  board's clock says (beyond the link's least latency) is ``link_late``, a new boot
  id is ``board_rebooted`` (never resumed silently), a board in FAULT or ESTOP while
  armed is ``board_fault``/``board_estop``, and a CAN error (in the Notifier thread or
  on send) is ``bus_error``. A fault is an explicit value (``client.fault``), latched
  until ``clear_fault()``; from the moment it is raised the stream commands HOLD.
- heel strikes arrive on a queue with board timestamps mapped to host time by a
  running linear clock fit (``drivers.clockfit``).

Two ways to run, chosen by the clock. On the real clock a python-can ``Notifier``
receives and a thread streams commands. On a ``SimClock`` the client is a peer of the
clock: each tick it drains the bus and sends one command, so a lockstep run is
deterministic. Nothing here is specific to one adapter.

One module (about 700 lines) on purpose: the stream, the supervision and the fault latch
share one lock and one state, and the rule "a fault makes the very next command HOLD" is
only checkable where all three are in view.
"""

from __future__ import annotations

import math
import queue
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np

from drivers.clock import Clock, RealClock, SimClock
from drivers.clockfit import WRAP_US, ClockFit
from drivers.codec import (
    BoardState,
    BoardStateCode,
    Command,
    Decoded,
    EstopReason,
    FaultBits,
    FrameDecoder,
    Heartbeat,
    HeelStrike,
    HostCmd,
    HostCtrl,
    HostEstop,
    LegAngles,
    Mode,
    Rejected,
    WalkerCodec,
    default_codec,
)
from drivers.plausibility import Implausible, Plausibility

#: Why the client raised a fault; each is a trial's abort reason.
FAULT_REASONS = {
    "board_silent": "no valid frame from the board for 50 ms",
    "heartbeat_lost": "no HEARTBEAT from the board for 150 ms",
    "board_rebooted": "the board's boot id changed: it reset",
    "board_fault": "the board latched a fault",
    "board_estop": "the board is in E-STOP",
    "bus_error": "the CAN interface reported an error",
    "host_error": "the host's command stream failed (a bug: see the detail)",
    "board_unresponsive": "the board did not confirm a control command in time",
    "board_disarmed": "the board left ARMED/TRACKING without this host asking (another "
    "host's command, or the board's own)",
    "link_late": "the board's frames reach the host later than the silence limit (by its "
    "HEARTBEAT clock): the host would act on stale data",
}
#: HEARTBEATs the clock fit needs before a late one counts (``link_late``): 0.2 s of them
#: (a latency that grows from the first ARM must be told before a step times out).
LATE_MIN_PAIRS = 4

#: An adapter that cannot take a frame for this long has failed (``bus_error``); the
#: command thread must not block forever on it.
SEND_TIMEOUT_S = 0.05
CTRL_RESEND_S = 0.025
#: Heel strikes kept for polling (about 17 min of walking).
HEEL_QUEUE_MAX = 4096
CTRL_GIVE_UP_S = 0.5
ERROR_BACKOFF_S = 0.01
"""After a receive error, the Notifier thread waits this long before it reads again."""

#: Called for every frame both ways: (direction "tx"/"rx", t_host_s, id, data, status).
FrameListener = Callable[[str, float, int, bytes, str], None]


class BoardError(Exception):
    """The link could not be set up (no board on the bus, arming refused...)."""

    def __init__(self, message: str, reason: str = "board_silent") -> None:
        super().__init__(message)
        self.reason = reason
        """The abort reason it stands for (a key of FAULT_REASONS)."""


@dataclass(frozen=True)
class Setpoint:
    """What the host wants the legs to do. Lengths are clamped to the stroke when sent."""

    mode: Mode
    l1_d_m: float
    l2_d_m: float
    swing_vel_ff_m_s: float = 0.0
    stance_leg: int = 1
    """1 or 2."""


@dataclass(frozen=True)
class ClientFault:
    reason: str
    """A key of FAULT_REASONS."""
    detail: str
    t_host_s: float


@dataclass(frozen=True)
class HeelStrikeEvent:
    foot: int
    """1 or 2."""
    t_board_s: float
    """Board clock at the switch's first closing edge (unwrapped)."""
    t_host_s: float
    """The same instant on the host clock (clock fit)."""
    t_rx_s: float
    """When the frame reached the host."""
    event_count: int


@dataclass(frozen=True)
class SentCommand:
    t_host_s: float
    cmd: HostCmd
    clamped: bool


@dataclass(frozen=True)
class JitterStats:
    """Command period error |period - nominal|, in seconds."""

    n: int
    nominal_s: float
    mean_period_s: float
    p50_s: float
    p99_s: float
    max_s: float


class _NotifierListener(can.Listener):
    def __init__(self, client: BoardClient) -> None:
        self.client = client

    def on_message_received(self, msg: can.Message) -> None:
        try:
            self.client._on_rx(msg, self.client.clock.now())
        except Exception as exc:  # a callback's bug, not the bus's: say which
            self.client._raise_fault("host_error", f"receive callback: {exc!r}")

    def on_error(self, exc: Exception) -> None:
        """The interface failed (python-can's Notifier goes on receiving after this)."""
        self.client._raise_fault("bus_error", f"receive: {exc}")
        self.client._stop.wait(ERROR_BACKOFF_S)  # a dead adapter fails at once, every time


class BoardClient:
    def __init__(
        self,
        bus: can.BusABC,
        clock: Clock | None = None,
        *,
        rate_hz: float = 1000.0,
        stroke_m: tuple[float, float] = (0.30, 0.42),
        session_id: int = 0,
        source: Callable[[float], Setpoint | None] | None = None,
        on_frame: FrameListener | None = None,
        on_heel_strike: Callable[[HeelStrikeEvent], None] | None = None,
        on_state: Callable[[float, BoardState, LegAngles], None] | None = None,
        on_command: Callable[[SentCommand], None] | None = None,
        silence_timeout_s: float = 0.050,
        heartbeat_timeout_s: float = 0.150,
        confirm_timeout_s: float = CTRL_GIVE_UP_S,
        plausibility: Plausibility | None = None,
        codec: WalkerCodec | None = None,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")
        if not stroke_m[0] < stroke_m[1]:
            raise ValueError(f"stroke {stroke_m} must be (shortest, longest) in m")
        self.bus = bus
        self.clock: Clock = clock or RealClock()
        self.period_s = 1.0 / rate_hz
        self._stroke_m = stroke_m
        self.session_id = session_id
        self.source = source
        self.on_frame = on_frame
        self.on_heel_strike = on_heel_strike
        self.on_state = on_state
        """Called with (t_host_s, latest BOARD_STATE, LEG_ANGLES) for every LEG_ANGLES (the
        board sends it second in each period, so the pair is of one instant)."""
        self.on_command = on_command
        """Called with every HOST_CMD sent."""
        self.silence_timeout_s = silence_timeout_s
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.confirm_timeout_s = confirm_timeout_s
        """How long a HOST_CTRL is re-sent before it counts as unconfirmed."""
        self.plausibility = plausibility
        """Checks of what valid frames say (``drivers.plausibility``); None: none."""
        self.codec = codec or default_codec()
        self.decoder = FrameDecoder(self.codec)
        # the stroke, within what the DBC's setpoint signals can carry
        sig_l = self.codec.signal_for(HostCmd, "l1_d_m")
        sig_v = self.codec.signal_for(HostCmd, "swing_vel_ff_m_s")
        self._l_range = (max(stroke_m[0], sig_l.minimum), min(stroke_m[1], sig_l.maximum))
        self._v_range = (sig_v.minimum, sig_v.maximum)
        self.heel_strikes: queue.Queue[HeelStrikeEvent] = queue.Queue(HEEL_QUEUE_MAX)
        """The heel strikes, for a reader that polls; a callback user need not drain it."""
        self.clock_fit = ClockFit()
        self.clamped_count = 0
        self._lock = threading.RLock()
        self._counters: dict[str, int] = {}
        self._setpoint: Setpoint | None = None
        self._pending_ctrl: tuple[Command, float, float] | None = None
        self._engaged = False
        self._armed_seen = False
        self._hold_since_s: float | None = None
        self._fault: ClientFault | None = None
        self.board_state: BoardState | None = None
        self.leg_angles: LegAngles | None = None
        self.heartbeat: Heartbeat | None = None
        self.boot_id: int | None = None
        self.last_command: SentCommand | None = None
        self._last_rx_s: float | None = None
        self._last_heartbeat_s: float | None = None
        self._uptime_s = 0.0
        self._periods: deque[float] = deque(maxlen=200_000)
        self._last_send_s: float | None = None
        self._next_send_s: float | None = None
        self._notifier: can.Notifier | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._started = False

    @property
    def stroke_m(self) -> tuple[float, float]:
        return self._stroke_m

    @stroke_m.setter
    def stroke_m(self, value: tuple[float, float]) -> None:
        """A new condition's stroke (a bus backend keeps one client for the session)."""
        sig = self.codec.signal_for(HostCmd, "l1_d_m")
        self._stroke_m = value
        self._l_range = (max(value[0], sig.minimum), min(value[1], sig.maximum))

    # --- lifecycle ---------------------------------------------------------------------

    def start(self) -> BoardClient:
        """Start receiving and streaming (a Notifier and a thread, or a clock peer)."""
        if self._started:
            return self
        self._started = True
        if isinstance(self.clock, SimClock):
            self.clock.register(self)
        else:
            self._notifier = can.Notifier(self.bus, [_NotifierListener(self)], timeout=0.01)
            self._thread = threading.Thread(target=self._stream, name="walker-cmd", daemon=True)
            self._thread.start()
        return self

    def connect(self, timeout_s: float = 1.0) -> Heartbeat:
        """Start, then wait for the board's first HEARTBEAT; BoardError if none comes."""
        self.start()
        if not self.wait_for(lambda: self.heartbeat is not None, timeout_s):
            if self._last_rx_s is not None:  # the board speaks, but sends no HEARTBEAT
                raise BoardError(
                    f"valid frames from the board but no HEARTBEAT within {timeout_s:g} s",
                    "heartbeat_lost",
                )
            raise BoardError(
                f"no HEARTBEAT from the board within {timeout_s:g} s: check the adapter, "
                "the channel and bitrate (1 Mbit/s), and that the board is powered"
            )
        assert self.heartbeat is not None
        return self.heartbeat

    def close(self) -> None:
        """Stop streaming and receiving (the board's own watchdog then holds the legs)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._notifier is not None:
            self._notifier.stop(timeout=1.0)
        if isinstance(self.clock, SimClock):
            self.clock.unregister(self)

    def __enter__(self) -> BoardClient:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # --- commands ------------------------------------------------------------------

    def arm(self) -> None:
        """ARM the board; stale setpoints are flushed (the stream holds until told more)."""
        with self._lock:
            if self._fault is not None:
                raise BoardError(
                    f"cannot arm: {self._fault.reason} ({self._fault.detail}); "
                    "clear the fault first (reset_faults)"
                )
            self._setpoint = None
            self._engaged = True
            self._armed_seen = False
        self._send_ctrl(Command.ARM)

    def disarm(self) -> None:
        with self._lock:
            self._engaged = False
            self._setpoint = None
        self._send_ctrl(Command.DISARM)

    def reset_faults(self) -> None:
        """RESET_FAULTS on the board and clear the client's own latched fault."""
        self._send_ctrl(Command.RESET_FAULTS)
        self.clear_fault()

    def clear_fault(self) -> None:
        """Accept the fault (after a reboot: accept the new boot id)."""
        with self._lock:
            if self._fault is not None and self._fault.reason == "board_rebooted":
                self.boot_id = self.heartbeat.boot_id if self.heartbeat else None
            self._fault = None
            self._engaged = False

    def estop(self, reason: EstopReason = EstopReason.OPERATOR) -> None:
        """HOST_ESTOP, three times (any one reception latches E-STOP on the board)."""
        with self._lock:
            self._engaged = False
            self._setpoint = None
        for _ in range(3):
            self._send(HostEstop(reason))

    def set_setpoint(self, sp: Setpoint | None) -> None:
        """The setpoint streamed from now on when no ``source`` is given."""
        with self._lock:
            self._setpoint = sp

    # --- observation ---------------------------------------------------------------

    @property
    def fault(self) -> ClientFault | None:
        return self._fault

    @property
    def engaged(self) -> bool:
        return self._engaged

    def holding_confirmed(self, min_s: float = 0.05) -> bool:
        """The stream has commanded HOLD for ``min_s`` and the board has spoken since:
        the legs are held, not walking (what must be true before a DISARM)."""
        since, rx = self._hold_since_s, self._last_rx_s
        return (
            since is not None
            and rx is not None
            and rx > since
            and self.clock.now() - since >= min_s
        )

    def settled(self) -> bool:
        """No control command waits for the board's answer: the last one was confirmed
        by a HEARTBEAT sent after it (or given up). Until then ``board_in`` may still
        report the state from before it (a FAULT that RESET_FAULTS has cleared)."""
        return self._pending_ctrl is None

    def board_in(self, *states: BoardStateCode) -> bool:
        """Whether the board's latest HEARTBEAT reported one of ``states`` (False before
        the first)."""
        hb = self.heartbeat
        return hb is not None and hb.state in states

    def jitter(self) -> JitterStats:
        p = np.array(self._periods)
        if p.size == 0:
            return JitterStats(0, self.period_s, math.nan, math.nan, math.nan, math.nan)
        err = np.abs(p - self.period_s)
        return JitterStats(
            int(p.size),
            self.period_s,
            float(p.mean()),
            float(np.percentile(err, 50)),
            float(np.percentile(err, 99)),
            float(err.max()),
        )

    def reset_jitter(self) -> None:
        self._periods.clear()
        self._last_send_s = None

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Wait until ``predicate()`` holds (True) or ``timeout_s`` passes (False)."""
        deadline = self.clock.now() + timeout_s
        step = self.clock.tick_s if isinstance(self.clock, SimClock) else 0.001
        while not predicate():
            if self.clock.now() >= deadline:
                return False
            self.clock.sleep(step)
        return True

    # --- the period's work -----------------------------------------------------------

    def tick(self, t_s: float) -> None:
        """Lockstep: drain the bus, supervise, send one command."""
        while True:
            try:
                msg = self.bus.recv(0.0)
            except can.CanError as exc:
                self._raise_fault("bus_error", f"receive: {exc}")
                break
            if msg is None:
                break
            self._on_rx(msg, t_s)
        self._period(t_s)

    def _stream(self) -> None:
        """Real time: one command per period, on a deadline (no drift)."""
        nxt = self.clock.now()
        while not self._stop.is_set():
            now = self.clock.now()
            if now < nxt:
                self.clock.sleep(nxt - now)
                continue
            try:
                self._period(self.clock.now())
            except Exception as exc:  # a bug in a source or callback must not go unnoticed
                self._raise_fault("host_error", f"command stream: {exc!r}")
                self.clock.sleep(self.period_s)
            nxt += self.period_s
            if self.clock.now() - nxt > 0.1:  # far behind (suspended): restart the grid
                nxt = self.clock.now()

    def _period(self, t: float) -> None:
        self._supervise(t)
        if self._pending_ctrl is not None:
            self._resend_ctrl(t)
        sp = None
        if self._fault is None and self._engaged and self.source is not None:
            sp = self.source(t)
        with self._lock:
            if sp is not None:
                self._setpoint = sp
            sp = self._setpoint
            if self._fault is not None or (self._engaged and sp is None):
                sp = self._hold()
            elif not self._engaged:
                sp = None
        cmd, clamped = self._command(sp)
        if cmd.mode != Mode.HOLD:
            self._hold_since_s = None
        elif self._hold_since_s is None:
            self._hold_since_s = t
        if self._last_send_s is not None:
            self._periods.append(t - self._last_send_s)
        self._last_send_s = t
        if self._send(cmd):
            self.last_command = sent = SentCommand(t, cmd, clamped)
            if self.on_command is not None:
                self.on_command(sent)

    def _hold(self) -> Setpoint:
        bs = self.board_state
        if bs is None:
            return Setpoint(Mode.HOLD, self._l_range[1], self._l_range[1])
        stance = self.last_command.cmd.stance_leg + 1 if self.last_command else 1
        return Setpoint(Mode.HOLD, bs.l1_m, bs.l2_m, 0.0, stance)

    def _command(self, sp: Setpoint | None) -> tuple[HostCmd, bool]:
        lo, hi = self._l_range
        if sp is None:
            return HostCmd(Mode.IDLE, hi, hi, 0.0, 0), False
        l1 = min(hi, max(lo, sp.l1_d_m))
        l2 = min(hi, max(lo, sp.l2_d_m))
        v_lo, v_hi = self._v_range
        v = min(v_hi, max(v_lo, sp.swing_vel_ff_m_s))
        clamped = (l1, l2, v) != (sp.l1_d_m, sp.l2_d_m, sp.swing_vel_ff_m_s)
        if clamped:
            self.clamped_count += 1
        if sp.stance_leg not in (1, 2):
            raise ValueError(f"stance_leg {sp.stance_leg} must be 1 or 2")
        return HostCmd(sp.mode, l1, l2, v, sp.stance_leg - 1), clamped

    # --- supervision -----------------------------------------------------------------

    def _supervise(self, t: float) -> None:
        if self._fault is not None or self._last_rx_s is None:
            return
        if t - self._last_rx_s > self.silence_timeout_s:
            gap = (t - self._last_rx_s) * 1e3
            self._raise_fault("board_silent", f"no valid board frame for {gap:.0f} ms", t)
        elif self._last_heartbeat_s is not None and (
            t - self._last_heartbeat_s > self.heartbeat_timeout_s
        ):
            gap = (t - self._last_heartbeat_s) * 1e3
            self._raise_fault("heartbeat_lost", f"no HEARTBEAT for {gap:.0f} ms", t)

    def _raise_fault(self, reason: str, detail: str, t: float | None = None) -> None:
        with self._lock:
            if self._fault is None:
                now = self.clock.now() if t is None else t
                self._fault = ClientFault(reason, detail, now)

    # --- receive -----------------------------------------------------------------------

    def _on_rx(self, msg: can.Message, t: float) -> None:
        data = bytes(msg.data)
        result = self.decoder.decode(msg.arbitration_id, data, msg.is_extended_id)
        if self.plausibility is not None and isinstance(result, Decoded):
            why = self._implausible(result.value)
            if why is not None:
                self.decoder.stats[why] += 1
                result = Rejected(msg.arbitration_id, why)  # type: ignore[arg-type]
        if self.on_frame is not None:
            status = result.reason.value if isinstance(result, Rejected) else "ok"
            self.on_frame("rx", t, msg.arbitration_id, data, status)
        if isinstance(result, Decoded):
            self._handle(result, t)

    def _implausible(self, v) -> Implausible | None:
        p = self.plausibility
        assert p is not None
        if isinstance(v, LegAngles):
            return p.angles(v)
        if isinstance(v, HeelStrike):
            last = self.last_command
            tracking = last is not None and last.cmd.mode == Mode.TRACK
            stance = last.cmd.stance_leg + 1 if tracking else None
            return p.strike(v.foot_id + 1, stance, self.board_state, self.leg_angles)
        return None

    def _handle(self, d: Decoded, t: float) -> None:
        v = d.value
        with self._lock:
            if isinstance(v, BoardState):
                self._last_rx_s = t
                self.board_state = v
            elif isinstance(v, LegAngles):
                self._last_rx_s = t
                self.leg_angles = v
                if self.on_state is not None and self.board_state is not None:
                    self.on_state(t, self.board_state, v)
            elif isinstance(v, Heartbeat):
                self._last_rx_s = t
                self._last_heartbeat_s = t
                self._on_heartbeat(v, t)
            elif isinstance(v, HeelStrike):
                self._last_rx_s = t
                self._on_heel_strike(v, t)
            # host frames echoed on the bus (another host?) are ignored

    def _on_heartbeat(self, hb: Heartbeat, t: float) -> None:
        self.heartbeat = hb
        if self.boot_id is None:
            self.boot_id = hb.boot_id
        elif hb.boot_id != self.boot_id or hb.uptime_ms * 1e-3 < self._uptime_s - 0.5:
            # a new boot id, or the same one drawn again (1 in 256) with the uptime restarted
            self.clock_fit.reset()
            detail = f"boot id {self.boot_id} -> {hb.boot_id} (uptime {hb.uptime_ms} ms)"
            self._raise_fault("board_rebooted", detail)
        self._uptime_s = hb.uptime_ms * 1e-3
        self.clock_fit.add(self._uptime_s, t)
        # every frame is late by the link's least latency: one later than that by the
        # silence limit says what the board did that long ago (a host or a link that
        # falls behind): as stale as no frame at all
        late = t - self.clock_fit.to_host(self._uptime_s)
        if self.clock_fit.n >= LATE_MIN_PAIRS and late > self.silence_timeout_s:
            detail = f"HEARTBEAT {late * 1e3:.0f} ms later than the board's clock says"
            self._raise_fault("link_late", detail, t)
        S = BoardStateCode
        if self._engaged and hb.state in (S.FAULT, S.ESTOP):
            reason = "board_estop" if hb.state == S.ESTOP else "board_fault"
            bits = FaultBits(hb.fault_bits)
            names = "|".join(b.name for b in FaultBits if b and b in bits) or "none"
            self._raise_fault(reason, f"board {hb.state.name}, faults {names}", t)
        elif self._engaged and hb.state in (S.ARMED, S.TRACKING):
            self._armed_seen = True
        elif self._engaged and self._armed_seen and hb.state in (S.IDLE, S.BOOT):
            # armed, confirmed, and now not: someone else disarmed it (a boot is a reboot)
            self._raise_fault(
                "board_disarmed", f"board {hb.state.name} while this host had it armed", t
            )

    def _on_heel_strike(self, hs: HeelStrike, t: float) -> None:
        board_s = _unwrap_us(hs.timestamp_us, self._uptime_s)
        ev = HeelStrikeEvent(
            foot=hs.foot_id + 1,
            t_board_s=board_s,
            # never later than its own arrival, whatever the fit says
            t_host_s=min(self.clock_fit.to_host(board_s), t) if self.clock_fit.n else t,
            t_rx_s=t,
            event_count=hs.event_count,
        )
        if self.heel_strikes.full():  # nobody polls: keep the newest
            self.heel_strikes.get_nowait()
        self.heel_strikes.put_nowait(ev)
        if self.on_heel_strike is not None:
            self.on_heel_strike(ev)

    # --- send --------------------------------------------------------------------------

    def _send_ctrl(self, command: Command) -> None:
        """Send a control command and keep re-sending it until a HEARTBEAT confirms it.

        HOST_CTRL is an event frame: one lost or corrupted frame must not leave the board
        in the wrong state. Re-sent every ``CTRL_RESEND_S`` for up to
        ``confirm_timeout_s``; the board ignores a repeat (ARM only acts from IDLE).
        """
        now = self.clock.now()
        with self._lock:
            self._pending_ctrl = (command, now, now + CTRL_RESEND_S)
        self._send(HostCtrl(command, self.session_id))

    def _confirmed(self, command: Command, state: BoardStateCode) -> bool:
        S = BoardStateCode
        if command == Command.ARM:
            return state in (S.ARMED, S.TRACKING, S.FAULT, S.ESTOP)
        if command == Command.DISARM:
            return state in (S.IDLE, S.FAULT, S.ESTOP)
        return state not in (S.FAULT, S.ESTOP)

    def _resend_ctrl(self, t: float) -> None:
        pending = self._pending_ctrl
        if pending is None:
            return
        command, sent_s, resend = pending
        give_up = sent_s + self.confirm_timeout_s
        hb, hb_s = self.heartbeat, self._last_heartbeat_s
        if (
            hb is not None
            and hb_s is not None
            and hb_s > sent_s
            and self._confirmed(command, hb.state)
        ):
            self._pending_ctrl = None
            return
        if t >= give_up:
            self._pending_ctrl = None
            if command != Command.ARM:  # an unconfirmed ARM is the caller's to judge
                state = hb.state.name if hb is not None else "unknown"
                self._raise_fault(
                    "board_unresponsive",
                    f"{command.name} not confirmed in {self.confirm_timeout_s:g} s (board {state})",
                    t,
                )
        elif t >= resend:
            self._pending_ctrl = (command, sent_s, t + CTRL_RESEND_S)
            self._send(HostCtrl(command, self.session_id))

    def _send(self, frame) -> bool:
        name = type(frame).__name__
        counter = self._counters.get(name, 0)
        fid, data = self.codec.encode(frame, counter)
        self._counters[name] = (counter + 1) % 16
        t = self.clock.now()
        msg = can.Message(arbitration_id=fid, data=data, is_extended_id=False, timestamp=t)
        try:
            self.bus.send(msg, timeout=SEND_TIMEOUT_S)
        except can.CanError as exc:
            self._raise_fault("bus_error", f"send {type(frame).__name__}: {exc}")
            return False
        if self.on_frame is not None:
            self.on_frame("tx", t, fid, data, "ok")
        return True


def _unwrap_us(timestamp_us: int, near_s: float) -> float:
    """The 32-bit microsecond timestamp as board seconds, the wrap nearest ``near_s``."""
    k = round((near_s * 1e6 - timestamp_us) / WRAP_US)
    return (max(k, 0) * WRAP_US + timestamp_us) * 1e-6


__all__ = [
    "BoardClient",
    "BoardError",
    "ClientFault",
    "FAULT_REASONS",
    "HeelStrikeEvent",
    "JitterStats",
    "SentCommand",
    "Setpoint",
]
