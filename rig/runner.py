"""The host runner: one engine that executes a protocol, trial by trial.

A protocol is plain data (``rig.protocol``), expanded into a plan (``rig.plan``). For
each planned trial the runner asks the operator to fit the counterweights and to place
the robot (skipped on the virtual robot and with ``--yes``), arms the board, streams
the eq. 13 trajectory (``rig.controller``), watches the walk (``rig.monitor``), and
ends every trial with an explicit outcome and reason (``rig.records.TrialResult``):

- ``success``: min_steps reached, whatever ended the walk afterwards (the reason says);
- ``fall``: the walk ended before min_steps (step_timeout, leg_angle_limit, hip_too_low);
- ``abort``: a rig fault (board_silent, board_fault, bus_error...), or the operator.
  Aborts are not walking failures: the trial is repeated (``retry_aborted`` times).

Everything the trial produces is recorded into its MCAP file as it happens, and the
session index (trials.csv) is rewritten atomically after each trial, so a crash loses
at most the running trial, and ``--resume`` continues exactly where the session was:
each trial's randomness comes from its own seed (session seed, trial index, and the
number of rig-fault aborts before it), so a resumed session yields the same trials as
an uninterrupted one.

Ctrl-C during a trial: the board is held, the trial recorded as abort/operator, the
files finished, and the session stops (exit status 130). A second Ctrl-C e-stops.
"""

from __future__ import annotations

import collections
import contextlib
import datetime as _dt
import math
import platform
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers.board_client import BoardError, HeelStrikeEvent, SentCommand
from drivers.codec import BoardState, BoardStateCode, LegAngles
from rig.backends import Backend, Link
from rig.controller import GaitController
from rig.live.dashboard import LiveDashboard
from rig.monitor import TrialMonitor, outcome
from rig.plan import PlannedTrial, plan_trials, trial_seed
from rig.protocol import Protocol
from rig.recorder import TrialRecorder
from rig.records import (
    CanFrame,
    CommandSample,
    StateSample,
    TrialEvent,
    TrialInfo,
    TrialResult,
)
from rig.session import SessionWriter, load_session, trial_relpath

#: How often the runner looks at the walk (s); the control loop itself runs at rate_hz.
MONITOR_PERIOD_S = 0.005
ARM_TIMEOUT_S = 0.5
CAN_HEALTH_PERIOD_S = 0.5


class RunnerError(Exception):
    """The session cannot go on (one line: what and what to do)."""


class Interrupted(Exception):  # noqa: N818 - a stop, not an error
    """The operator stopped the session (Ctrl-C)."""


@dataclass
class Operator:
    """Prompts for what only a person can do; ``auto`` answers them all (--yes, virtual)."""

    auto: bool
    ask: Callable[[str], str] = input
    pause: Callable[[], Any] = lambda: None
    resume: Callable[[], Any] = lambda: None

    def confirm(self, message: str) -> None:
        if self.auto:
            return
        self.pause()
        previous = None
        if threading.current_thread() is threading.main_thread():
            # at a prompt, Ctrl-C stops at once (the session's own handler only counts)
            previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            answer = self.ask(f"{message} [Enter to go on, q to stop] ")
        except (EOFError, KeyboardInterrupt):
            answer = "q"
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            self.resume()
        if answer.strip().lower() in ("q", "quit", "n", "no"):
            raise Interrupted("stopped at the operator's prompt")


@dataclass
class Tally:
    """Finished (non-aborted) trials and successes per condition label."""

    counts: dict[str, list[int]] = field(default_factory=dict)

    def add(self, label: str, result: TrialResult) -> None:
        c = self.counts.setdefault(label, [0, 0])
        if result.outcome != "abort":
            c[1] += 1
            c[0] += result.outcome == "success"

    def as_dict(self) -> dict[str, tuple[int, int]]:
        return {k: (v[0], v[1]) for k, v in self.counts.items()}

    def text(self) -> str:
        return "  ".join(f"{k}: {s}/{n}" for k, (s, n) in self.as_dict().items())


