"""The live Rerun dashboard of a session: a ``TrialSink`` that shows the walk.

The runner (and ``rig replay``) give it each trial's records through the ``TrialSink``
calls (``rig.records``); it derives what the records do not say directly (the contact
point, ``rig.contact``; the CAN health, ``rig.live.health``; the tally) and hands all of
it to its worker thread, which draws (``rig.live.painter``). The control loop calls
``state`` and ``command`` at up to 1 kHz, so those calls only decimate (by the samples'
own host time, so lockstep and replay give the same rows) and append to a queue: a few
microseconds. A worker thread drains the queue every
``flush_period_s`` of wall time, sends the series in batches with ``send_columns`` and
draws the walker at ``display_rate_hz``. Everything Rerun sees comes from that one thread,
in the order of the calls. Entity paths and timelines: rig/live/paths.py.

The dashboard never stops a session. A value that cannot work (a serve port in use) is a
``SinkError`` from the constructor, before anything starts. Anything else that fails, at
the start (the viewer cannot be spawned, a sink, the blueprint: any exception from Rerun)
or later (the worker, a sink, a viewer process that exits), prints one line on stderr
("dashboard off: ..." or "dashboard stopped: ...; the session goes on without it; use
--rerun ..."), stops every process the dashboard started, turns ``enabled`` False and
makes every later call a no-op; ``flush`` and ``close`` never raise. With
``required=True`` (``rig replay``, which has nothing else to do) a failure at the start
raises ``DashboardError`` instead, and one later on is only recorded in ``stopped``.

Rerun runs in strict mode on the dashboard's calls, so a misuse of its API raises (and
stops the dashboard, in one line) instead of warning at every call.
"""

from __future__ import annotations

import collections
import contextlib
import math
import sys
import threading
import time
import uuid
from typing import Any

from rig.contact import ContactTracker
from rig.live.health import CanHealth
from rig.live.painter import Painter
from rig.live.sinks import (
    DashboardError,
    OpenSinks,
    SinkSpec,
    alternatives,
    check_sinks,
    import_rerun,
)
from rig.live.viewer import STOP_TIMEOUT_S
from rig.records import (
    CanFrame,
    CommandSample,
    HeelStrikeRecord,
    StateSample,
    Step,
    Tally,
    TrialEvent,
    TrialInfo,
    TrialResult,
)
from sim_model.params import WalkerParams


class _Binner:
    """Keeps the first sample of every 1/rate bin of data time."""

    def __init__(self, rate_hz: float):
        self.rate = rate_hz
        self.last = -(2**62)

    def keep(self, t: float) -> bool:
        if self.rate <= 0.0 or math.isinf(self.rate):
            return True
        k = math.floor(t * self.rate + 1e-6)
        if k == self.last:
            return False
        self.last = k
        return True


def tracking_error_m(c: CommandSample, s: StateSample | None) -> tuple[float, float] | None:
    """(l1, l2) desired minus measured (m): how far each leg is from its command; None
    before the trial's first state."""
    if s is None:
        return None
    return c.l1_d_m - s.l1_m, c.l2_d_m - s.l2_m


