"""One trial's walk: arm, launch, watch, and end it safely, whatever happens.

The session runner (``rig.runner``) hands a ``TrialRun`` a connected link, the trial's
identity and what it needs of the session (``TrialSetup``: the sinks its records go to,
the MCAP recorder first); it gets back a ``TrialResult``, always: ``run`` never raises
for anything that happens in the trial.
Every end goes through ``_end``, in one order: HOLD first (the stream holds the
measured lengths from the next command on), then the result, then the records of how
it ended. An exception (a bug, a failed write) ends the trial as ``abort``/
``host_error`` with its one-line message; a recording that stopped (a full disk) the
same way. The board's own state is watched too: a board that leaves ARMED/TRACKING
without being asked is the client's fault (``board_disarmed``), so an abort.

Times: the walk is watched and recorded on the session clock (``offset_s`` from the
link's clock); the client and the gait controller live on the link's clock.
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers.board_client import BoardError, HeelStrikeEvent, SentCommand
from drivers.codec import BoardState, BoardStateCode, LegAngles
from rig.backends import Link
from rig.controller import GaitController, StrikeVerdict
from rig.monitor import TrialMonitor, outcome
from rig.operator import Interrupted, Operator, SigInt
from rig.protocol import SuccessCriterion
from rig.records import (
    CanFrame,
    CommandSample,
    StateSample,
    TrialEvent,
    TrialInfo,
    TrialResult,
    TrialSink,
)
from rig.trialfile import TrialRecorder
from sim_model.params import WalkerParams

#: How often the loop looks at the walk (s); the command stream itself runs at rate_hz.
MONITOR_PERIOD_S = 0.005
ARM_TIMEOUT_S = 0.5
HOLD_SETTLE_S = 0.01
"""After the end: a few HOLD commands go out before anything else happens."""
STEP_CAP = 1000
"""Steps a walk may take when the protocol sets no max_steps (protocols cap max_steps
at the same)."""


def time_limit_s(success: SuccessCriterion) -> float:
    """The longest a walk may go on: a step timeout per step allowed, and one for the
    launch. A walker that steps in place never reaches the track's end; this ends it."""
    steps = min(success.max_steps or STEP_CAP, STEP_CAP)
    return (steps + 1) * success.step_timeout_s


@dataclass
class TrialSetup:
    """What a trial needs of its session (and nothing that points back at it)."""

    success: SuccessCriterion
    operator: Operator
    sigint: SigInt
    recorder: TrialRecorder
    """The trial's file: when it stops recording (a full disk), the trial ends."""
    sinks: list[TrialSink]
    """Where every record goes, in order (the recorder, the live dashboard...); the
    caller begins and ends them."""
    offset_s: float
    """Link clock -> session clock."""
    pace: float | None = None
    """Virtual robot: simulated seconds per wall second (None: as fast as it goes)."""
    describe: Callable[[str], None] | None = None
    """Told a one-line description of the walk a few times a second (progress bar)."""


def one_line(e: BaseException) -> str:
    """An exception as the one line a row's detail holds."""
    text = " ".join(str(e).split()) or "(no message)"
    return f"{type(e).__name__}: {text}"[:300]


# The inbox: what the client's threads hand the loop, done in the loop's thread.
@dataclass(frozen=True)
class _StateIn:
    t_s: float
    board: BoardState
    angles: LegAngles


@dataclass(frozen=True)
class _CommandIn:
    sent: SentCommand


@dataclass(frozen=True)
class _StrikeIn:
    ev: HeelStrikeEvent
    verdict: StrikeVerdict


