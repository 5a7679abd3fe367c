"""Timelines and entity paths of the dashboard: stable across trials, so the blueprint's
views and anyone reading an .rrd back find every trial in the same place.

Timelines: ``host_time`` (duration, s since the session's first sample), ``trial_time``
(duration, restarts per trial), ``step`` (sequence, step index within the trial: the
samples of step k and the heel strike ending it are at k, so steps line up across trials).

Entities (leg numbers are the robot's physical legs)::

    /walker/ground                 LineStrips2D, static: the track
    /walker/leg1/lines             LineStrips2D: outer tube, telescopic part, foot arc, arm
    /walker/leg1/counterweight     Points2D (absent when m_c = 0)
    /walker/leg2/...               the same for leg 2
    /walker/hip                    Points2D
    /walker/footprints             Points2D: every heel strike of the trial so far
    /series/angle/leg1             Scalars: theta1 (rad); /series/angle/leg2: theta2
    /series/angle/heel_strikes     Scalars + SeriesPoints: one row per heel strike
                                   (value: the striking leg's angle)
    /series/length/leg1            Scalars: l1 measured (m); leg2 likewise
    /series/length/leg1_desired    Scalars: l1 commanded (m); leg2_desired likewise
    /series/length/heel_strikes    Scalars + SeriesPoints: one row per heel strike
    /status                        TextDocument (markdown): trial, steps, distance, outcome
    /events                        TextLog: every TrialEvent
    /tally/finished, /tally/successes   BarChart: one bar per condition at x = 1..N, in
                                   session order (a BarChart carries no category labels)
    /tally/table                   TextDocument (markdown): bar number, condition label,
                                   successes / finished, rate
    /can/rate/<dir>_<FRAME>        Scalars: frame rate (Hz) per direction and DBC frame
                                   name (e.g. rx_BOARD_STATE; the series is named "rx BOARD_STATE")
    /can/rejected/<reason>         Scalars: rejected frames (cumulative count)
    /can/jitter_p99_ms             Scalars: command period jitter, 99th percentile (ms)
"""

from __future__ import annotations

HOST_TIME = "host_time"
TRIAL_TIME = "trial_time"
STEP = "step"

WALKER = "/walker"
GROUND = "/walker/ground"
HIP = "/walker/hip"
FOOTPRINTS = "/walker/footprints"

SERIES = "/series"
ANGLE = "/series/angle"
LENGTH = "/series/length"
ANGLE_STRIKES = "/series/angle/heel_strikes"
LENGTH_STRIKES = "/series/length/heel_strikes"

STATUS = "/status"
EVENTS = "/events"
TALLY = "/tally"
TALLY_FINISHED = "/tally/finished"
TALLY_SUCCESSES = "/tally/successes"
TALLY_TABLE = "/tally/table"

CAN = "/can"
CAN_RATE = "/can/rate"
CAN_REJECTED = "/can/rejected"
CAN_JITTER = "/can/jitter_p99_ms"


def leg_lines(leg: int) -> str:
    return f"/walker/leg{leg}/lines"


def leg_counterweight(leg: int) -> str:
    return f"/walker/leg{leg}/counterweight"


def angle(leg: int) -> str:
    return f"{ANGLE}/leg{leg}"


def length(leg: int) -> str:
    return f"{LENGTH}/leg{leg}"


def length_desired(leg: int) -> str:
    return f"{LENGTH}/leg{leg}_desired"


def can_name(name: str) -> str:
    """A frame or reason name made safe as one entity path part."""
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "_"
