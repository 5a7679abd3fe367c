"""The dashboard's layout, made in code so every viewer opens on the same views.

Top: the walker on the whole 4 m track (a fixed wide view: the walker's progress along
the track is part of what the operator watches). Middle: leg angles, leg lengths
(measured and desired) and the tracking error over the last few seconds, with heel-strike
markers. Bottom: the running trial's text and events; the success rate per condition with
its Wilson interval; the CAN verdict (green OK, red FAULT) with its table; the frame rates
against the DBC's and the command jitter, on fixed axes. Legends are off: they covered the
data; the walker's view name says the legs' colours, and the CAN table every rate's name
and number.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from rig.live import health, paths
from rig.live.drawing import BACKGROUND

#: The series views show this much of the past (s), following the present.
WINDOW_S = 3.0
#: The CAN health views show more of it: a window is one point every 0.5 s.
HEALTH_WINDOW_S = 20.0
#: Fixed y ranges, so a healthy (flat) series still has readable ticks: rates as a
#: fraction of the DBC's, jitter in ms (the board holds after 20 ms without a command).
RATE_AXIS = (0.0, 1.3)
JITTER_AXIS_MS = (0.0, 2.0)


def _window(seconds: float = WINDOW_S) -> list[rrb.VisibleTimeRange]:
    return [
        rrb.VisibleTimeRange(
            timeline,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-seconds),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
        for timeline in (paths.HOST_TIME, paths.TRIAL_TIME)
    ]


def make_blueprint(track_length_m: float = 4.0) -> rrb.Blueprint:
    dark = list(BACKGROUND)
    walker = rrb.Spatial2DView(
        origin=paths.WALKER,
        name="walker: leg 1 orange, leg 2 blue (the series use the same colours)",
        visual_bounds=rrb.VisualBounds2D(
            x_range=[-0.3, track_length_m + 0.3], y_range=[-1.35, 0.12]
        ),
        background=dark,
    )
    # the legs' colours are the drawing's; the names say which is which, legends would
    # only cover the data
    angles = rrb.TimeSeriesView(
        origin=paths.ANGLE,
        name="leg angles (rad), heel strikes",
        time_ranges=_window(),
        plot_legend=rrb.PlotLegend(visible=False),
    )
    lengths = rrb.TimeSeriesView(
        origin=paths.LENGTH,
        name="leg lengths (m), desired lighter",
        time_ranges=_window(),
        plot_legend=rrb.PlotLegend(visible=False),
    )
    tracking = rrb.TimeSeriesView(
        origin=paths.TRACKING,
        name="tracking error: desired - measured (mm)",
        time_ranges=_window(),
        plot_legend=rrb.PlotLegend(visible=False),
    )
    status = rrb.TextDocumentView(origin=paths.STATUS, name="trial")
    tally = rrb.Spatial2DView(
        origin=paths.TALLY,
        contents=["$origin/**", f"- {paths.TALLY_TABLE}"],
        name="success rate, 95 % Wilson",
        background=dark,
    )
    tally_table = rrb.TextDocumentView(origin=paths.TALLY_TABLE, name="tally per condition")
    events = rrb.TextLogView(origin=paths.EVENTS, name="events")
    light = rrb.Spatial2DView(origin=paths.CAN_LIGHT, name="CAN status", background=dark)
    can_table = rrb.TextDocumentView(origin=paths.CAN_STATUS, name="CAN frames, this trial")
    rates = rrb.TimeSeriesView(
        origin=paths.CAN_RATE,
        name=(
            f"CAN rates / DBC rate (1 = nominal; limits {health.RATE_LOW_FRACTION:g}, "
            f"{health.RATE_HIGH_FRACTION:g})"
        ),
        axis_y=rrb.ScalarAxis(range=RATE_AXIS, zoom_lock=False),
        plot_legend=rrb.PlotLegend(visible=False),  # the light names a frame off its rate
        time_ranges=_window(HEALTH_WINDOW_S),
    )
    jitter = rrb.TimeSeriesView(
        origin=paths.CAN_JITTER,
        name="command jitter p99 (ms)",
        axis_y=rrb.ScalarAxis(range=JITTER_AXIS_MS, zoom_lock=False),
        plot_legend=rrb.PlotLegend(visible=False),
        time_ranges=_window(HEALTH_WINDOW_S),
    )
    return rrb.Blueprint(
        rrb.Vertical(
            walker,
            rrb.Horizontal(angles, lengths, tracking),
            rrb.Horizontal(
                rrb.Vertical(status, events, row_shares=[1, 1]),
                rrb.Vertical(tally, tally_table, row_shares=[3, 2]),
                rrb.Vertical(light, can_table, row_shares=[2, 3]),
                rrb.Vertical(rates, jitter, row_shares=[5, 2]),
                column_shares=[2, 2, 2, 3],
            ),
            row_shares=[5, 6, 9],
        ),
        rrb.TimePanel(timeline=paths.HOST_TIME, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )
