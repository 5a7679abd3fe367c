"""The protocol as plain data: what a validated protocol holds, and the caps every
protocol is held to.

Built only by the schema (``rig.protocol.schema``), from a file or from the resolved form
that ``Protocol.resolved()`` writes to session.yaml; everything else reads it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from drivers.virtual.faults import FaultPlan
from drivers.virtual.realism import Realism
from drivers.virtual.truth import VirtualTruth
from rig.yamlcheck import ProblemsError
from sim_model.launch import NO_DISTURBANCE, LaunchDistribution, StepDisturbance
from sim_model.params import STEP_TIMEOUT_MAX_S, WalkerParams, preset

ORDERS = ("sequential", "randomized-blocks")


class ProtocolError(ProblemsError):
    """A protocol that cannot be run; ``problems`` lists every reason, one line each."""


# Caps: every protocol that validates finishes, in bounded time, memory and disk. Each
# is in protocols/README.md (Limits, "Caps"), with its reason.

#: Trials in a session (conditions x repetitions): at ~10 s each, 10,000 are a day of walks.
MAX_TRIALS = 10_000
#: Conditions of a grid (the product of its axes' lengths, checked before it is
#: expanded) or of a list: a session compares conditions, it does not search a space.
MAX_CONDITIONS = 1000
#: Repetitions of each condition (20 give a success rate within about +-0.2).
MAX_REPETITIONS = 1000
#: ``success.max_steps``, and its default: a walk ends after at most this many steps.
MAX_STEPS = 1000
#: ``success.step_timeout_s``: STEP_TIMEOUT_MIN_S..STEP_TIMEOUT_MAX_S (sim_model.params,
#: with the parameter): this walker steps every 0.4-0.7 s (T_set 0.55 s), so a shorter
#: timeout fails every walk; a longer one waits on a stalled walker for nothing.
#: The longest a walk can last: each heel strike within step_timeout_s of the last (or
#: of the launch), at most max_steps of them; derived, not set (``max_walk_s``).
MAX_WALK_S = MAX_STEPS * STEP_TIMEOUT_MAX_S
#: ``success.track_length_m``: a laboratory's floor (the paper's track is a few metres).
MAX_TRACK_M = 100.0
#: ``model.trials``: Monte Carlo launches per condition (2000 give +-0.01 on a rate).
MAX_MODEL_TRIALS = 1_000_000
#: ``retry_aborted``: a trial that aborts ten times in a row needs the operator, not more.
MAX_RETRIES = 10
#: ``seed`` is below this: session.yaml, trials.csv and ``--seed`` hold a signed 64-bit int.
SEED_LIMIT = 2**63
#: ``name`` and condition labels: the session directory is named after the name.
MAX_NAME_CHARS = 100
#: The file's size, its YAML's nesting and node count, and the problems shown: the
#: checker's own caps (rig.yamlcheck: MAX_FILE_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES,
#: MAX_PROBLEMS).


# --------------------------------------------------------------------------------------
# The protocol, as plain data


@dataclass(frozen=True)
class Controller:
    """The host controller's settings (eqs. 13-20) and its command rate."""

    A_m: float = 0.08
    T_set_s: float = 0.55
    rate_hz: float = 1000.0
    """HOST_CMD stream rate."""
    K_P_1_s2: float = 3600.0
    K_D_1_s: float = 120.0


@dataclass(frozen=True)
class SuccessCriterion:
    """When a trial counts as a walk: min_steps heel strikes before falling."""

    min_steps: int = 8
    track_length_m: float = 4.0
    """The walk ends (success if min_steps reached) at the end of the track."""
    step_timeout_s: float = 1.5
    """No heel strike for this long: the walker stalled or fell."""
    max_steps: int | None = MAX_STEPS
    """End the walk after this many steps (bounds a session's time). A protocol always has
    one (null there means the default); None, from Python only, is no limit."""

    @property
    def max_walk_s(self) -> float:
        """The longest a walk can last: max_steps heel strikes, each within step_timeout_s
        of the last (else the walk ends at step_timeout). At most MAX_WALK_S."""
        return math.inf if self.max_steps is None else self.max_steps * self.step_timeout_s


