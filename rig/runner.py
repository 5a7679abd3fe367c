"""The host runner: one engine that executes a protocol, trial by trial.

A protocol is plain data (``rig.protocol``), expanded into a plan (``rig.plan``). For
each planned trial the runner asks the operator to fit the counterweights (``rig.
operator``; skipped on the virtual robot and with ``--yes``), opens the trial's link,
and hands the walk to ``rig.trial.TrialRun``, which arms, streams the eq. 13
trajectory, watches the walk and ends it with an explicit outcome and reason
(``rig.records.TrialResult``):

- ``success``: min_steps reached, whatever ended the walk afterwards (the reason says);
- ``fall``: the walk ended before min_steps (step_timeout, leg_angle_limit, hip_too_low);
- ``abort``: a rig fault (board_silent, board_fault, bus_error, host_error...), or the
  operator. Aborts are not walking failures: the trial is repeated (``retry_aborted``
  times). When every attempt of a trial failed on the link itself, the link is down:
  the session stops there, with one line saying so (``RunnerError``).

Everything the trial produces is recorded into its MCAP file as it happens, and the
session index (trials.csv) is rewritten atomically after each trial, so a crash loses
at most the running trial, and ``--resume`` continues exactly where the session was:
each trial's randomness comes from its own seed (session seed, trial index, and the
number of rig-fault aborts before it), so a resumed session yields the same trials as
an uninterrupted one. One process writes a session at a time (``SessionLock``).

Ctrl-C during a trial: the board is held, the trial recorded as abort/operator, the
files finished, and the session stops (exit status 130). A second Ctrl-C e-stops. The
robot is disarmed only at a normal end, once it is held; after anything else the
stream stops and the board's own watchdog holds it.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import datetime as _dt
import math
import platform
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers.board_client import BoardError
from drivers.codec import BoardStateCode
from drivers.virtual.truth import read_truth, write_truth
from rig.backends import Backend, Link
from rig.errors import RigError
from rig.operator import Interrupted, Operator, SigInt
from rig.plan import PlannedTrial, plan_trials, trial_seed
from rig.protocol import Protocol, protocol_from_resolved
from rig.records import Tally, TrialEvent, TrialInfo, TrialResult
from rig.session import SessionError, SessionWriter, load_session, remaining, trial_relpath
from rig.trial import TrialRun, TrialSetup
from rig.trialfile import TrialRecorder

__all__ = ["Interrupted", "Operator", "RunnerError", "SessionRunner", "resume_protocol"]

#: Free space a trial needs before it starts: a walking trial records ~0.3 MB/s, so this
#: is some 14 s of walking (a trial of the paper's 8 steps takes about 5).
MIN_FREE_BYTES = 4 * 1024 * 1024
#: Aborts that say the link itself is down; a trial whose every attempt ended so stops
#: the session.
LINK_DOWN = frozenset(
    {"board_silent", "heartbeat_lost", "link_late", "bus_error", "board_unresponsive",
     "board_rebooted"}
)  # fmt: skip


class RunnerError(RigError):
    """The session cannot go on (one line: what and what to do)."""


#: What to do when every attempt of a session aborted, by the commonest reason.
ABORT_HINTS = {
    "board_silent": "the board stopped answering: check the adapter, its channel and bitrate, "
    "and the board's power; on a host that stalls, raise --silence-ms",
    "heartbeat_lost": "the board's HEARTBEAT stopped: check the link; on a host that stalls "
    "(a simulated board on a loaded machine), raise --silence-ms",
    "link_late": "the board's frames reach the host late: check the adapter and the host's "
    "load; on a host that stalls, raise --silence-ms",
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


class SessionRunner:
    def __init__(
        self,
        protocol: Protocol,
        backend: Backend,
        session_dir: Path,
        *,
        operator: Operator,
        dashboard: Any,
        progress: Any = None,
        software_version: str = "0+unknown",
        backend_name: str = "virtual",
        channel: str | None = None,
        resume: bool = False,
        pace: float | None = None,
        writer: SessionWriter | None = None,
    ) -> None:
        """``writer``: the session's writer, already holding its lock (``rig run`` takes
        it before opening the CAN interface); by default one is opened here."""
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
        self.writer = writer or SessionWriter(self.dir)
        self.plan = plan_trials(protocol)
        # in condition order, whatever order the trials run in
        self.tally = Tally.of([c.label for c in protocol.conditions])
        self.sigint = SigInt()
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
        """Run what is left of the plan. RunnerError (one line) if the session cannot go
        on; the robot is then left held, the finished trials on disk."""
        results: list[tuple[TrialInfo, TrialResult]] = []
        interrupted = finished = False
        try:
            with self.sigint:
                self._run(results)
                finished = True
        except Interrupted:
            interrupted = True
        except OSError as e:  # the session's own files
            raise RunnerError(self._cannot_write(e)) from None
        finally:
            # a normal end disarms (once the robot is held); anything else leaves it
            # held: the stream stops and the board's watchdog holds the legs
            with contextlib.suppress(Exception):
                self.backend.close(disarm=finished)
            self.writer.close()
        return SessionSummary(self.dir, results, self.tally, interrupted)

    def _run(self, results: list[tuple[TrialInfo, TrialResult]]) -> None:
        if not self.resume:
            self.writer.write_session(self.meta())
            if self.backend.simulated and not self.protocol.truth.empty:
                write_truth(self.dir, self.protocol.truth)
        else:
            self._resume_clock()
        todo = remaining(self.writer.rows, self.plan, self.protocol.retry_aborted)
        for row in self.writer.rows:
            self.tally.add(row.condition_label, _result_of(row))
        self.dash.begin_session(self.protocol.name, [c.label for c in self.protocol.conditions])
        task = self.progress.add_task("", total=len(self.plan)) if self.progress else None
        if self.progress:
            self.progress.update(task, completed=len(self.plan) - len(todo))
        previous_label = None
        for planned, attempt, rig_aborts in ((t.planned, t.attempt, t.rig_aborts) for t in todo):
            # the first trial of this run (a resume too) and every counterweight change
            if previous_label is None or planned.change_counterweights:
                self._fit_counterweights(planned)
            previous_label = planned.condition.label
            reasons = []
            while True:
                self._check_disk()
                info, result = self._trial(planned, attempt, rig_aborts, task)
                results.append((info, result))
                self.tally.add(planned.condition.label, result)
                if result.reason == "operator":
                    raise Interrupted("Ctrl-C")
                if result.outcome != "abort":
                    break
                reasons.append(result.reason)
                if rig_aborts >= self.protocol.retry_aborted:
                    self._stop_if_link_down(planned, reasons, result)
                    break
                attempt += 1
                rig_aborts += 1
                self._recover(result)
            if self.progress:
                self.progress.advance(task)

    def _stop_if_link_down(self, planned: PlannedTrial, reasons: list[str],
                           last: TrialResult) -> None:  # fmt: skip
        """Every attempt of this trial failed on the link itself: the next trials would
        too. Stop, with what happened and how to go on."""
        if self.backend.simulated or not reasons or not set(reasons) <= LINK_DOWN:
            return
        counted = ", ".join(f"{k} x{n}" for k, n in collections.Counter(reasons).most_common())
        raise RunnerError(
            f"the board link is down: trial {planned.trial} aborted {len(reasons)} "
            f"time{'s' if len(reasons) != 1 else ''} ({counted}; last: {last.detail}); check "
            f"the adapter, the board's power and the wiring, then rig run --resume {self.dir}"
        )

    def _check_disk(self) -> None:
        try:
            free = shutil.disk_usage(self.dir).free
        except OSError as e:
            raise RunnerError(self._cannot_write(e)) from None
        if free < MIN_FREE_BYTES:
            raise RunnerError(
                f"{self.dir}: only {free / 2**20:.1f} MiB free on its disk (a trial needs "
                f"{MIN_FREE_BYTES / 2**20:.0f} MiB): free some space, then "
                f"rig run --resume {self.dir}"
            )

    def _cannot_write(self, e: OSError) -> str:
        return (
            f"cannot write the session in {self.dir} ({e.strerror or e}); the finished "
            f"trials are kept: fix that, then rig run --resume {self.dir}"
        )

    def _resume_clock(self) -> None:
        """A resumed session's clock goes on from its start and its last trial's end."""
        created = load_session(self.dir).meta.get("created")
        # no start recorded: the clock starts now, after the trials already run
        with contextlib.suppress(ValueError):
            self.clock.epoch_s = _dt.datetime.fromisoformat(str(created)).timestamp()
        for r in self.writer.rows:
            if math.isfinite(r.t_start_s) and math.isfinite(r.duration_s):
                self.clock.end_trial(r.t_start_s + r.duration_s)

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
        c = link.client
        c.reset_faults()
        # the repeat's ARM must meet the board's answer, not the FAULT or E-STOP it
        # reported before the reset (that would abort the repeat at once)
        c.wait_for(c.settled, c.confirm_timeout_s + 0.1)

    # --- one trial ---------------------------------------------------------------------

    def _trial(
        self, planned: PlannedTrial, attempt: int, rig_aborts: int, task: Any
    ) -> tuple[TrialInfo, TrialResult]:
        """Run one attempt and record its row. OSError only for the session's own files
        (the trial's file, trials.csv): the session cannot go on."""
        p = self.protocol
        cond = planned.condition
        params = p.params_for(cond)
        # a repeat after a rig fault draws anew; an operator's stop does not change the draw
        seed = trial_seed(p.seed, planned.trial, rig_aborts + 1) if rig_aborts else planned.seed
        info = TrialInfo.of(planned, seed, attempt)
        try:
            path = self.writer.prepare_trial_path(planned.trial, attempt)
        except SessionError as e:
            raise RunnerError(str(e)) from None
        software = {
            "walker_rig": self.version,
            "backend": self.backend_name,
            "channel": str(self.channel or ""),
            "host": platform.node(),
        }
        with TrialRecorder(path, software) as rec:
            sinks = [rec, self.dash]
            for sink in sinks:
                sink.begin(info, params)
            result = self._attempt(rec, sinks, info, params, task)
            for sink in sinks:
                sink.end(result)
            if rec.error is not None and result.reason != "host_error":
                # the walk ended by itself, but its file is incomplete: say so in the row
                result = _with_detail(result, f"recording stopped: {rec.error}")
        self.writer.append_trial(info, result, trial_relpath(planned.trial, attempt))
        # from the row's own numbers, so that a resumed session's clock is the same
        self.clock.end_trial(result.t_start_s + result.duration_s)
        return info, result

    def _attempt(self, rec: TrialRecorder, sinks: list, info: TrialInfo, params,
                 task: Any) -> TrialResult:  # fmt: skip
        try:
            link = self.backend.open_trial(params, info.seed)
        except BoardError as e:
            t = self.clock.start_trial(0.0)
            result = TrialResult.abort(e.reason, str(e), t_start_s=t)
            for sink in sinks:
                sink.event(TrialEvent(t, 0.0, "abort", result.reason, result.detail))
            return result
        self._link = link
        try:
            self._clear_stale_fault(link)
            setup = TrialSetup(
                success=self.protocol.success,
                operator=self.operator,
                sigint=self.sigint,
                recorder=rec,
                sinks=sinks,
                offset_s=self.clock.start_trial(link.clock.now()),
                pace=self.pace,
                describe=self._describer(task),
            )
            return TrialRun(link, info, params, setup).run()
        finally:
            with contextlib.suppress(Exception):
                self.backend.close_trial(link)

    def _describer(self, task: Any) -> Callable[[str], None] | None:
        if self.progress is None:
            return None

        def describe(text: str) -> None:
            self.progress.update(task, description=f"{text} · tally {self.tally.text() or '-'}")

        return describe


def _with_detail(result: TrialResult, more: str) -> TrialResult:
    detail = f"{result.detail}; {more}" if result.detail else more
    return dataclasses.replace(result, detail=detail)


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
    protocol = protocol_from_resolved(meta["protocol"])
    stored = meta.get("plan")
    if stored is not None:
        now = plan_doc(plan_trials(protocol))
        if now != stored:
            raise RunnerError(
                f"{session_dir}: this software plans the session differently than the one "
                f"that started it ({meta.get('software_version')}): resume with that version"
            )
    truth = read_truth(session_dir)
    if not truth.empty:
        protocol = dataclasses.replace(protocol, truth=truth)
    return protocol, meta