#: What to do when every attempt of a session aborted, by the commonest reason.
ABORT_HINTS = {
    "board_silent": "the board stopped answering: check the adapter, its channel and bitrate, "
    "and the board's power; on a host that stalls, raise --silence-ms",
    "heartbeat_lost": "the board's HEARTBEAT stopped: check the link; on a host that stalls "
    "(a simulated board on a loaded machine), raise --silence-ms",
    "board_unresponsive": "the board did not confirm ARM or DISARM: check it is not held by "
    "another host, and raise --silence-ms on a host that stalls",
    "board_rebooted": "the board keeps resetting: check its power supply",
    "board_fault": "the board latched a fault: read its fault bits in the trial's events",
    "board_estop": "the board is in E-STOP: release the stop and reset the board",
    "bus_error": "the CAN interface reports errors: check wiring, termination and bitrate",
    "host_error": "the host failed: read the detail column of trials.csv",
    "track_too_short": "the track ends before min_steps: lengthen track_length_m",
}


@dataclass
class SessionSummary:
    dir: Path
    results: list[tuple[TrialInfo, TrialResult]]
    tally: Tally
    interrupted: bool = False

    def all_aborted(self) -> str | None:
        """One line when every attempt of this run aborted (nothing walked), else None:
        ``6 of 6 attempts aborted: heartbeat_lost x4, board_fault x2; <what to do>``."""
        if not self.results or any(r.outcome != "abort" for _, r in self.results):
            return None
        reasons = collections.Counter(r.reason for _, r in self.results)
        counted = ", ".join(f"{k} x{n}" for k, n in reasons.most_common())
        n = len(self.results)
        hint = ABORT_HINTS.get(reasons.most_common(1)[0][0], "see trials.csv")
        return f"{n} of {n} attempts aborted: {counted}; {hint}"


@dataclass
class SessionClock:
    """One clock for the whole session: seconds since it started, never going back.

    Each trial's link has its own clock (the virtual robot's simulated clock restarts at
    0 every trial; a bus runs on time.monotonic, which restarts with the machine). A
    trial's records are put on the session clock by one offset, fixed when the trial
    starts: on a real link the trial starts at the wall-clock time since the session
    began; on the virtual robot, which runs faster than real time, trials are laid end
    to end in simulated time, ``GAP_S`` apart, so a session's times are the same on
    every run (and after a resume). Either way a trial starts after the previous one
    ended."""

    epoch_s: float
    """Wall-clock time (time.time) of the session's start."""
    simulated: bool
    end_s: float = -math.inf
    """Where the latest trial ended on the session clock."""

    GAP_S = 1.0

    def start_trial(self, link_now_s: float) -> float:
        """The offset from the link's clock to the session clock for a trial starting at
        ``link_now_s`` on the link."""
        after = self.end_s + self.GAP_S if math.isfinite(self.end_s) else 0.0
        start = after if self.simulated else max(after, time.time() - self.epoch_s)
        return start - link_now_s

    def end_trial(self, t_session_s: float) -> None:
        self.end_s = max(self.end_s, t_session_s)


class _SigInt:
    """First Ctrl-C: stop after recording; second: e-stop at once."""

    def __init__(self) -> None:
        self.count = 0
        self.on_second: Callable[[], None] | None = None
        self._old: Any = None

    def __enter__(self) -> _SigInt:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.count += 1
        if self.count >= 2 and self.on_second is not None:
            self.on_second()

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


class SessionRunner:
    def __init__(
        self,
        protocol: Protocol,
        backend: Backend,
        session_dir: Path,
        *,
        operator: Operator,
        dashboard: LiveDashboard,
        progress: Any = None,
        software_version: str = "0+unknown",
        backend_name: str = "virtual",
        channel: str | None = None,
        resume: bool = False,
        pace: float | None = None,
    ) -> None:
        self.protocol = protocol
        self.pace = pace
        """Virtual robot: simulated seconds per wall second (None: as fast as it goes)."""
        self.backend = backend
        self.dir = Path(session_dir)
        self.operator = operator
        self.dash = dashboard
        self.progress = progress
        self.version = software_version
        self.backend_name = backend_name
        self.channel = channel
        self.resume = resume
        self.writer = SessionWriter(self.dir)
        self.plan = plan_trials(protocol)
        self.tally = Tally()
        self.sigint = _SigInt()
        self._link: Link | None = None
        self.clock = SessionClock(time.time(), backend.simulated)

    # --- session -----------------------------------------------------------------------

    def meta(self) -> dict[str, Any]:
        created = _dt.datetime.fromtimestamp(self.clock.epoch_s).astimezone()
        return {
            "session_id": self.dir.name,
            "created": created.isoformat(timespec="milliseconds"),
            "software_version": self.version,
            "backend": self.backend_name,
            "channel": self.channel,
            "seed": self.protocol.seed,
            "host": platform.node(),
            "python": platform.python_version(),
            "protocol": self.protocol.resolved(),
            "plan": plan_doc(self.plan),
        }

    def run(self) -> SessionSummary:
        if not self.resume:
            self.writer.write_session(self.meta())
        else:
            self._resume_clock()
        todo = self._todo()
        for row in self.writer.rows:
            self.tally.add(row.condition_label, _result_of(row))
        self.dash.begin_session(self.protocol.name, [c.label for c in self.protocol.conditions])
        results: list[tuple[TrialInfo, TrialResult]] = []
        interrupted = False
        task = self.progress.add_task("", total=len(self.plan)) if self.progress else None
        if self.progress:
            self.progress.update(task, completed=len(self.plan) - len(todo))
        previous_label = None
        with self.sigint:
            try:
                for planned, attempt, rig_aborts in todo:
                    # the first trial of this run (a resume too) and every counterweight change
                    if previous_label is None or planned.change_counterweights:
                        self._fit_counterweights(planned)
                    previous_label = planned.condition.label
                    while True:
                        info, result = self._trial(planned, attempt, rig_aborts, task)
                        results.append((info, result))
                        self.tally.add(planned.condition.label, result)
                        self.dash.end_trial(result, self.tally.as_dict())
                        if result.reason == "operator":
                            raise Interrupted("Ctrl-C")
                        if result.outcome != "abort" or rig_aborts >= self.protocol.retry_aborted:
                            break
                        attempt += 1
                        rig_aborts += 1
                        self._recover(result)
                    if self.progress:
                        self.progress.advance(task)
            except Interrupted:
                interrupted = True
            finally:
                # interrupted: the robot stays held (HOLD, then the board's watchdog);
                # at a normal end the board is disarmed
                self.backend.close(disarm=not interrupted)
        return SessionSummary(self.dir, results, self.tally, interrupted)

    def _resume_clock(self) -> None:
        """A resumed session's clock goes on from its start and its last trial's end."""
        created = load_session(self.dir).meta.get("created")
        # no start recorded: the clock starts now, after the trials already run
        with contextlib.suppress(ValueError):
            self.clock.epoch_s = _dt.datetime.fromisoformat(str(created)).timestamp()
        for r in self.writer.rows:
            if math.isfinite(r.t_start_s) and math.isfinite(r.duration_s):
                self.clock.end_trial(r.t_start_s + r.duration_s)

    def _todo(self) -> list[tuple[PlannedTrial, int, int]]:
        """(planned trial, next attempt number, rig-fault aborts so far) still to run."""
        rows: dict[int, list] = collections.defaultdict(list)
        for r in self.writer.rows:
            rows[r.trial].append(r)
        todo = []
        for p in self.plan:
            done = sorted(rows.get(p.trial, []), key=lambda r: r.attempt)
            rig_aborts = sum(1 for r in done if r.outcome == "abort" and r.reason != "operator")
            finished = any(r.outcome != "abort" for r in done) or (
                rig_aborts > self.protocol.retry_aborted
            )
            if not finished:
                attempt = 1 + max((r.attempt for r in done), default=0)
                todo.append((p, attempt, rig_aborts))
        return todo

    def _fit_counterweights(self, planned: PlannedTrial) -> None:
        c = planned.condition
        self.operator.confirm(
            f"fit the counterweights for condition {c.index} ({c.label}): "
            f"m_c = {c.m_c_kg:g} kg at l_6 = {c.l_6_m:g} m, theta_c = {c.theta_c_rad:g} rad"
        )

    def _clear_stale_fault(self, link: Link) -> None:
        """A fault latched before this trial (on a session-long link) is the operator's to
        clear, before arming; it is not this trial's abort."""
        c = link.client
        if c.fault is None or self.backend.simulated:
            return
        self.operator.confirm(
            f"the board link has a fault ({c.fault.reason}: {c.fault.detail}); check the "
            "robot, then reset the faults"
        )
        c.reset_faults()
        c.wait_for(lambda: c.board_in(BoardStateCode.IDLE), c.confirm_timeout_s)

    def _recover(self, result: TrialResult) -> None:
        """Before repeating an aborted trial: the fault must be cleared on purpose."""
        link = self._link
        if link is None or self.backend.simulated:
            return
        self.operator.confirm(
            f"trial aborted ({result.reason}: {result.detail}); check the robot, "
            "then reset the board's faults and repeat"
        )
        link.client.reset_faults()

    # --- one trial ---------------------------------------------------------------------

    def _trial(
        self, planned: PlannedTrial, attempt: int, rig_aborts: int, task: Any
    ) -> tuple[TrialInfo, TrialResult]:
        p = self.protocol
        cond = planned.condition
        params = p.params_for(cond)
        # a repeat after a rig fault draws anew; an operator's stop does not change the draw
        seed = trial_seed(p.seed, planned.trial, rig_aborts + 1) if rig_aborts else planned.seed
        info = TrialInfo(
            trial=planned.trial,
            condition=cond.index,
            condition_label=cond.label,
            overrides=dict(cond.overrides),
            m_c_kg=cond.m_c_kg,
            l_6_m=cond.l_6_m,
            theta_c_rad=cond.theta_c_rad,
            repetition=planned.repetition,
            seed=seed,
            attempt=attempt,
        )
        path = self.writer.prepare_trial_path(planned.trial, attempt)
        software = {
            "walker_rig": self.version,
            "backend": self.backend_name,
            "channel": str(self.channel or ""),
            "host": platform.node(),
        }
        with TrialRecorder(path, info, software) as rec:
            try:
                link = self.backend.open_trial(params, seed)
            except BoardError as e:
                t = self.clock.start_trial(0.0)
                self.clock.end_trial(t)
                result = TrialResult("abort", "board_silent", 0, 0.0, 0.0, math.nan, math.nan,
                                     str(e), t_start_s=t)  # fmt: skip
                rec.event(TrialEvent(t, 0.0, "abort", result.reason, result.detail))
                rec.finish(result)
                self.writer.append_trial(info, result, trial_relpath(planned.trial, attempt))
                return info, result
            self._link = link
            self._clear_stale_fault(link)
            try:
                result = _TrialRun(self, link, rec, info, params, task).run()
            finally:
                self.backend.close_trial(link)
            # from the row's own numbers, so that a resumed session's clock is the same
            self.clock.end_trial(result.t_start_s + result.duration_s)
            rec.finish(result)
        self.writer.append_trial(info, result, trial_relpath(planned.trial, attempt))
        return info, result


class _TrialRun:
    """The walk of one trial: arm, launch, watch, end safely."""

    def __init__(self, runner: SessionRunner, link: Link, rec: TrialRecorder, info: TrialInfo,
                 params, task) -> None:  # fmt: skip
        self.r = runner
        self.link = link
        self.client = link.client
        self.clock = link.clock
        self.rec = rec
        self.info = info
        self.params = params
        self.task = task
        self.dash = runner.dash
        self.ctl = GaitController(params)
        self.mon = TrialMonitor(params, runner.protocol.success)
        self.inbox: collections.deque = collections.deque()
        # the walk is watched and recorded on the session clock; t0 and the link's own
        # times stay on the link's clock (the client and the controller live there)
        self.t0 = self.clock.now()
        self.offset = runner.clock.start_trial(self.t0)
        self.mon.t0_s = self.now()
        self._last_health = self.now()
        self._last_progress = 0.0
        self._frames_since: collections.Counter = collections.Counter()

    def now(self) -> float:
        """The session clock."""
        return self.clock.now() + self.offset

    # callbacks: they may run in the client's threads; the main loop does the work
    def _on_frame(self, direction, t, fid, data, status) -> None:
        self.rec.frame(CanFrame(t + self.offset, direction, fid, data, status))
        self._frames_since[direction, fid] += 1

    def _on_state(self, t: float, bs: BoardState, la: LegAngles) -> None:
        self.inbox.append(("state", t, bs, la))

    def _on_command(self, sent: SentCommand) -> None:
        self.inbox.append(("command", sent))

    def _on_strike(self, ev: HeelStrikeEvent) -> None:
        verdict = self.ctl.on_heel_strike(ev)  # at once: the next command is reset
        self.inbox.append(("strike", ev, verdict))

    def event(self, kind: str, reason: str = "", detail: str = "") -> None:
        t = self.clock.now()
        e = TrialEvent(t + self.offset, t - self.t0, kind, reason, detail)
        self.rec.event(e)
        self.dash.event(e)

    def run(self) -> TrialResult:
        c = self.client
        c.source = self.ctl.setpoint
        c.on_frame = self._on_frame
        c.on_state = self._on_state
        c.on_command = self._on_command
        c.on_heel_strike = self._on_strike
        self.dash.begin_trial(self.info, self.params)
        try:
            return self._walk()
        finally:
            c.source = None
            c.on_state = c.on_command = c.on_heel_strike = None
            self._drain()
            c.on_frame = None

    def _walk(self) -> TrialResult:
        c = self.client
        try:
            problem = self._arm()
        except BoardError as e:  # the client refused (a fault latched meanwhile)
            problem = (c.fault.reason if c.fault else "board_unresponsive", str(e))
        if problem is not None:
            return self._end("abort", *problem)
        try:
            self.r.sigint.on_second = c.estop
            self.r.operator.confirm(
                f"trial {self.info.trial}: place the robot on leg 1 and launch it"
            )
        except Interrupted:
            return self._end("abort", "operator", "stopped at the launch prompt")
        t_launch = self.clock.now()
        self.mon.launch(t_launch + self.offset)
        self.ctl.launch(t_launch)
        self.event("launch")
        pace = self.r.pace if self.clock.simulated else None
        wall0, sim0 = time.monotonic(), self.clock.now()
        while True:
            self.clock.sleep(MONITOR_PERIOD_S)
            if pace:
                ahead = (self.clock.now() - sim0) / pace - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
            self._drain()
            now = self.now()
            if self.r.sigint.count:
                if self.r.sigint.count >= 2:
                    self.event("estop", "operator", "second Ctrl-C")
                return self._end("abort", "operator", "Ctrl-C during the trial")
            if c.fault is not None:
                return self._end("abort", c.fault.reason, c.fault.detail)
            end = self.mon.check(now)
            if end is not None:
                kind = outcome(end.reason, self.mon.n_steps, self.r.protocol.success.min_steps)
                return self._end(kind, end.reason, end.detail)
            self._health(now)
            self._show(now)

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
        """Make the robot safe and say how the trial ended. Safe is HOLD: the stream holds
        the measured lengths (the client does so whenever it is armed without a setpoint)
        until the next trial disarms, or, after Ctrl-C, until the board's own watchdog
        takes over; never passive legs under a walker nobody holds yet."""
        c = self.client
        c.source = None
        c.set_setpoint(None)
        self.clock.sleep(0.01)  # a few HOLD commands on their way before anything else
        self._drain()
        m = self.mon
        duration = self.clock.now() - self.t0
        walk_s = m.walking_time_s()
        speed = m.distance_m / walk_s if walk_s > 0 else math.nan
        result = TrialResult(
            outcome=kind,  # type: ignore[arg-type]
            reason=reason,
            steps=m.n_steps,
            distance_m=round(m.distance_m, 6),
            duration_s=round(duration, 6),
            mean_speed_m_s=speed,
            mean_stride_m=m.mean_stride_m(),
            detail=detail,
            t_start_s=self.t0 + self.offset,
        )
        self.event("link", "", self._link_summary())
        self.event(kind, reason, detail)
        self.dash.flush()
        return result

    def _link_summary(self) -> str:
        """The trial's command jitter and rejected frames, logged with its events."""
        c = self.client
        j = c.jitter()
        rejected = collections.Counter(c.decoder.stats)
        rejected.subtract(getattr(self, "_rejected0", {}))
        bad = ", ".join(f"{k} {v}" for k, v in sorted(rejected.items()) if v) or "none"
        if j.n == 0:
            return f"no commands sent; rejected frames: {bad}"
        return (
            f"{j.n} commands, period {j.mean_period_s * 1e3:.4f} ms, error p50 "
            f"{j.p50_s * 1e3:.3f} p99 {j.p99_s * 1e3:.3f} max {j.max_s * 1e3:.3f} ms; "
            f"rejected frames: {bad}"
        )

    def _drain(self) -> None:
        inbox = self.inbox
        while inbox:
            item = inbox.popleft()
            kind = item[0]
            if kind == "state":
                _, t, bs, la = item
                s = StateSample.of(t, self.t0, bs, la, self.ctl.stance, self.offset)
                x = self.mon.on_state(s)
                self.rec.state(s)
                self.dash.state(s, x)
            elif kind == "command":
                cs = CommandSample.of(item[1], self.t0, self.offset)
                self.rec.command(cs)
                self.dash.command(cs)
            else:
                _, ev, verdict = item
                if not verdict.accepted:
                    self.event("heel_strike_ignored", verdict.reason, f"foot {ev.foot}")
                    continue
                off = self.offset
                hs, step = self.mon.on_strike(
                    ev.foot, ev.t_host_s + off, ev.t_board_s, ev.t_rx_s + off, ev.event_count
                )
                self.rec.heel_strike(hs)
                self.rec.step(step, ev.t_rx_s + off)
                self.dash.heel_strike(hs, self.mon.contact_x_m)
                self.dash.step(step, self.mon.distance_m)

    def _health(self, now: float) -> None:
        if now - self._last_health < CAN_HEALTH_PERIOD_S:
            return
        span = now - self._last_health
        rates = {f"{d}_0x{fid:03x}": n / span for (d, fid), n in self._frames_since.items()}
        self._frames_since.clear()
        self._last_health = now
        rejected = {str(k): int(v) for k, v in self.client.decoder.stats.items()}
        j = self.client.jitter()
        self.dash.can_health(now, rates, rejected, j.p99_s if math.isfinite(j.p99_s) else 0.0)

    def _show(self, now: float) -> None:
        prog = self.r.progress
        wall = time.monotonic()
        if prog is None or wall - self._last_progress < 0.2:
            return
        self._last_progress = wall
        i = self.info
        prog.update(
            self.task,
            description=(
                f"trial {i.trial} · cond {i.condition} ({i.condition_label}) rep {i.repetition}"
                f" · steps {self.mon.n_steps} · {self.mon.distance_m:.2f} m"
                f" · tally {self.r.tally.text() or '-'}"
            ),
        )


def _result_of(row) -> TrialResult:
    return TrialResult(row.outcome, row.reason, row.steps, row.distance_m, row.duration_s,
                       row.mean_speed_m_s, row.mean_stride_m, row.detail,
                       row.t_start_s)  # fmt: skip


def plan_doc(plan: list[PlannedTrial]) -> list[dict[str, int]]:
    """The plan as session.yaml keeps it: a resume checks that it plans the same."""
    return [
        {"trial": p.trial, "condition": p.condition.index, "repetition": p.repetition,
         "seed": p.seed}
        for p in plan
    ]  # fmt: skip


def resume_protocol(session_dir: Path) -> tuple[Protocol, dict[str, Any]]:
    """The protocol a session was started with, from its session.yaml."""
    session = load_session(session_dir)
    meta = session.meta
    if "protocol" not in meta:
        raise RunnerError(f"{session_dir}/session.yaml has no protocol: it is not a rig session")
    protocol = Protocol.from_resolved(meta["protocol"])
    stored = meta.get("plan")
    if stored is not None:
        now = plan_doc(plan_trials(protocol))
        if now != stored:
            raise RunnerError(
                f"{session_dir}: this software plans the session differently than the one "
                f"that started it ({meta.get('software_version')}): resume with that version"
            )
    return protocol, meta