@dataclass(frozen=True)
class Condition:
    """One setting of the robot that the session compares with the others."""

    index: int
    """1-based, in the protocol's order (grid: first key slowest)."""
    label: str
    overrides: dict[str, float | str] = field(hash=False)
    """Paper symbol (or field name where there is none) -> value, as the protocol wrote it."""
    m_c_kg: float
    l_6_m: float
    theta_c_rad: float
    """The counterweight setting this condition gives (from the protocol's params)."""

    @property
    def counterweight_key(self) -> tuple[float, ...]:
        """What the operator fits: without a mass, the arm's length and angle do not matter."""
        return (0.0,) if self.m_c_kg == 0 else (self.m_c_kg, self.l_6_m, self.theta_c_rad)


#: ``report.equivalence_margin`` when the protocol gives none: a difference of success
#: rates below 0.15 (three trials in twenty) is taken as no difference worth a claim.
DEFAULT_EQUIVALENCE_MARGIN = 0.15
#: The directions a comparison may declare: ``greater``, the first condition walks more often.
ALTERNATIVES = ("two-sided", "greater", "less")
#: ``compare.trends[].reference``: besides a value of the varied parameter.
TREND_REFERENCES = ("lowest", "highest")


@dataclass(frozen=True)
class ReportSettings:
    """``report:``: how the post-trial report judges the rig against the model."""

    equivalence_margin: float = DEFAULT_EQUIVALENCE_MARGIN
    """Success rates closer than this count as equivalent (TOST), in probability (0-1)."""


@dataclass(frozen=True)
class PairComparison:
    """``compare.pairs[]``: condition ``a`` against condition ``b`` (their labels)."""

    a: str
    b: str
    alternative: str = "two-sided"
    """``greater``: the hypothesis, stated before the trials, that a walks more often."""


@dataclass(frozen=True)
class TrendComparison:
    """``compare.trends[]``: each level of ``vary`` against the ``reference`` level, among
    conditions that agree on every other parameter (e.g. each l_6 against the shortest, per
    mass)."""

    vary: str
    """A condition parameter as the protocol names it (``l_6``)."""
    reference: str | float = "lowest"
    """``lowest``, ``highest`` or one of the values the parameter takes."""
    alternative: str = "two-sided"
    """``greater``: each level walks more often than the reference."""


@dataclass(frozen=True)
class Comparisons:
    """``compare:``: the condition comparisons the report makes (Holm-corrected together)."""

    pairs: tuple[PairComparison, ...] = ()
    trends: tuple[TrendComparison, ...] = ()


