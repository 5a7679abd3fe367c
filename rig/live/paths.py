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
    /series/tracking/leg1          Scalars: l1 desired - l1 measured (mm), each HOST_CMD
                                   against the state it was computed from; leg2 likewise
    /status                        TextDocument (markdown): trial, steps, distance, outcome
    /events                        TextLog: every TrialEvent
    /tally/bars                    Boxes2D: each condition's success rate, centred at
                                   x = 1..N in session order (rig.live.charts)
    /tally/intervals               LineStrips2D: each rate's 95 % Wilson interval
    /tally/labels                  Points2D labelled "k: successes/finished" under bar k
    /tally/grid                    LineStrips2D + /tally/grid/labels Points2D: 0, 50, 100 %
    /tally/table                   TextDocument (markdown): bar number, condition label,
                                   successes / finished, rate, Wilson interval
    /can/rate/<dir>_<FRAME>        Scalars: a periodic frame's rate as a fraction of its
                                   DBC rate (1 = nominal) per direction and frame name
                                   (e.g. rx_BOARD_STATE; the series "rx BOARD_STATE 1000 Hz")
    /can/rate/limits/low, high     Scalars: the thresholds (rig.live.health), grey lines
    /can/rejected                  Scalars: rejected frames so far in the trial (a count)
    /can/jitter_p99_ms             Scalars: command period jitter, 99th percentile (ms)
    /can/status                    TextDocument (markdown): the verdict, every rate in Hz
                                   against the DBC's, frame counts, "0 rejected"
    /can/light                     Boxes2D, filled: green OK, red FAULT, grey waiting
    /can/light/text                Points2D labelled with the verdict's line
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
TALLY_BARS = "/tally/bars"
TALLY_INTERVALS = "/tally/intervals"
TALLY_LABELS = "/tally/labels"
TALLY_GRID = "/tally/grid"
TALLY_GRID_LABELS = "/tally/grid/labels"
TALLY_TABLE = "/tally/table"

CAN = "/can"
CAN_RATE = "/can/rate"
CAN_RATE_LOW = "/can/rate/limits/low"
CAN_RATE_HIGH = "/can/rate/limits/high"
CAN_REJECTED = "/can/rejected"
CAN_JITTER = "/can/jitter_p99_ms"
CAN_STATUS = "/can/status"
CAN_LIGHT = "/can/light"
CAN_LIGHT_TEXT = "/can/light/text"
TRACKING = "/series/tracking"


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


def tracking(leg: int) -> str:
    return f"{TRACKING}/leg{leg}"


def can_name(name: str) -> str:
    """A frame or reason name made safe as one entity path part."""
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "_"