class LiveDashboard:
    """Feeds one Rerun recording per session; with ``SinkSpec.off()`` every call is a no-op.

    ``enabled`` is whether calls go anywhere: False when off, and once the dashboard has
    stopped after a failure (see ``stopped``)."""

    def __init__(
        self,
        sinks: SinkSpec,
        display_rate_hz: float = 30.0,
        series_rate_hz: float = 200.0,
        application_id: str = "walker-rig",
        *,
        flush_period_s: float = 0.05,
        track_length_m: float = 4.0,
        recording_id: str | None = None,
        required: bool = False,
    ):
        self.sinks = sinks
        self.enabled = sinks.enabled
        self.track_length_m = track_length_m
        # derived views of the records, kept whether or not anything is shown
        self._tally = Tally()
        self._info: TrialInfo | None = None
        self._contact = ContactTracker(WalkerParams().R_m)
        self._last_state: StateSample | None = None
        self._health = CanHealth()
        self._health_lock = threading.Lock()
        self.required = required
        self._closed = False
        self._started = False
        self.stopped: str | None = None
        """Why the dashboard stopped after a failure (None while it works or when off)."""
        self._fail_lock = threading.Lock()
        self._open = OpenSinks()
        self._rec: Any = None
        self._reaper: threading.Thread | None = None
        if not self.enabled:
            return
        check_sinks(sinks)  # SinkError: nothing started
        try:
            self._start(application_id, recording_id, track_length_m)
            self._series_bin = _Binner(series_rate_hz)
            self._command_bin = _Binner(series_rate_hz)
            self._display_bin = _Binner(display_rate_hz)
            self._queue: collections.deque = collections.deque()
            self._flush_period_s = flush_period_s
            self._wake = threading.Event()
            self._stop = False
            self._painter = Painter(self._rec, track_length_m)
            self._thread = threading.Thread(target=self._run, name="rerun-dashboard", daemon=True)
            self._thread.start()
        except BaseException as e:
            self._abandon()
            if not isinstance(e, Exception):
                raise
            if isinstance(e, DashboardError):
                err = e
            else:
                err = DashboardError("Rerun failed to start", _reason(e), alternatives(sinks))
            self.enabled = False
            self.stopped = f"{err.what} ({err.reason})"
            if required:
                raise err from None
            print(
                f"dashboard off: {self.stopped}; the session goes on without it; use {err.instead}",
                file=sys.stderr,
                flush=True,
            )
            return
        self._started = True

    def _start(self, application_id: str, recording_id: str | None, track_length_m: float):
        """Rerun's recording, its sinks (processes started for them in ``self._open``)
        and the blueprint."""
        from rig.live.sinks import open_sinks, preflight

        preflight(self.sinks)  # e.g. no display for a viewer: before importing Rerun
        rr = import_rerun()
        with _strict():
            from rig.live.blueprint import make_blueprint

            self._rr = rr
            rid = recording_id or str(uuid.uuid4())
            self._rec = rr.RecordingStream(application_id, recording_id=rid)
            self._rec.set_log_tick_enabled(False)
            self._rec.set_log_time_enabled(False)
            open_sinks(self.sinks, rr, into=self._open)
            bp = make_blueprint(track_length_m)
            self._rec.set_sinks(*self._open.sinks)
            # sent as data (not as set_sinks' default), so it also replaces the blueprint a
            # viewer still holds from an earlier session, and lands in saved .rrd files
            self._rec.send_blueprint(bp, make_active=True, make_default=True)

    def _abandon(self) -> None:
        """After a failed start: stop the processes, close what Rerun opened."""
        self._open.close(keep_viewer=False)
        rec, self._rec = self._rec, None
        if rec is not None:
            with contextlib.suppress(Exception):  # nothing more to release
                rec.disconnect()

    @property
    def web_url(self) -> str | None:
        """The web viewer's address when serving with a web port."""
        return self._open.web_url if self.enabled else None

    # --- the runner's calls -------------------------------------------------------------

    def begin_session(self, name: str, condition_labels: list[str]) -> None:
        """A session starts: its name, and its conditions in order (the tally's bars)."""
        self._tally = Tally.of(list(condition_labels))
        if self.enabled:
            self._queue.append(("begin_session", name, list(condition_labels)))

    # --- a TrialSink (rig.records): the trial loop's and the replay's calls ---------------

    def begin(self, info: TrialInfo, params: WalkerParams) -> None:
        self._info = info
        self._contact = ContactTracker(params.R_m)
        self._last_state = None
        with self._health_lock:
            self._health.restart()
        if self.enabled:
            self._series_bin.last = self._command_bin.last = self._display_bin.last = -(2**62)
            self._queue.append(("begin_trial", info, params))

    def state(self, s: StateSample) -> None:
        x = self._contact.state(s)  # every state rolls the foot, drawn or not
        self._last_state = s  # what the next command is computed from
        if not self.enabled:
            return
        series = self._series_bin.keep(s.t_host_s)
        draw = self._display_bin.keep(s.t_host_s)
        if series or draw:
            self._queue.append(("state", s, x, series, draw))

    def command(self, c: CommandSample) -> None:
        """Decimated; each kept command carries its tracking error against the state it
        was computed from (the last one before it), not against a decimated one."""
        if self.enabled and self._command_bin.keep(c.t_host_s):
            self._queue.append(("command", c, tracking_error_m(c, self._last_state)))

    def heel_strike(self, h: HeelStrikeRecord) -> None:
        if self.enabled:
            self._queue.append(("heel_strike", h))

    def step(self, step: Step) -> None:
        x = self._contact.strike(step.leg, step.stride_m)
        if self.enabled:
            self._queue.append(("step", step, x))

    def event(self, e: TrialEvent) -> None:
        if self.enabled:
            self._queue.append(("event", e))

    def frame(self, f: CanFrame) -> None:
        """From the CAN threads too: counted into the health windows under a lock."""
        if not self.enabled:
            return
        with self._health_lock:
            h = self._health.add(f)
        if h is not None:
            self._queue.append(("can_health", h))

    def end(self, result: TrialResult) -> None:
        self._tally.add(self._info.condition_label if self._info else "", result)
        if self.enabled:
            self._queue.append(("end_trial", result, self._tally.as_dict()))

    def flush(self, timeout_s: float = 10.0) -> None:
        """Wait until everything called so far has reached the sinks (never raises)."""
        if not self.enabled or self._closed:
            return
        try:
            done = threading.Event()
            self._queue.append(("barrier", done))
            self._wake.set()
            t_end = time.monotonic() + timeout_s
            while not done.wait(0.02):
                if not self.enabled:
                    return
                if not self._thread.is_alive():
                    self._fail("its worker thread ended")
                    return
                if time.monotonic() > t_end:
                    break  # a slow sink: go on, the rows still arrive later
            with _strict():
                self._rec.flush(timeout_sec=timeout_s)
        except Exception as e:  # noqa: BLE001 (the control loop must go on)
            self._fail(_reason(e))

    def close(self) -> None:
        """Flush, stop the worker and close the sinks (a served viewer loses the server; a
        spawned viewer stays up, unless the dashboard failed).

        Never raises; after a failure it only releases what is still open."""
        if not self._started or self._closed:
            return
        self.flush()
        self._closed = True
        self._stop = True
        self._wake.set()
        self._thread.join(timeout=10.0)
        if self.stopped is None:
            try:
                with _strict():
                    self._rec.flush(timeout_sec=10.0)
            except Exception as e:  # noqa: BLE001 (closing must not stop the caller either)
                self._fail(_reason(e))
        try:
            self._rec.disconnect()
        except Exception as e:  # noqa: BLE001
            self._fail(_reason(e))
        if self._reaper is not None:
            self._reaper.join(timeout=2 * STOP_TIMEOUT_S + 1.0)
        self._open.close(keep_viewer=self.stopped is None)

    def _fail(self, reason: str) -> None:
        """Stop the dashboard: say it once, stop the processes it started (reaped by a
        thread of their own: the caller may be the control loop) and make every later
        call a no-op."""
        with self._fail_lock:
            if self.stopped is not None:
                return
            self.stopped = reason
            self.enabled = False
        if self._started:
            self._queue.clear()
            self._wake.set()
        self._open.terminate()
        self._reaper = threading.Thread(
            target=self._open.close, kwargs={"keep_viewer": False}, name="rerun-dashboard-stop",
            daemon=True,
        )  # fmt: skip
        self._reaper.start()
        if not self.required:
            print(
                f"dashboard stopped: {reason}; the session goes on without it; "
                f"use {alternatives(self.sinks)}",
                file=sys.stderr,
                flush=True,
            )

    def __enter__(self) -> LiveDashboard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the worker ---------------------------------------------------------------------

    def _run(self) -> None:
        try:
            with _strict():
                while self.enabled:
                    self._wake.wait(self._flush_period_s)
                    self._wake.clear()
                    self._drain()
                    gone = self._open.exited()
                    if gone is not None:
                        self._fail(gone)
                        return
                    if self._stop and not self._queue:
                        return
        except BaseException as e:  # noqa: BLE001 (the session goes on without the dashboard)
            self._fail(_reason(e))

    def _drain(self) -> None:
        p = self._painter
        q = self._queue
        while q:
            item = q.popleft()
            kind = item[0]
            if kind == "barrier":
                p.send_series()
                item[1].set()
            else:
                getattr(p, kind)(*item[1:])
        p.send_series()


def _strict() -> Any:
    """Rerun in strict mode for the calls in this block (this thread only): a misuse of
    its API raises instead of warning."""
    from rerun.error_utils import catch_and_log_exceptions

    return catch_and_log_exceptions(context="walker-rig dashboard", strict=True)


def _reason(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__