@dataclass(frozen=True)
class Protocol:
    """A validated protocol; build it with ``load_protocol`` or ``protocol_from_resolved``."""

    name: str
    preset: str
    """``model1`` or ``model2``."""
    robot_overrides: dict[str, float | str] = field(hash=False)
    """Paper symbol -> value, applied to the preset for every condition."""
    controller: Controller
    success: SuccessCriterion
    conditions: tuple[Condition, ...]
    repetitions: int
    order: str
    """``sequential`` or ``randomized-blocks``."""
    seed: int
    retry_aborted: int
    """How many times an aborted trial (rig fault, operator) is run again."""
    launch: LaunchDistribution
    launch_spread: str
    """The named spread ``launch`` started from (sigmas may override it)."""
    model_trials: int
    """Monte Carlo size of the model's prediction, per condition."""
    model_calibration: str | None = field(default=None, kw_only=True)
    """``model.calibration``: a ``rig calibrate`` file the predictions also use (absolute)."""
    model_disturbance: StepDisturbance = field(default=NO_DISTURBANCE, kw_only=True)
    """``model.disturbance``: the per-step disturbance the model's predictions walk with."""
    realism: Realism
    faults: FaultPlan
    truth: VirtualTruth = field(default_factory=VirtualTruth)
    """The virtual robot's hidden truth (``drivers.virtual.truth``): kept out of
    ``resolved()`` and so out of session.yaml; a session keeps it in its own file."""
    description: str = ""
    source: str | None = None
    """The file it was loaded from."""
    compare: Comparisons | None = field(default=None, kw_only=True)
    """``compare:``; None: not given (the report compares Model 2 with Model 1 where both
    are conditions)."""
    report: ReportSettings | None = field(default=None, kw_only=True)
    """``report:``; None: not given (``ReportSettings()``'s defaults)."""

    @property
    def report_settings(self) -> ReportSettings:
        return self.report or ReportSettings()

    @property
    def n_trials(self) -> int:
        return len(self.conditions) * self.repetitions

    def base_params(self) -> WalkerParams:
        """Preset, robot overrides, controller and step timeout: every condition's start."""
        return walker_base_params(self.preset, self.robot_overrides, self.controller, self.success)

    def params_for(self, condition: Condition) -> WalkerParams:
        """The walker of one condition: the base params, then the condition's overrides."""
        return self.base_params().replace(**condition.overrides)

    def summary(self) -> str:
        """``4 conditions x 3 repetitions = 12 trials (randomized-blocks, seed 7)``."""
        n, r = len(self.conditions), self.repetitions
        return (
            f"{plural(n, 'condition')} x {plural(r, 'repetition')} = "
            f"{plural(self.n_trials, 'trial')} ({self.order}, seed {self.seed})"
        )

    def warnings(self) -> list[str]:
        """Legal but likely unintended settings, one line each (printed, not errors)."""
        out = []
        s = self.success
        longest = MAX_STEP_M * s.min_steps
        if s.track_length_m < longest and (s.max_steps is None or s.max_steps >= s.min_steps):
            out.append(
                f"success.track_length_m: {s.track_length_m:g} m may end a walk before "
                f"min_steps {s.min_steps} (steps reach {MAX_STEP_M} m, so {longest:.1f} m can "
                "be needed); such trials abort as track_too_short and are repeated"
            )
        return out

    def resolved(self) -> dict[str, Any]:
        """Every default filled in, as plain YAML-able data (session.yaml)."""
        s, c = self.success, self.controller
        return {
            "name": self.name,
            "description": self.description,
            "robot": {"preset": self.preset, **self.robot_overrides},
            "controller": {
                "A": c.A_m,
                "T_set": c.T_set_s,
                "rate_hz": c.rate_hz,
                "K_P": c.K_P_1_s2,
                "K_D": c.K_D_1_s,
            },
            "success": {
                "min_steps": s.min_steps,
                "track_length_m": s.track_length_m,
                "step_timeout_s": s.step_timeout_s,
                "max_steps": s.max_steps,
            },
            "conditions": {"list": [{"label": k.label, **k.overrides} for k in self.conditions]},
            "repetitions": self.repetitions,
            "order": self.order,
            "seed": self.seed,
            "retry_aborted": self.retry_aborted,
            "launch": {"spread": self.launch_spread, **dataclasses.asdict(self.launch)},
            "model": {
                "trials": self.model_trials,
                **({"calibration": self.model_calibration} if self.model_calibration else {}),
                **(
                    {"disturbance": dataclasses.asdict(self.model_disturbance)}
                    if self.model_disturbance.active
                    else {}
                ),
            },
            "virtual": dataclasses.asdict(self.realism),
            "faults": dataclasses.asdict(self.faults),
            **({"compare": _compare_resolved(self.compare)} if self.compare else {}),
            **({"report": dataclasses.asdict(self.report)} if self.report else {}),
            "source": self.source,
        }


def _compare_resolved(c: Comparisons) -> dict[str, Any]:
    return {
        "pairs": [dataclasses.asdict(p) for p in c.pairs],
        "trends": [dataclasses.asdict(t) for t in c.trends],
    }


#: About the longest step of this walker (launch transients included), for the warning
#: that a track is too short for min_steps.
MAX_STEP_M = 0.55


def plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def walker_base_params(
    preset_name: str,
    robot_overrides: dict[str, Any],
    controller: Controller,
    success: SuccessCriterion,
) -> WalkerParams:
    """Preset, then robot overrides, then the controller, then the step timeout."""
    c = controller
    return preset(preset_name).replace(
        **robot_overrides,
        A_m=c.A_m,
        T_set_s=c.T_set_s,
        K_P_1_s2=c.K_P_1_s2,
        K_D_1_s=c.K_D_1_s,
        step_timeout_s=success.step_timeout_s,
    )


__all__ = [
    "DEFAULT_EQUIVALENCE_MARGIN",
    "Comparisons",
    "PairComparison",
    "ReportSettings",
    "TrendComparison",
    "MAX_CONDITIONS",
    "MAX_STEPS",
    "MAX_TRIALS",
    "MAX_WALK_S",
    "ORDERS",
    "Condition",
    "Controller",
    "Protocol",
    "ProtocolError",
    "SuccessCriterion",
]
