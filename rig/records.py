"""What one trial produces, as plain records: the runner makes them, the recorder
(MCAP) and the live dashboard (Rerun) consume them, the session reader gives them back.

Times: ``t_host_s`` is the session clock (``rig.runner.SessionClock``): seconds since the
session started, increasing across all its trials on every backend (on the virtual
robot, simulated seconds laid end to end); ``t_trial_s`` restarts at 0 when the trial is
armed; ``t_board_s``
is the board's own clock, mapped to host time by the client's running clock fit
(``t_board_host_s``). Leg numbers are the robot's physical legs (1 and 2), never the
model's stance/swing labels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from drivers.board_client import FAULT_REASONS

Outcome = Literal["success", "fall", "abort"]
OUTCOMES: tuple[str, ...] = ("success", "fall", "abort")

#: Why a trial ended, by outcome. ``success`` carries what ended the walk afterwards.
REASONS: dict[str, str] = {
    # the walk ended by itself (after min_steps: success; before: fall)
    "track_end": "the walker reached the end of the track (track_length_m)",
    "max_steps": "the protocol's max_steps was reached",
    "step_timeout": "no heel strike within step_timeout_s: the walker stalled or fell",
    "leg_angle_limit": "a leg angle passed the fall limit",
    "hip_too_low": "the hip dropped below its minimum height",
    # aborts: the rig, not the walker, ended it (the link's faults are the client's own)
    "track_too_short": "the track ended the walk before min_steps",
    "trial_too_long": "the walk went on past its time limit (a step timeout per step)",
    **FAULT_REASONS,
    "operator": "the operator stopped the trial (Ctrl-C)",
}


@dataclass(frozen=True)
class CanFrame:
    """One raw CAN frame, either direction, with what the host's checks said of it."""

    t_host_s: float
    direction: Literal["tx", "rx"]
    arbitration_id: int
    data: bytes
    status: str = "ok"
    """``ok``, or the rejection reason (``bad_crc``, ``counter_skip``, ...) for rx."""


@dataclass(frozen=True)
class StateSample:
    """Decoded BOARD_STATE (and the latest LEG_ANGLES) as the host saw it."""

    t_host_s: float
    t_trial_s: float
    l1_m: float
    l2_m: float
    hip_rad: float
    u1_n: float
    u2_n: float
    theta1_rad: float
    theta2_rad: float
    theta1_dot_rad_s: float
    theta2_dot_rad_s: float
    stance_leg: int
    """1 or 2: which leg the host's controller treats as stance."""

    @classmethod
    def of(
        cls, t_s: float, t0_s: float, bs: Any, la: Any, stance_leg: int, offset_s: float = 0.0
    ) -> StateSample:
        """From a decoded BOARD_STATE and LEG_ANGLES pair received at ``t_s`` on the link's
        clock, for a trial that started at ``t0_s`` on it; ``offset_s`` maps the link's
        clock onto the session clock."""
        return cls(
            t_s + offset_s, t_s - t0_s, bs.l1_m, bs.l2_m, bs.hip_rad, bs.u1_n, bs.u2_n,
            la.theta1_rad, la.theta2_rad, la.theta1_dot_rad_s, la.theta2_dot_rad_s, stance_leg,
        )  # fmt: skip


@dataclass(frozen=True)
class CommandSample:
    """One HOST_CMD as sent."""

    t_host_s: float
    t_trial_s: float
    mode: str
    """IDLE, HOLD or TRACK."""
    l1_d_m: float
    l2_d_m: float
    swing_vel_ff_m_s: float
    stance_leg: int
    clamped: bool = False
    """True when a setpoint was clamped to the leg's stroke."""

    @classmethod
    def of(cls, sent: Any, t0_s: float, offset_s: float = 0.0) -> CommandSample:
        """From a HOST_CMD as the client sent it (``drivers.board_client.SentCommand``);
        times as in ``StateSample.of``."""
        c = sent.cmd
        return cls(
            sent.t_host_s + offset_s, sent.t_host_s - t0_s, c.mode.name, c.l1_d_m, c.l2_d_m,
            c.swing_vel_ff_m_s, c.stance_leg + 1, sent.clamped,
        )  # fmt: skip


@dataclass(frozen=True)
class HeelStrike:
    """One accepted heel strike."""

    t_host_s: float
    """When the host received the frame."""
    t_trial_s: float
    """Board-accurate time of the strike on the trial clock."""
    t_board_s: float
    """The board's own timestamp (s)."""
    t_board_host_s: float
    """The board timestamp mapped to host time by the clock fit."""
    foot: int
    """1 or 2: the foot that struck (the new stance leg)."""
    event_count: int
    step_index: int
    """0-based index of the step this strike ends."""


@dataclass(frozen=True)
class Step:
    """One step: from one heel strike to the next. Written as ``/trial/step``."""

    index: int
    leg: int
    """The leg that swung and struck."""
    t_trial_s: float
    """Time of the strike that ended it (trial clock, board-accurate)."""
    period_s: float
    """Time since the previous strike (for the first step: since launch)."""
    stride_m: float
    """How far the contact point advanced over the step: rolling on the stance foot, then
    the feet's separation at the strike (the model's step length)."""


@dataclass(frozen=True)
class TrialEvent:
    """Arm, launch, success, fall, abort, fault...: what happened, and why."""

    t_host_s: float
    t_trial_s: float
    kind: str
    reason: str = ""
    detail: str = ""


@dataclass(frozen=True)
class TrialInfo:
    """Which trial this is: written as MCAP metadata and into trials.csv."""

    trial: int
    """1-based index in the session's plan."""
    condition: int
    """1-based condition index."""
    condition_label: str
    overrides: dict[str, Any]
    """The condition's parameters (paper symbols -> values), e.g. {"m_c": 0.05, "l_6": 0.17}."""
    m_c_kg: float
    l_6_m: float
    theta_c_rad: float
    repetition: int
    """1-based repetition of this condition."""
    seed: int
    attempt: int = 1
    """1 for the first run of a planned trial; >1 when an aborted trial is repeated."""


@dataclass(frozen=True)
class TrialResult:
    """How a trial ended: one row of trials.csv with TrialInfo."""

    outcome: Outcome
    reason: str
    steps: int
    distance_m: float
    duration_s: float
    mean_speed_m_s: float
    mean_stride_m: float
    detail: str = ""
    t_start_s: float = 0.0
    """When the trial started on the session clock (s since the session started)."""

    @classmethod
    def abort(cls, reason: str, detail: str = "", t_start_s: float = 0.0) -> TrialResult:
        """A trial that ended before it walked: no steps, no distance."""
        nan = float("nan")
        return cls("abort", reason, 0, 0.0, 0.0, nan, nan, detail, t_start_s)


@dataclass
class TrialLog:
    """Everything one trial produced, in memory (what the session reader returns)."""

    info: TrialInfo
    result: TrialResult | None = None
    states: list[StateSample] = field(default_factory=list)
    commands: list[CommandSample] = field(default_factory=list)
    heel_strikes: list[HeelStrike] = field(default_factory=list)
    steps: list[Step] = field(default_factory=list)
    events: list[TrialEvent] = field(default_factory=list)
    frames: list[CanFrame] = field(default_factory=list)
