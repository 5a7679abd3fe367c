"""The steady gait: which steps of a trial are its steady walk, and what they show per
condition (period, stride, speed, net energy per step, specific resistance), with the
falls' steps reported apart. One definition for the gait table, steady.csv, the steady-gait
figures (``rig.report.steady_plots``, ``rig.report.gait_plots``) and the claims
(``rig.report.claims``), so they all speak of the same steps.

Steady steps: a successful trial's steps from position ``TRANSIENT_STEPS`` on (step 5 on,
counting heel strikes from 1). A fall is not a gait: its steps are the launch's push and the
way down (on the paper session a Model 1 fall's six steps average 0.35 s, 0.50 m, 1.46 m/s
and 5.1 J a step, against 0.49 s, 0.46 m, 0.94 m/s and 1.06 J for the successes' steady
steps). Falls are summarised apart, over all their steps; aborts (the rig's faults) enter
neither.

Per quantity and condition: each trial's value over its chosen steps (period, stride,
energy: the mean of its steps; speed: their distance over their time; specific resistance:
their work over M g times their distance), then the mean of the trial values with its
Student's t 95 % interval, the trial as the unit: the steps of one trial are correlated (the
walker carries its state from step to step), so counting them as independent would make
the interval several times too narrow. The sd is over the steps (their spread, pooled over
the trials), beside the numbers of steps and trials. A group without a value gives nan,
which the pages show as "–".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from scipy import stats

from rig.report.descriptors import TrialDescriptors

if TYPE_CHECKING:
    from rig.protocol import Protocol as RigProtocol
    from rig.report.results import ConditionResult, TrialEntry


class Report(Protocol):
    """What this module reads of a ``rig.report.build.Report`` (build imports the claims,
    which import this module: named here, not imported back)."""

    trials: list[TrialEntry]
    conditions: list[ConditionResult]
    protocol: RigProtocol


TRANSIENT_STEPS = 4
"""Steps left out at the start of a successful trial: the launch's transient. Measured on
the paper session (virtual robot, 31 successes over Model 1 and Model 2, nominal launch
spread; per step across the successes): the net energy per step reads 0.62-0.64, 2.4-2.5,
2.1-2.2 and 1.2-1.3 J over steps 1-4 (the operator's push taken up by the legs) and
0.92-0.96 J from step 5, within 10 % of steps 9-15 (0.94-1.09 J); the speed of a step
(stride over period) 1.08-1.11 m/s at steps 2-3 and 0.95 m/s at steps 5-7; the spread of
the periods across trials 0.034-0.047 s over steps 1-2 and under 0.020 s from step 5
(under 0.010 s from step 7; on an earlier session of 24 successes, from step 5). A later
start would leave a success at min_steps (8) with fewer than four steady steps. What is left
from step 5 on is a slow approach to the limit cycle: the step speed drifts from 0.95 to
0.91 m/s by step 14 (the model's 0.90-0.91)."""
CONFIDENCE = 0.95

#: The quantities, in the order the tables and figures show them: key -> (name, unit).
QUANTITIES: dict[str, tuple[str, str]] = {
    "period_s": ("period", "s"),
    "stride_m": ("stride", "m"),
    "speed_m_s": ("speed", "m/s"),
    "energy_per_step_j": ("energy per step", "J"),
    "specific_resistance": ("specific resistance", "-"),
}
G_M_S2 = 9.81
"""Gravity where the protocol does not give the condition's walker."""


def steady_indices(n_steps: int) -> range:
    """Positions of the steady steps among a trial's n_steps (``TRANSIENT_STEPS``)."""
    return range(min(TRANSIENT_STEPS, n_steps), n_steps)


def chosen_indices(trial: TrialEntry) -> range:
    """The steps a trial contributes: a success's steady steps, a fall's every step, an
    abort's none."""
    n = len(trial.desc.periods_s)
    if trial.row.outcome == "success":
        return steady_indices(n)
    return range(n) if trial.row.outcome == "fall" else range(0)


def _at(values: tuple[float, ...], idx: Sequence[int]) -> np.ndarray:
    return np.array([values[k] if k < len(values) else math.nan for k in idx], dtype=float)


def step_values(d: TrialDescriptors, idx: Sequence[int], total_mass_kg: float,
                g_m_s2: float = G_M_S2) -> dict[str, np.ndarray]:  # fmt: skip
    """Each quantity at each of the steps ``idx`` (aligned; nan where not measured): the
    per-step values the box plots draw and the sd is taken over."""
    period, stride = _at(d.periods_s, idx), _at(d.strides_m, idx)
    energy = _at(d.step_energies_j, idx)
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(period > 0, stride / period, np.nan)
        sr = energy / (total_mass_kg * g_m_s2 * stride)
    return {"period_s": period, "stride_m": stride, "speed_m_s": speed,
            "energy_per_step_j": energy, "specific_resistance": sr}  # fmt: skip


def _ratio(num: np.ndarray, den: np.ndarray) -> float:
    ok = np.isfinite(num) & np.isfinite(den)
    total = float(den[ok].sum()) if ok.any() else 0.0
    return float(num[ok].sum()) / total if total > 0 else math.nan


def _mean(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def trial_values(d: TrialDescriptors, idx: Sequence[int], total_mass_kg: float,
                 g_m_s2: float = G_M_S2) -> dict[str, float]:  # fmt: skip
    """One trial's value of each quantity over its steps ``idx`` (nan without one)."""
    v = step_values(d, idx, total_mass_kg, g_m_s2)
    covered = np.where(np.isfinite(v["energy_per_step_j"]), v["stride_m"], np.nan)
    return {
        "period_s": _mean(v["period_s"]),
        "stride_m": _mean(v["stride_m"]),
        "speed_m_s": _ratio(v["stride_m"], v["period_s"]),
        "energy_per_step_j": _mean(v["energy_per_step_j"]),
        "specific_resistance": _ratio(v["energy_per_step_j"], covered) / (total_mass_kg * g_m_s2),
    }


def trial_steady_values(trial: TrialEntry, total_mass_kg: float = math.nan,
                        g_m_s2: float = G_M_S2) -> dict[str, float]:  # fmt: skip
    """A trial's values over its steady steps (whatever its outcome: the claims and the
    speed figure ask it of successes)."""
    return trial_values(trial.desc, steady_indices(len(trial.desc.periods_s)), total_mass_kg,
                        g_m_s2)  # fmt: skip


@dataclass(frozen=True)
class StepStat:
    """One quantity over a group of trials' chosen steps (in the quantity's unit)."""

    mean: float
    """Mean of the trial values (each trial once, however many steps it has)."""
    sd_over_steps: float
    """Sample sd of the per-step values, pooled over the trials."""
    ci_low: float
    ci_high: float
    """Student's t 95 % interval of ``mean`` over the trials (nan under two trials)."""
    n_steps: int
    n_trials: int


def step_stat(trial_means: Sequence[float], steps: Sequence[float]) -> StepStat:
    """``StepStat`` from the trial values and the per-step values (nan entries skipped)."""
    t = np.asarray(trial_means, dtype=float)
    t = t[np.isfinite(t)]
    s = np.asarray(steps, dtype=float)
    s = s[np.isfinite(s)]
    m = float(t.mean()) if t.size else math.nan
    lo = hi = math.nan
    if t.size >= 2:
        half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, t.size - 1) * t.std(ddof=1)
                     / math.sqrt(t.size))  # fmt: skip
        lo, hi = m - half, m + half
    sd = float(s.std(ddof=1)) if s.size > 1 else math.nan
    return StepStat(m, sd, lo, hi, int(s.size), int(t.size))


@dataclass(frozen=True)
class GaitGroup:
    """One condition's successes over their steady steps, or its falls over all theirs."""

    period_s: StepStat
    stride_m: StepStat
    speed_m_s: StepStat
    energy_per_step_j: StepStat
    specific_resistance: StepStat
    """Energy per step / (M g stride), dimensionless."""
    n_trials: int
    """Trials of the group (successes or falls), with steps chosen or not."""

    def stat(self, quantity: str) -> StepStat:
        return getattr(self, quantity)


def gait_group(trials: Sequence[TrialEntry], total_mass_kg: float,
               g_m_s2: float = G_M_S2) -> GaitGroup:  # fmt: skip
    """Every quantity over ``trials``' chosen steps (``chosen_indices``)."""
    per_trial: dict[str, list[float]] = {q: [] for q in QUANTITIES}
    per_step: dict[str, list[float]] = {q: [] for q in QUANTITIES}
    for t in trials:
        idx = chosen_indices(t)
        if not idx:
            continue
        means = trial_values(t.desc, idx, total_mass_kg, g_m_s2)
        steps = step_values(t.desc, idx, total_mass_kg, g_m_s2)
        for q in QUANTITIES:
            per_trial[q].append(means[q])
            per_step[q].extend(steps[q].tolist())
    made = {q: step_stat(per_trial[q], per_step[q]) for q in QUANTITIES}
    return GaitGroup(**made, n_trials=len(trials))


@dataclass(frozen=True)
class SteadyGait:
    """One condition's gait: the successes' steady steps and, apart, the falls' steps."""

    steady: GaitGroup
    falls: GaitGroup


def _g(report: Report, index: int) -> float:
    cond = next((c for c in report.protocol.conditions if c.index == index), None)
    return report.protocol.params_for(cond).g_m_s2 if cond is not None else G_M_S2


def condition_gait(report: Report, c: ConditionResult) -> SteadyGait:
    """Condition ``c``'s steady gait from the report's trials."""
    mine = [t for t in report.trials if t.row.condition == c.index]
    g = _g(report, c.index)
    return SteadyGait(
        steady=gait_group([t for t in mine if t.row.outcome == "success"], c.total_mass_kg, g),
        falls=gait_group([t for t in mine if t.row.outcome == "fall"], c.total_mass_kg, g),
    )


# --- steady.csv ------------------------------------------------------------------------------

#: A quantity's unit as a column name ends ("" for the dimensionless specific resistance).
_UNIT_SUFFIX = {"period_s": "_s", "stride_m": "_m", "speed_m_s": "_m_s",
                "energy_per_step_j": "_j", "specific_resistance": ""}  # fmt: skip
_STATS = ("mean", "sd", "ci_low", "ci_high")
_NAMES = {"period_s": "period", "stride_m": "stride", "speed_m_s": "speed",
          "energy_per_step_j": "energy_per_step",
          "specific_resistance": "specific_resistance"}  # fmt: skip
GROUPS = ("steady", "falls")


def column(group: str, quantity: str, stat: str) -> str:
    """steady.csv's column: e.g. ``steady_speed_mean_m_s``, ``falls_period_steps``."""
    base = f"{group}_{_NAMES[quantity]}_{stat}"
    return base if stat in ("steps", "trials") else base + _UNIT_SUFFIX[quantity]


STEADY_COLUMNS: tuple[str, ...] = (
    "condition",
    "label",
    "transient_steps",
    "successes",
    "falls",
    *(column(grp, q, st) for grp in GROUPS for q in QUANTITIES
      for st in (*_STATS, "steps", "trials")),
    *(f"model_{q}" for q in QUANTITIES),
    "model_max_abs_eig",
    "model_stable",
)  # fmt: skip
"""steady.csv, one row per condition: the successes' steady steps (``steady_*``), the falls'
steps (``falls_*``): mean of the trial values, sd over the steps, the t interval over the
trials, the numbers of steps and trials; then the model's limit cycle (``model_*``, with its
step map's largest eigenvalue modulus and whether it is stable, as the gait table shows)."""


def steady_record(report: Report, c: ConditionResult) -> dict[str, Any]:
    """One steady.csv row as values."""
    gait = condition_gait(report, c)
    rec: dict[str, Any] = {
        "condition": c.index,
        "label": c.label,
        "transient_steps": TRANSIENT_STEPS,
        "successes": gait.steady.n_trials,
        "falls": gait.falls.n_trials,
    }
    for grp in GROUPS:
        group: GaitGroup = getattr(gait, grp)
        for q in QUANTITIES:
            s = group.stat(q)
            values = (s.mean, s.sd_over_steps, s.ci_low, s.ci_high, s.n_steps, s.n_trials)
            for st, v in zip((*_STATS, "steps", "trials"), values, strict=True):
                rec[column(grp, q, st)] = v
    p = c.prediction
    for q in QUANTITIES:
        rec[f"model_{q}"] = float(getattr(p, q)) if p is not None else math.nan
    rec["model_max_abs_eig"] = p.max_abs_eigenvalue if p is not None else math.nan
    rec["model_stable"] = p.stable if p is not None else None
    return rec


def steady_records(report: Report) -> list[dict[str, Any]]:
    """steady.csv's rows, in condition order."""
    return [steady_record(report, c) for c in report.conditions]
