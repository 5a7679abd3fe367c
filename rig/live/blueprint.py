"""The dashboard's layout, made in code so every viewer opens on the same views.

Top: the walker on the whole 4 m track (a fixed wide view: the walker's progress along
the track is part of what the operator watches). Middle: leg angles and leg lengths
(measured and desired) over the last few seconds, with heel-strike markers. Bottom: the
running trial's text, the success tally per condition, and CAN health.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from rig.live import paths

#: The series views show this much of the past (s), following the present.
WINDOW_S = 3.0


def _window() -> list[rrb.VisibleTimeRange]:
    return [
        rrb.VisibleTimeRange(
            timeline,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-WINDOW_S),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
        for timeline in (paths.HOST_TIME, paths.TRIAL_TIME)
    ]


def make_blueprint(track_length_m: float = 4.0) -> rrb.Blueprint:
    walker = rrb.Spatial2DView(
        origin=paths.WALKER,
        name="walker",
        visual_bounds=rrb.VisualBounds2D(
            x_range=[-0.3, track_length_m + 0.3], y_range=[-1.35, 0.12]
        ),
        background=[24, 24, 28],
    )
    angles = rrb.TimeSeriesView(origin=paths.ANGLE, name="leg angles (rad)", time_ranges=_window())
    lengths = rrb.TimeSeriesView(
        origin=paths.LENGTH, name="leg lengths (m): measured, desired", time_ranges=_window()
    )
    status = rrb.TextDocumentView(origin=paths.STATUS, name="trial")
    tally = rrb.BarChartView(
        origin=paths.TALLY,
        contents=[paths.TALLY_FINISHED, paths.TALLY_SUCCESSES],
        name="tally: grey finished, green successes",
        plot_legend=rrb.PlotLegend(visible=False),  # it would show entity paths
    )
    tally_table = rrb.TextDocumentView(origin=paths.TALLY_TABLE, name="tally per condition")
    events = rrb.TextLogView(origin=paths.EVENTS, name="events")
    rates = rrb.TimeSeriesView(origin=paths.CAN_RATE, name="CAN frame rates (Hz)")
    quality = rrb.TimeSeriesView(
        origin=paths.CAN,
        contents=[f"{paths.CAN_REJECTED}/**", paths.CAN_JITTER],
        name="CAN rejected frames, command jitter p99 (ms)",
    )
    return rrb.Blueprint(
        rrb.Vertical(
            walker,
            rrb.Horizontal(angles, lengths),
            rrb.Horizontal(
                rrb.Vertical(status, events, row_shares=[3, 2]),
                rrb.Vertical(tally, tally_table, row_shares=[1, 1]),
                rrb.Vertical(rates, quality),
                column_shares=[3, 3, 3],
            ),
            row_shares=[3, 3, 3],
        ),
        rrb.TimePanel(timeline=paths.HOST_TIME, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )
