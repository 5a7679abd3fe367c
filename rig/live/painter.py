"""The dashboard's drawing: every record as Rerun rows, on the worker thread.

``Painter`` is what ``rig.live.dashboard.LiveDashboard``'s worker thread calls, in the
order the records came: it keeps the running trial's text, the tally chart
(``rig.live.charts``), the series batches (sent with ``send_columns``, the tracking error
among them), the walker drawn from the measured state (``rig.live.drawing``) and the CAN
health (``rig.live.health``: rates, light, table). Entity paths and timelines:
``rig/live/paths.py``.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rig.live import charts, drawing, health, paths
from rig.live.drawing import BACKGROUND, LEG_COLOURS, LEG_COLOURS_DESIRED, Pose
from rig.live.health import Health, frame_label
from rig.records import (
    CommandSample,
    HeelStrikeRecord,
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
HEALTH_MARKER_SIZE = 2.5
TALLY_SUCCESS_COLOUR = (60, 200, 90)
TALLY_INTERVAL_COLOUR = (235, 235, 235)
TALLY_GRID_COLOUR = (90, 90, 100)
TALLY_GRID_TEXT_COLOUR = (190, 190, 200)
OK_COLOUR = (40, 170, 70)
FAULT_COLOUR = (220, 40, 40)
WAITING_COLOUR = (120, 120, 130)
LIMIT_COLOUR = (150, 150, 150)
JITTER_COLOUR = (200, 200, 80)
#: The CAN light's box (view units): wide and low, so the verdict's label fits on it.
LIGHT_HALF_SIZE = (4.0, 0.6)
LIGHT_TEXT_COLOUR = (255, 255, 255)


def filled_boxes(mins: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, ...]:
    """(centres, half sizes, radii) of boxes filled by their own outline (Rerun draws a 2D
    box as its outline only): an outline half as thick as the box's narrower side, drawn
    a radius each side of edges pulled in by that radius, covers exactly mins..mins+sizes."""
    radii = np.minimum(sizes[:, 0], sizes[:, 1]) / 4.0
    half = np.maximum(sizes / 2.0 - radii[:, None], 0.0)
    return mins + sizes / 2.0, half, radii


def wilson_95(k: int, n: int) -> tuple[float, float]:
    """The rig's one Wilson interval (rig.stats), imported on first use: statsmodels takes
    seconds to import, and only the worker thread should wait for it."""
    from rig.stats import wilson_interval

    return wilson_interval(k, n, 0.95)


def tally_table(labels: list[str], tally: dict[str, tuple[int, int]]) -> str:
    """Markdown: one row per condition, numbered as the tally's bars."""
    rows = [
        "| bar | condition | ok / done | rate | 95 % Wilson |",
        "|---|---|---|---|---|",
    ]
    for k, label in enumerate(labels, 1):
        s, n = tally.get(label, (0, 0))
        rate, ci = "-", "-"
        if n:
            lo, hi = wilson_95(s, n)
            rate, ci = f"{100.0 * s / n:.0f} %", f"{100.0 * lo:.0f}-{100.0 * hi:.0f} %"
        rows.append(f"| {k} | {label} | {s} / {n} | {rate} | {ci} |")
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


class Painter:
    """Turns the records into Rerun rows (runs on the dashboard's worker thread only)."""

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
            log(
                paths.tracking(leg),
                rr.SeriesLines(colors=c, names=f"leg {leg}: l{leg} desired - measured", widths=2),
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
        jitter = "command jitter p99 (ms)"
        log(
            paths.CAN_JITTER,
            rr.SeriesLines(colors=JITTER_COLOUR, names=jitter, widths=2),
            rr.SeriesPoints(colors=JITTER_COLOUR, names=jitter, marker_sizes=HEALTH_MARKER_SIZE),
            static=True,
        )
        for path, name in (
            (paths.CAN_RATE_LOW, f"limit {health.RATE_LOW_FRACTION:g}"),
            (paths.CAN_RATE_HIGH, f"limit {health.RATE_HIGH_FRACTION:g}"),
        ):
            log(path, rr.SeriesLines(colors=LIMIT_COLOUR, names=name, widths=1), static=True)
        self.named = set()
        self._light("CAN: waiting for the first trial", WAITING_COLOUR)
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
        waiting = f"CAN: trial {info.trial}, waiting for frames"
        self._light(waiting, WAITING_COLOUR)
        self.rec.log(paths.CAN_STATUS, self.rr.TextDocument(waiting))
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

    def command(self, c: CommandSample, tracking_m: tuple[float, float] | None = None) -> None:
        host = self._host(c.t_host_s)
        k = self.step_index
        self.series[paths.length_desired(1)].add(host, c.t_trial_s, k, c.l1_d_m)
        self.series[paths.length_desired(2)].add(host, c.t_trial_s, k, c.l2_d_m)
        if tracking_m is not None:
            for leg, err_m in zip((1, 2), tracking_m, strict=True):
                self.series[paths.tracking(leg)].add(host, c.t_trial_s, k, err_m * 1e3)

    def heel_strike(self, h: HeelStrikeRecord) -> None:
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
        self.step_index = h.step_index + 1

    def step(self, step: Step, contact_x: float) -> None:
        """The step its heel strike ended: a footprint at the new contact point."""
        rr = self.rr
        self.distance_m = contact_x
        self.steps_done = step.index + 1
        self._at(self.last_host, step.t_trial_s)
        self.rec.set_time(paths.STEP, sequence=step.index)
        self.footprints.append((contact_x, step.leg))
        xs = np.array([[x, 0.0] for x, _ in self.footprints])
        self.rec.log(
            paths.FOOTPRINTS,
            rr.Points2D(
                drawing.to_view(xs),
                radii=drawing.FOOTPRINT_RADIUS_M,
                colors=[LEG_COLOURS.get(f, HIP_COLOUR) for _, f in self.footprints],
            ),
        )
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

    def can_health(self, h: Health) -> None:
        """Periodic frames' rates as fractions of the DBC's (event frames, which have no
        nominal rate, are counted in the status table), the thresholds, the rejected
        count, the jitter, the table and the light."""
        rr = self.rr
        host = self._host(h.t_host_s)
        self._at(host, self.last_trial)
        for key in sorted(h.nominal_hz):
            label = frame_label(key)
            name = f"{label} {h.nominal_hz[key]:g} Hz"
            self._scalar(f"{paths.CAN_RATE}/{paths.can_name(label)}", name, h.fraction(key))
        self.rec.log(paths.CAN_RATE_LOW, rr.Scalars(health.RATE_LOW_FRACTION))
        self.rec.log(paths.CAN_RATE_HIGH, rr.Scalars(health.RATE_HIGH_FRACTION))
        self.rec.log(paths.CAN_REJECTED, rr.Scalars(float(h.rejected_total)))
        self.rec.log(paths.CAN_JITTER, rr.Scalars(h.jitter_p99_ms))
        md = health.health_markdown(h)
        self.rec.log(paths.CAN_STATUS, rr.TextDocument(md, media_type="text/markdown"))
        v = health.verdict(h)
        self._light(v.text, OK_COLOUR if v.ok else FAULT_COLOUR)

    def _light(self, text: str, colour: tuple[int, int, int]) -> None:
        """The CAN verdict as a filled coloured box (its outline as thick as half the box)
        with the verdict's text on it."""
        rr = self.rr
        w, h = LIGHT_HALF_SIZE
        self.rec.log(
            paths.CAN_LIGHT,
            rr.Boxes2D(centers=[[0.0, 0.0]], half_sizes=[[w, h]], radii=h, colors=[colour]),
        )
        self.rec.log(
            paths.CAN_LIGHT_TEXT,
            rr.Points2D(
                [[0.0, 0.0]],
                radii=0.001,
                colors=[LIGHT_TEXT_COLOUR],
                labels=[text],
                show_labels=True,
                draw_order=50.0,
            ),
        )

    def _scalar(self, path: str, name: str, value: float) -> None:
        """One value of a CAN series, named the first time it appears; a line with a dot
        per window, so the first window shows before there is a line to draw."""
        if path not in self.named:
            self.named.add(path)
            self.rec.log(
                path,
                self.rr.SeriesLines(names=name),
                self.rr.SeriesPoints(names=name, marker_sizes=HEALTH_MARKER_SIZE),
                static=True,
            )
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
        """The chart (rig.live.charts: bars centred on their labels, Wilson whiskers) and
        the table naming the bars."""
        rr = self.rr
        chart = charts.tally_chart(self.labels, self.tally, wilson_95)
        mins, sizes = chart.bar_boxes()
        view = drawing.to_view
        centres, half, radii = filled_boxes(mins, sizes)
        self.rec.log(
            paths.TALLY_BARS,
            rr.Boxes2D(
                centers=view(centres),
                half_sizes=half,
                radii=radii,
                colors=TALLY_SUCCESS_COLOUR,
                draw_order=10.0,
            ),
        )
        self.rec.log(
            paths.TALLY_INTERVALS,
            rr.LineStrips2D(
                [view(w) for w in chart.whiskers()],
                radii=0.015,
                colors=TALLY_INTERVAL_COLOUR,
                draw_order=20.0,
            ),
        )
        self.rec.log(
            paths.TALLY_LABELS,
            rr.Points2D(
                view(chart.label_points()),
                radii=0.001,
                colors=TALLY_SUCCESS_COLOUR,
                labels=[b.label for b in chart.bars],
                show_labels=True,
            ),
        )
        lines, points, texts = chart.grid()
        frame = chart.frame()  # in the background's colour: it only holds the margins
        self.rec.log(
            paths.TALLY_GRID,
            rr.LineStrips2D(
                [view(x) for x in [*lines, frame]],
                radii=0.006,
                colors=[TALLY_GRID_COLOUR] * len(lines) + [BACKGROUND],
            ),
        )
        self.rec.log(
            paths.TALLY_GRID_LABELS,
            rr.Points2D(
                view(points),
                radii=0.001,
                colors=TALLY_GRID_TEXT_COLOUR,
                labels=texts,
                show_labels=True,
            ),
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