class TrialRun:
    """The walk of one trial. ``run()`` returns its result and never raises."""

    def __init__(self, link: Link, info: TrialInfo, params: WalkerParams,
                 setup: TrialSetup) -> None:  # fmt: skip
        self.link = link
        self.client = link.client
        self.clock = link.clock
        self.rec = setup.recorder
        self.sinks = setup.sinks
        self.info = info
        self.setup = setup
        self.ctl = GaitController(params)
        self.mon = TrialMonitor(params, setup.success)
        self.inbox: collections.deque = collections.deque()
        self.offset = setup.offset_s
        self.t0 = self.clock.now()
        self.mon.t0_s = self.now()
        self._last_described = 0.0
        self._rejected0: collections.Counter = collections.Counter()
        self._ended: TrialResult | None = None

    def now(self) -> float:
        """The session clock."""
        return self.clock.now() + self.offset

    # --- callbacks: they may run in the client's threads; the loop does the work ---------

    def _on_frame(self, direction, t, fid, data, status) -> None:
        f = CanFrame(t + self.offset, direction, fid, data, status)
        for sink in self.sinks:
            sink.frame(f)

    def _on_state(self, t: float, bs: BoardState, la: LegAngles) -> None:
        self.inbox.append(_StateIn(t, bs, la))

    def _on_command(self, sent: SentCommand) -> None:
        self.inbox.append(_CommandIn(sent))

    def _on_strike(self, ev: HeelStrikeEvent) -> None:
        verdict = self.ctl.on_heel_strike(ev)  # at once: the next command is reset
        self.inbox.append(_StrikeIn(ev, verdict))

    def event(self, kind: str, reason: str = "", detail: str = "") -> None:
        t = self.clock.now()
        e = TrialEvent(t + self.offset, t - self.t0, kind, reason, detail)
        for sink in self.sinks:
            sink.event(e)

    # --- the trial -------------------------------------------------------------------

    def run(self) -> TrialResult:
        c = self.client
        c.source = self.ctl.setpoint
        c.on_frame = self._on_frame
        c.on_state = self._on_state
        c.on_command = self._on_command
        c.on_heel_strike = self._on_strike
        try:
            result = self._walk()
        except Exception as e:  # a bug or a failed write: end it like any other end
            result = self._end("abort", "host_error", one_line(e))
        finally:
            c.source = None
            c.on_state = c.on_command = c.on_heel_strike = None
            self._settle(self._drain)
            c.on_frame = None
            self.setup.sigint.on_second = None
        return result

    def _walk(self) -> TrialResult:
        c = self.client
        try:
            problem = self._arm()
        except BoardError as e:  # the client refused (a fault latched meanwhile)
            problem = (c.fault.reason if c.fault else "board_unresponsive", str(e))
        if problem is not None:
            return self._end("abort", *problem)
        try:
            self.setup.sigint.on_second = c.estop
            self.setup.operator.confirm(
                f"trial {self.info.trial}: place the robot on leg 1 and launch it"
            )
        except Interrupted:
            return self._end("abort", "operator", "stopped at the launch prompt")
        t_launch = self.clock.now()
        self.mon.launch(t_launch + self.offset)
        self.ctl.launch(t_launch)
        self.event("launch")
        max_s = time_limit_s(self.setup.success)
        pace = self.setup.pace if self.clock.simulated else None
        wall0, sim0 = time.monotonic(), self.clock.now()
        while True:
            self.clock.sleep(MONITOR_PERIOD_S)
            if pace:
                ahead = (self.clock.now() - sim0) / pace - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
            self._drain()
            now = self.now()
            sigint = self.setup.sigint
            if sigint.count:
                if sigint.count >= 2:
                    self.event("estop", "operator", "second Ctrl-C")
                return self._end("abort", "operator", "Ctrl-C during the trial")
            if c.fault is not None:
                return self._end("abort", c.fault.reason, c.fault.detail)
            if self.rec.error is not None:
                return self._end("abort", "host_error", f"recording stopped: {self.rec.error}")
            end = self.mon.check(now)
            if end is not None:
                kind = outcome(end.reason, self.mon.n_steps, self.setup.success.min_steps)
                return self._end(kind, end.reason, end.detail)
            if now - self.mon.t0_s > max_s:
                return self._end("abort", "trial_too_long", f"still walking after {max_s:g} s")
            self._describe()

    def _arm(self) -> tuple[str, str] | None:
        """Disarm what the last trial held, then ARM; (reason, detail) if it failed."""
        c = self.client
        S = BoardStateCode
        if c.fault is not None:
            return c.fault.reason, c.fault.detail
        c.reset_jitter()
        self._rejected0 = collections.Counter(c.decoder.stats)
        wait_s = max(ARM_TIMEOUT_S, c.confirm_timeout_s)
        if c.board_in(S.ARMED, S.TRACKING):
            # still holding the last trial's robot: the operator has it now
            c.disarm()
            c.wait_for(lambda: c.board_in(S.IDLE) or c.fault is not None, wait_s)
            if c.fault is not None:
                return c.fault.reason, c.fault.detail
            if not c.board_in(S.IDLE):
                return "board_unresponsive", "the board did not disarm"
        c.arm()
        self.event("arm")
        c.wait_for(lambda: c.board_in(S.ARMED) or c.fault is not None, wait_s)
        if c.fault is not None:
            return c.fault.reason, c.fault.detail
        if not c.board_in(S.ARMED):
            state = c.heartbeat.state.name if c.heartbeat else "unknown"
            return "board_unresponsive", f"the board did not arm (state {state})"
        return None

    def _end(self, kind: str, reason: str, detail: str) -> TrialResult:
        """Make the robot safe and say how the trial ended; never raises.

        Safe is HOLD: the stream holds the measured lengths (the client does so whenever
        it is armed without a setpoint) until the next trial disarms, or, once the host
        has gone, until the board's own watchdog takes over; never passive legs under a
        walker nobody holds yet. Everything after the HOLD may fail (the disk, the
        virtual board's own code): the result is made from the monitor alone."""
        if self._ended is not None:
            return self._ended
        c = self.client
        c.source = None
        c.set_setpoint(None)
        problems = [p for p in (self._settle(lambda: self.clock.sleep(HOLD_SETTLE_S)),
                                self._settle(self._drain)) if p]  # fmt: skip
        m = self.mon
        duration = self.clock.now() - self.t0
        walk_s = m.walking_time_s()
        if problems and reason != "host_error":
            detail = f"{detail}; while ending: {problems[0]}"
        self._ended = TrialResult(
            outcome=kind,  # type: ignore[arg-type]
            reason=reason,
            steps=m.n_steps,
            distance_m=round(m.distance_m, 6),
            duration_s=round(duration, 6),
            mean_speed_m_s=m.distance_m / walk_s if walk_s > 0 else math.nan,
            mean_stride_m=m.mean_stride_m(),
            detail=detail,
            t_start_s=self.t0 + self.offset,
        )
        self._settle(lambda: self.event("link", "", self._link_summary()))
        self._settle(lambda: self.event(kind, reason, detail))
        return self._ended

    @staticmethod
    def _settle(step: Callable[[], Any]) -> str | None:
        """Run one step of the ending; its failure, as one line, instead of raising."""
        try:
            step()
        except Exception as e:
            return one_line(e)
        return None

    def _link_summary(self) -> str:
        """The trial's command jitter and rejected frames, logged with its events."""
        c = self.client
        j = c.jitter()
        rejected = collections.Counter(c.decoder.stats)
        rejected.subtract(self._rejected0)
        bad = ", ".join(f"{k} {v}" for k, v in sorted(rejected.items()) if v) or "none"
        if j.n == 0:
            return f"no commands sent; rejected frames: {bad}"
        last = c.last_command.cmd.mode.name if c.last_command else "none"
        return (
            f"{j.n} commands, period {j.mean_period_s * 1e3:.4f} ms, error p50 "
            f"{j.p50_s * 1e3:.3f} p99 {j.p99_s * 1e3:.3f} max {j.max_s * 1e3:.3f} ms; "
            f"rejected frames: {bad}; last command {last}"
        )

    def _drain(self) -> None:
        inbox = self.inbox
        off = self.offset
        sinks = self.sinks
        while inbox:
            item = inbox.popleft()
            if isinstance(item, _StateIn):
                s = StateSample.of(item.t_s, self.t0, item.board, item.angles, self.ctl.stance,
                                   off)  # fmt: skip
                self.mon.on_state(s)
                for sink in sinks:
                    sink.state(s)
            elif isinstance(item, _CommandIn):
                cs = CommandSample.of(item.sent, self.t0, off)
                for sink in sinks:
                    sink.command(cs)
            else:
                ev = item.ev
                if not item.verdict.accepted:
                    self.event("heel_strike_ignored", item.verdict.reason, f"foot {ev.foot}")
                    continue
                hs, step = self.mon.on_strike(
                    ev.foot, ev.t_host_s + off, ev.t_board_s, ev.t_rx_s + off, ev.event_count
                )
                for sink in sinks:
                    sink.heel_strike(hs)
                    sink.step(step)

    def _describe(self) -> None:
        describe = self.setup.describe
        wall = time.monotonic()
        if describe is None or wall - self._last_described < 0.2:
            return
        self._last_described = wall
        i = self.info
        describe(
            f"trial {i.trial} · cond {i.condition} ({i.condition_label}) rep {i.repetition}"
            f" · steps {self.mon.n_steps} · {self.mon.distance_m:.2f} m"
        )
