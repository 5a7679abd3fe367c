"""The live Rerun dashboard of a session: what the runner calls as a trial runs.

The control loop calls ``state`` and ``command`` at up to 1 kHz, so those calls only
decimate (by the samples' own host time, so lockstep and replay give the same rows) and
append to a queue: a few microseconds. A worker thread drains the queue every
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
import functools
import math
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rig.live import drawing, paths
from rig.live.drawing import LEG_COLOURS, LEG_COLOURS_DESIRED, Pose
from rig.live.sinks import (
    STOP_TIMEOUT_S,
    DashboardError,
    OpenSinks,
    SinkSpec,
    alternatives,
    check_sinks,
    import_rerun,
)
from rig.records import (
    CommandSample,
    HeelStrike,
    StateSample,
    Step,
    TrialEvent,
    TrialInfo,
    TrialResult,
)
from sim_model.params import WalkerParams

HIP_COLOUR = (230, 230, 230)
GROUND_COLOUR = (140, 140, 140)
STRIKE_MARKER_SIZE = 5.0
TALLY_FINISHED_COLOUR = (110, 110, 120)
TALLY_SUCCESS_COLOUR = (60, 200, 90)


@functools.lru_cache(maxsize=256)
def frame_label(key: str) -> str:
    """A CAN rate key ``rx_0x160`` as ``rx BOARD_STATE`` (the DBC's frame name)."""
    direction, _, fid = key.partition("_")
    try:
        from drivers.codec import default_codec

        name = default_codec().database.get_message_by_frame_id(int(fid, 16)).name
    except Exception:  # noqa: BLE001 (an unknown id keeps its number)
        return key.replace("_", " ", 1) if fid else key
    return f"{direction} {name}"


def tally_table(labels: list[str], tally: dict[str, tuple[int, int]]) -> str:
    """Markdown: one row per condition, numbered as the tally's bars."""
    rows = ["| bar | condition | ok / done | rate |", "|---|---|---|---|"]
    for k, label in enumerate(labels, 1):
        s, n = tally.get(label, (0, 0))
        rate = f"{100.0 * s / n:.0f} %" if n else "-"
        rows.append(f"| {k} | {label} | {s} / {n} | {rate} |")
    return "\n".join(rows)


@dataclass
class _Series:
    """Columns of one batch for one entity (host time, trial time, step, value)."""

    host: list[float] = field(default_factory=list)
    trial: list[float] = field(default_factory=list)
    step: list[int] = field(default_factory=list)
    value: list[float] = field(default_factory=list)

    def add(self, host: float, trial: float, step: int, value: float) -> None:
        self.host.append(host)
        self.trial.append(trial)
        self.step.append(step)
        self.value.append(value)

    def clear(self) -> None:
        self.host.clear()
        self.trial.clear()
        self.step.clear()
        self.value.clear()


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
            self._painter = _Painter(self._rec, track_length_m)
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
        if self.enabled:
            self._queue.append(("begin_session", name, list(condition_labels)))

    def begin_trial(self, info: TrialInfo, params: WalkerParams) -> None:
        if self.enabled:
            self._series_bin.last = self._command_bin.last = self._display_bin.last = -(2**62)
            self._queue.append(("begin_trial", info, params))

    def state(self, s: StateSample, stance_contact_x_m: float) -> None:
        if not self.enabled:
            return
        series = self._series_bin.keep(s.t_host_s)
        draw = self._display_bin.keep(s.t_host_s)
        if series or draw:
            self._queue.append(("state", s, stance_contact_x_m, series, draw))

    def command(self, c: CommandSample) -> None:
        if self.enabled and self._command_bin.keep(c.t_host_s):
            self._queue.append(("command", c))

    def heel_strike(self, h: HeelStrike, contact_x_m: float) -> None:
        if self.enabled:
            self._queue.append(("heel_strike", h, contact_x_m))

    def step(self, step: Step, distance_m: float) -> None:
        if self.enabled:
            self._queue.append(("step", step, distance_m))

    def event(self, e: TrialEvent) -> None:
        if self.enabled:
            self._queue.append(("event", e))

    def can_health(
        self,
        t_host_s: float,
        frame_rates_hz: dict[str, float],
        rejected: dict[str, int],
        jitter_p99_s: float,
    ) -> None:
        if self.enabled:
            item = ("can_health", t_host_s, dict(frame_rates_hz), dict(rejected), jitter_p99_s)
            self._queue.append(item)

    def end_trial(self, result: TrialResult, tally: dict[str, tuple[int, int]]) -> None:
        if self.enabled:
            self._queue.append(("end_trial", result, dict(tally)))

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


class _Painter:
    """Turns the runner's records into Rerun rows (runs on the worker thread only)."""

    def __init__(self, rec: Any, track_length_m: float):
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.track_length_m = track_length_m
        self.t0: float | None = None
        self.labels: list[str] = []
        self.session = ""
        self.info: TrialInfo | None = None
        self.params = WalkerParams()
        self.step_index = 0
        self.distance_m = 0.0
        self.outcome = "waiting"
        self.tally: dict[str, tuple[int, int]] = {}
        self.footprints: list[tuple[float, int]] = []
        self.last_state: StateSample | None = None
        self.steps_done = 0
        self.last_host = 0.0
        self.last_trial = 0.0
        self.series: dict[str, _Series] = collections.defaultdict(_Series)
        self.named: set[str] = set()
        """The CAN entities given a series name so far."""

    # --- time ---------------------------------------------------------------------------

    def _host(self, t_host_s: float) -> float:
        if self.t0 is None:
            self.t0 = t_host_s
        return t_host_s - self.t0

    def _at(self, host: float, trial: float) -> None:
        self.rec.set_time(paths.HOST_TIME, duration=host)
        self.rec.set_time(paths.TRIAL_TIME, duration=trial)
        self.rec.set_time(paths.STEP, sequence=self.step_index)

    # --- records ------------------------------------------------------------------------

    def begin_session(self, name: str, labels: list[str]) -> None:
        rr = self.rr
        self.session, self.labels = name, labels
        self.tally = {}
        self.t0 = None
        self._at(0.0, 0.0)  # never log without a time: timeless rows would shadow the rest
        log = self.rec.log
        log(
            paths.GROUND,
            rr.LineStrips2D(
                [drawing.to_view(drawing.ground_line(self.track_length_m))],
                radii=0.01,
                colors=[GROUND_COLOUR],
            ),
            static=True,
        )
        for leg in (1, 2):
            c, cd = LEG_COLOURS[leg], LEG_COLOURS_DESIRED[leg]
            log(
                paths.angle(leg),
                rr.SeriesLines(colors=c, names=f"leg {leg}: theta{leg}", widths=2.5),
                static=True,
            )
            log(
                paths.length(leg),
                rr.SeriesLines(colors=c, names=f"leg {leg}: l{leg} measured", widths=2.5),
                static=True,
            )
            log(
                paths.length_desired(leg),
                rr.SeriesLines(colors=cd, names=f"leg {leg}: l{leg} desired", widths=1.5),
                static=True,
            )
        for path in (paths.ANGLE_STRIKES, paths.LENGTH_STRIKES):
            log(
                path,
                rr.SeriesPoints(
                    names="heel strike", markers="diamond", marker_sizes=STRIKE_MARKER_SIZE
                ),
                static=True,
            )
        log(paths.CAN_JITTER, rr.SeriesLines(names="command jitter p99 (ms)"), static=True)
        self.named = set()
        if labels:
            self._tally_bars()
        self._status()

    def begin_trial(self, info: TrialInfo, params: WalkerParams) -> None:
        self.send_series()
        self.info, self.params = info, params
        self.step_index, self.distance_m, self.outcome = 0, 0.0, "running"
        self.steps_done = 0
        self.footprints = []
        self.last_state = None
        self.rec.set_time(paths.TRIAL_TIME, duration=0.0)
        self.rec.set_time(paths.STEP, sequence=0)
        self.rec.set_time(paths.HOST_TIME, duration=self.last_host)
        for path in (paths.FOOTPRINTS, paths.leg_counterweight(1), paths.leg_counterweight(2)):
            self.rec.log(path, self.rr.Clear(recursive=False))
        self._status()

    def state(self, s: StateSample, contact_x: float, series: bool, draw: bool) -> None:
        host = self._host(s.t_host_s)
        self.last_host, self.last_trial, self.last_state = host, s.t_trial_s, s
        if series:
            k = self.step_index
            self.series[paths.angle(1)].add(host, s.t_trial_s, k, s.theta1_rad)
            self.series[paths.angle(2)].add(host, s.t_trial_s, k, s.theta2_rad)
            self.series[paths.length(1)].add(host, s.t_trial_s, k, s.l1_m)
            self.series[paths.length(2)].add(host, s.t_trial_s, k, s.l2_m)
        if draw:
            self._at(host, s.t_trial_s)
            self._draw(s, contact_x)

    def command(self, c: CommandSample) -> None:
        host = self._host(c.t_host_s)
        k = self.step_index
        self.series[paths.length_desired(1)].add(host, c.t_trial_s, k, c.l1_d_m)
        self.series[paths.length_desired(2)].add(host, c.t_trial_s, k, c.l2_d_m)

    def heel_strike(self, h: HeelStrike, contact_x: float) -> None:
        rr = self.rr
        host = self._host(h.t_board_host_s if math.isfinite(h.t_board_host_s) else h.t_host_s)
        self.step_index = h.step_index
        self._at(host, h.t_trial_s)
        s = self.last_state
        theta = (s.theta1_rad if h.foot == 1 else s.theta2_rad) if s else 0.0
        length = (s.l1_m if h.foot == 1 else s.l2_m) if s else 0.0
        colour = LEG_COLOURS.get(h.foot, HIP_COLOUR)
        self.rec.log(paths.ANGLE_STRIKES, rr.Scalars(theta), rr.SeriesPoints(colors=colour))
        self.rec.log(paths.LENGTH_STRIKES, rr.Scalars(length), rr.SeriesPoints(colors=colour))
        self.footprints.append((contact_x, h.foot))
        xs = np.array([[x, 0.0] for x, _ in self.footprints])
        self.rec.log(
            paths.FOOTPRINTS,
            rr.Points2D(
                drawing.to_view(xs),
                radii=drawing.FOOTPRINT_RADIUS_M,
                colors=[LEG_COLOURS.get(f, HIP_COLOUR) for _, f in self.footprints],
            ),
        )
        self.step_index = h.step_index + 1

    def step(self, step: Step, distance_m: float) -> None:
        self.distance_m = distance_m
        self.steps_done = step.index + 1
        self._at(self.last_host, step.t_trial_s)
        self.rec.set_time(paths.STEP, sequence=step.index)
        self._status()

    def event(self, e: TrialEvent) -> None:
        host = self._host(e.t_host_s)
        self._at(host, e.t_trial_s)
        text = e.kind + (f": {e.reason}" if e.reason else "")
        text += f" ({e.detail})" if e.detail else ""
        level = "WARN" if e.kind in ("fall", "abort", "fault") else "INFO"
        self.rec.log(paths.EVENTS, self.rr.TextLog(text, level=level))
        if e.kind in ("success", "fall", "abort"):
            self.outcome = e.kind
            self._status()

    def can_health(
        self, t_host_s: float, rates: dict[str, float], rejected: dict[str, int], jitter: float
    ) -> None:
        rr = self.rr
        host = self._host(t_host_s)
        self._at(host, self.last_trial)
        for key, v in rates.items():
            label = frame_label(key)
            self._scalar(f"{paths.CAN_RATE}/{paths.can_name(label)}", label, v)
        for reason, v in rejected.items():
            self._scalar(f"{paths.CAN_REJECTED}/{paths.can_name(reason)}", f"rejected: {reason}", v)
        self.rec.log(paths.CAN_JITTER, rr.Scalars(jitter * 1e3))

    def _scalar(self, path: str, name: str, value: float) -> None:
        """One value of a CAN series, named in the legend the first time it appears."""
        if path not in self.named:
            self.named.add(path)
            self.rec.log(path, self.rr.SeriesLines(names=name), static=True)
        self.rec.log(path, self.rr.Scalars(value))

    def end_trial(self, result: TrialResult, tally: dict[str, tuple[int, int]]) -> None:
        self.send_series()
        self.outcome = f"{result.outcome} ({result.reason})" if result.reason else result.outcome
        self.distance_m = result.distance_m
        self.steps_done = result.steps
        self.tally = tally
        self.labels = self.labels + [k for k in tally if k not in self.labels]
        self._at(self.last_host, self.last_trial)
        self._tally_bars()
        self._status()

    # --- drawing and text ---------------------------------------------------------------

    def _draw(self, s: StateSample, contact_x: float) -> None:
        rr = self.rr
        d = drawing.draw_walker(self.params, Pose.of(s), contact_x)
        for leg, ld in d.legs.items():
            strips = [ld.tube, ld.telescope, ld.foot]
            radii = [drawing.TUBE_RADIUS_M, drawing.TELESCOPE_RADIUS_M, drawing.FOOT_RADIUS_M]
            if ld.arm is not None:
                strips.append(ld.arm)
                radii.append(drawing.ARM_RADIUS_M)
            self.rec.log(
                paths.leg_lines(leg),
                rr.LineStrips2D(
                    [drawing.to_view(x) for x in strips],
                    radii=radii,
                    colors=LEG_COLOURS[leg],
                    draw_order=20.0 if leg == s.stance_leg else 10.0,
                ),
            )
            if ld.mass is not None:
                self.rec.log(
                    paths.leg_counterweight(leg),
                    rr.Points2D(
                        drawing.to_view(ld.mass[None, :]),
                        radii=ld.mass_radius_m,
                        colors=LEG_COLOURS[leg],
                        draw_order=30.0,
                    ),
                )
        self.rec.log(
            paths.HIP,
            rr.Points2D(
                drawing.to_view(d.hip[None, :]),
                radii=drawing.HIP_RADIUS_M,
                colors=HIP_COLOUR,
                draw_order=40.0,
            ),
        )

    def _status(self) -> None:
        """Markdown: the running trial first (what the operator looks for), then the tally."""
        info = self.info
        lines = []
        if info is not None:
            lines.append(
                f"**Trial {info.trial}**: steps **{self.steps_done}**, "
                f"distance **{self.distance_m:.2f} m**, outcome **{self.outcome}**"
            )
            lines.append(
                f"condition {info.condition} *{info.condition_label}*, repetition "
                f"{info.repetition}, attempt {info.attempt}: m_c = {info.m_c_kg:g} kg, "
                f"l_6 = {info.l_6_m:g} m, theta_c = {info.theta_c_rad:g} rad"
            )
        else:
            lines.append(f"**{self.session or 'session'}**: waiting for the first trial")
        lines.append(f"session *{self.session}*")
        text = "\n\n".join(lines)
        self.rec.log(paths.STATUS, self.rr.TextDocument(text, media_type="text/markdown"))

    def _tally_bars(self) -> None:
        """Bars at x = 1..N (the conditions in session order) and the table naming them."""
        rr = self.rr
        fin = np.array([self.tally.get(k, (0, 0))[1] for k in self.labels], dtype=np.float64)
        suc = np.array([self.tally.get(k, (0, 0))[0] for k in self.labels], dtype=np.float64)
        x = np.arange(1, len(self.labels) + 1, dtype=np.float64)
        self.rec.log(
            paths.TALLY_FINISHED,
            rr.BarChart(fin, color=TALLY_FINISHED_COLOUR, abscissa=x, widths=0.8),
        )
        self.rec.log(
            paths.TALLY_SUCCESSES,
            rr.BarChart(suc, color=TALLY_SUCCESS_COLOUR, abscissa=x, widths=0.5),
        )
        table = tally_table(self.labels, self.tally)
        self.rec.log(paths.TALLY_TABLE, rr.TextDocument(table, media_type="text/markdown"))

    def send_series(self) -> None:
        rr = self.rr
        for path, ser in self.series.items():
            if not ser.host:
                continue
            self.rec.send_columns(
                path,
                indexes=[
                    rr.TimeColumn(paths.HOST_TIME, duration=np.asarray(ser.host)),
                    rr.TimeColumn(paths.TRIAL_TIME, duration=np.asarray(ser.trial)),
                    rr.TimeColumn(paths.STEP, sequence=np.asarray(ser.step, dtype=np.int64)),
                ],
                columns=rr.Scalars.columns(scalars=np.asarray(ser.value)),
            )
            ser.clear()
