"""What one trial produces, as plain records, and who consumes them.

The one record stream of the rig: the trial loop (``rig.trial``) makes these records and
hands them to a list of ``TrialSink``s, the MCAP recorder (``rig.trialfile``) and the
live dashboard (``rig.live``); ``rig replay`` drives the same sinks from a trial file;
the session index (``rig.session``) and the statistics read ``TrialResult`` rows.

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
from typing import Any, Literal, Protocol

Outcome = Literal["success", "fall", "abort"]
OUTCOMES: tuple[str, ...] = ("success", "fall", "abort")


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
    t_host_s: float = float("nan")
    """When the host learned of it: its heel strike's arrival (session clock)."""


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

    @classmethod
    def of(cls, planned: Any, seed: int, attempt: int = 1) -> TrialInfo:
        """For a planned trial (``rig.plan.PlannedTrial``), drawn with ``seed``."""
        c = planned.condition
        return cls(
            trial=planned.trial,
            condition=c.index,
            condition_label=c.label,
            overrides=dict(c.overrides),
            m_c_kg=c.m_c_kg,
            l_6_m=c.l_6_m,
            theta_c_rad=c.theta_c_rad,
            repetition=planned.repetition,
            seed=seed,
            attempt=attempt,
        )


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
    params: Any = None
    """The trial's ``WalkerParams``, when its file recorded them."""
    states: list[StateSample] = field(default_factory=list)
    commands: list[CommandSample] = field(default_factory=list)
    heel_strikes: list[HeelStrike] = field(default_factory=list)
    steps: list[Step] = field(default_factory=list)
    events: list[TrialEvent] = field(default_factory=list)
    frames: list[CanFrame] = field(default_factory=list)


class TrialSink(Protocol):
    """What takes a trial's records as they happen (the MCAP recorder, the live
    dashboard). Called in time order, from the trial loop's thread, except ``frame``,
    which may come from the CAN receive thread; a sink never raises into the loop."""

    def begin(self, info: TrialInfo, params: Any) -> None:
        """A trial starts; ``params`` is its ``sim_model.params.WalkerParams``."""

    def state(self, s: StateSample) -> None: ...

    def command(self, c: CommandSample) -> None: ...

    def heel_strike(self, h: HeelStrike) -> None: ...

    def step(self, s: Step) -> None:
        """Right after the heel strike that ends it."""

    def event(self, e: TrialEvent) -> None: ...

    def frame(self, f: CanFrame) -> None: ...

    def end(self, result: TrialResult) -> None:
        """The trial is over (its last records have been given)."""


@dataclass
class Tally:
    """Finished (non-aborted) trials and successes per condition label, in the order the
    labels were given (condition order), then any others as they come."""

    counts: dict[str, list[int]] = field(default_factory=dict)

    @classmethod
    def of(cls, labels: list[str]) -> Tally:
        return cls({label: [0, 0] for label in labels})

    def add(self, label: str, result: TrialResult | None) -> None:
        c = self.counts.setdefault(label, [0, 0])
        if result is not None and result.outcome != "abort":
            c[1] += 1
            c[0] += result.outcome == "success"

    def as_dict(self) -> dict[str, tuple[int, int]]:
        return {k: (v[0], v[1]) for k, v in self.counts.items()}

    def text(self) -> str:
        return "  ".join(f"{k}: {s}/{n}" for k, (s, n) in self.as_dict().items())
