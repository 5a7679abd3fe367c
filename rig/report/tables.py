"""The report's tables as plain rows: conditions.csv, the enriched trials.csv, and the
tables the HTML and Markdown pages show (the same rows, so the pages agree with each other
and with the CSV files).

Conditions without a counterweight (m_c = 0): the pages show "–" for their l_6 and theta_c
and a label without them (``rig.report.labels``), since no mass hangs on the arm. The CSV
files keep the numbers and the protocol's label, by choice: they are the parameters the
model ran with, and trials.csv (written by ``rig run``) holds the same numbers for the same
trials, so the two files join and group on them without special cases; l_6_m and
theta_c_rad stay plain floats for analysis (no text among them, and no nan, which would say
a setting is unknown when it is known and merely irrelevant). ``m_c_kg == 0`` marks the rows
where they do not matter.

Per-condition rows are in condition order (``Report.conditions``), trials in the order they
ran; the trend's per-mass fits in the order of each mass's first condition.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.report.build import ConditionResult, Report
from rig.report.fmt import DASH, csv_text, display
from rig.report.labels import NO_COUNTERWEIGHT_NOTE
from rig.session import COLUMNS as TRIAL_COLUMNS
from rig.stats import LogisticFit, step_survival

#: conditions.csv: these columns first, in this order (the extras follow).
CONDITION_COLUMNS: tuple[str, ...] = (
    "condition",
    "m_c_kg",
    "l_6_m",
    "theta_c_rad",
    "trials",
    "successes",
    "success_rate",
    "ci_low",
    "ci_high",
    "model_p",
    "model_ci_low",
    "model_ci_high",
    "p_value",
    "agree",
    "mean_steps",
    "mean_speed_m_s",
    "mean_stride_m",
)
CONDITION_EXTRAS: tuple[str, ...] = (
    "label",
    "aborted",
    "falls",
    "ci_method",
    "median_steps",
    "steps_std",
    "max_steps_reached",
    "speed_std_m_s",
    "stride_std_m",
    "mean_period_s",
    "period_std_s",
    "n_periods",
    "energy_per_step_j",
    "specific_resistance",
    "hazard",
    "hazard_ci_low",
    "hazard_ci_high",
    "mfpt_steps",
    "mfpt_ci_low",
    "mfpt_ci_high",
    "test",
    "p_holm",
    "model_trials",
    "model_successes",
    "model_walks",
    "model_stable",
    "model_speed_m_s",
    "model_stride_m",
    "model_period_s",
    "model_energy_per_step_j",
    "model_specific_resistance",
    "model_max_abs_eig",
    "model_hazard",
    "model_mfpt_steps",
    "model_no_gait_reason",
    "fall_reasons",
    "abort_reasons",
)
#: trials.csv as the report writes it: the session's columns, then these.
TRIAL_EXTRAS: tuple[str, ...] = (
    "n_steps_logged",
    "n_heel_strikes",
    "mean_period_s",
    "period_std_s",
    "stride_std_m",
    "energy_per_step_j",
    "abs_work_per_step_j",
    "n_energy_steps",
    "mcap_data",
)

NAN = math.nan


def _reasons(d: dict[str, int]) -> str:
    return "; ".join(f"{k} {v}" for k, v in d.items())


def _model_survival(c: ConditionResult) -> tuple[float, float]:
    """The model's per-step failure probability and mean first-passage time, from its
    launches (those that reached min_steps censored there)."""
    p = c.prediction
    if p is None or not p.steps_reached:
        return NAN, NAN
    s = step_survival(p.steps_reached, [k < p.min_steps for k in p.steps_reached])
    return s.hazard, s.mfpt_steps


def condition_record(c: ConditionResult, report: Report) -> dict[str, Any]:
    """One conditions.csv row as values (CONDITION_COLUMNS, then CONDITION_EXTRAS)."""
    s, p, sv = c.summary, c.prediction, c.summary.survival
    lo, hi = c.ci
    m_h, m_mfpt = _model_survival(c)
    sr = c.specific_resistance if s.stride_mean_m else NAN
    return {
        "condition": c.index,
        "m_c_kg": c.m_c_kg,
        "l_6_m": c.l_6_m,
        "theta_c_rad": c.theta_c_rad,
        "trials": s.trials,
        "successes": s.successes,
        "success_rate": s.success_rate,
        "ci_low": lo,
        "ci_high": hi,
        "model_p": p.p_success if p else NAN,
        "model_ci_low": p.ci_low if p else NAN,
        "model_ci_high": p.ci_high if p else NAN,
        "p_value": c.p_value,
        "agree": c.agree,
        "mean_steps": s.steps_mean,
        "mean_speed_m_s": s.speed_mean_m_s,
        "mean_stride_m": s.stride_mean_m,
        "label": c.label,
        "aborted": s.aborted,
        "falls": s.falls,
        "ci_method": report.ci_method,
        "median_steps": s.steps_median,
        "steps_std": s.steps_std,
        "max_steps_reached": c.max_steps_reached,
        "speed_std_m_s": s.speed_std_m_s,
        "stride_std_m": s.stride_std_m,
        "mean_period_s": s.step_period_mean_s,
        "period_std_s": s.step_period_std_s,
        "n_periods": s.n_step_periods,
        "energy_per_step_j": s.energy_per_step_mean_j,
        "specific_resistance": sr,
        "hazard": sv.hazard,
        "hazard_ci_low": sv.hazard_ci_low,
        "hazard_ci_high": sv.hazard_ci_high,
        "mfpt_steps": sv.mfpt_steps,
        "mfpt_ci_low": sv.mfpt_ci_low,
        "mfpt_ci_high": sv.mfpt_ci_high,
        "test": report.options.test if p else "",
        "p_holm": c.p_holm,
        "model_trials": p.n_trials if p else 0,
        "model_successes": p.successes if p else 0,
        "model_walks": p.walks if p else None,
        "model_stable": p.stable if p else None,
        "model_speed_m_s": p.speed_m_s if p else NAN,
        "model_stride_m": p.stride_m if p else NAN,
        "model_period_s": p.period_s if p else NAN,
        "model_energy_per_step_j": p.energy_per_step_j if p else NAN,
        "model_specific_resistance": p.specific_resistance if p else NAN,
        "model_max_abs_eig": p.max_abs_eigenvalue if p else NAN,
        "model_hazard": m_h,
        "model_mfpt_steps": m_mfpt,
        "model_no_gait_reason": p.no_gait_reason if p else "",
        "fall_reasons": _reasons(s.fall_reasons),
        "abort_reasons": _reasons(s.abort_reasons),
    }


def condition_records(report: Report) -> list[dict[str, Any]]:
    return [condition_record(c, report) for c in report.conditions]


def trial_records(report: Report) -> list[dict[str, str]]:
    """The enriched trials.csv rows, as CSV text (the session's cells kept as they were)."""
    out = []
    for t in report.trials:
        d = dict(t.row.to_csv())
        extra = {
            "n_steps_logged": t.desc.n_steps_logged,
            "n_heel_strikes": t.desc.n_heel_strikes,
            "mean_period_s": t.desc.mean_period_s,
            "period_std_s": t.desc.period_std_s,
            "stride_std_m": t.desc.stride_std_m,
            "energy_per_step_j": t.desc.energy_per_step_j,
            "abs_work_per_step_j": t.desc.abs_work_per_step_j,
            "n_energy_steps": t.desc.n_energy_steps,
            "mcap_data": t.desc.data,
        }
        d.update({k: csv_text(v) for k, v in extra.items()})
        out.append(d)
    return out


def csv_string(columns: tuple[str, ...], rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: v if isinstance(v, str) else csv_text(v) for k, v in r.items()})
    return buf.getvalue()


def write_csvs(report: Report, out: Path) -> tuple[Path, Path]:
    """conditions.csv and trials.csv in ``out``."""
    cond = out / "conditions.csv"
    cond.write_text(
        csv_string(CONDITION_COLUMNS + CONDITION_EXTRAS, condition_records(report)),
        encoding="utf-8",
    )
    trials = out / "trials.csv"
    trials.write_text(
        csv_string(TRIAL_COLUMNS + TRIAL_EXTRAS, trial_records(report)), encoding="utf-8"
    )
    return cond, trials


# --- page tables --------------------------------------------------------------------------


@dataclass(frozen=True)
class Column:
    key: str
    header: str
    kind_of: str | None = None
    """The fmt column whose format to use (default: ``key``)."""


SHOWN = "_shown"
"""A page row's key: {column: text} shown instead of ``display`` of the value."""
TITLE = "_title"
"""A page row's key: {column: explanation} (the HTML cell's title)."""


@dataclass
class Table:
    """One table of the pages: cells are values, shown with ``rig.report.fmt.display``
    unless the row's ``SHOWN`` says otherwise."""

    id: str
    title: str
    columns: list[Column]
    rows: list[dict[str, Any]]
    note: str = ""
    csv_cells: bool = False
    """True: the cells carry their conditions.csv text (data-value) for checking."""
    extra: list[str] = field(default_factory=list)

    def text(self, row: dict[str, Any], col: Column) -> str:
        shown = row.get(SHOWN, {})
        if col.key in shown:
            return shown[col.key]
        return display(col.kind_of or col.key, row.get(col.key))

    def cell_title(self, row: dict[str, Any], col: Column) -> str:
        """Why the cell shows what it shows ('' for a plain value)."""
        return row.get(TITLE, {}).get(col.key, "")


def page_rows(report: Report) -> list[dict[str, Any]]:
    """The conditions.csv rows as the pages show them: the shown label, and "–" for l_6 and
    theta_c where there is no counterweight (the values stay, for the HTML's data-value)."""
    rows = []
    for c, rec in zip(report.conditions, condition_records(report), strict=True):
        shown = {"label": c.shown_label}
        title = {}
        if not c.has_counterweight:
            for key in ("l_6_m", "theta_c_rad"):
                shown[key] = DASH
                title[key] = NO_COUNTERWEIGHT_NOTE
        rows.append({**rec, SHOWN: shown, TITLE: title})
    return rows


def conditions_table(report: Report) -> Table:
    cols = [Column("label", "condition label")] + [
        Column(k, _HEADERS.get(k, k)) for k in CONDITION_COLUMNS
    ]
    ci = "Jeffreys" if report.options.jeffreys else "Wilson"
    test = report.options.test.capitalize()
    note = (
        f"Success: at least {report.protocol.success.min_steps} heel strikes. Rates over "
        f"finished trials (aborts excluded); {ci} 95 % intervals. Model: "
        f"{report.model_trials} Monte Carlo launches per condition (Wilson 95 %). p: "
        f"{test}'s exact test, rig against model; agree: Holm-corrected over the conditions "
        "at 5 % (no: they disagree)."
    )
    if not report.options.model:
        note = f"Success: at least {report.protocol.success.min_steps} heel strikes; "
        note += f"{ci} 95 % intervals. No model (--no-model)."
    if any(not c.has_counterweight for c in report.conditions):
        note += f" l_6 and θ_c read {DASH} where there is {NO_COUNTERWEIGHT_NOTE}."
    return Table("conditions", "Success per condition", cols, page_rows(report), note, True)


_HEADERS = {
    "condition": "#",
    "m_c_kg": "m_c [kg]",
    "l_6_m": "l_6 [m]",
    "theta_c_rad": "θ_c [rad]",
    "trials": "trials",
    "successes": "successes",
    "success_rate": "rate",
    "ci_low": "CI low",
    "ci_high": "CI high",
    "model_p": "model p",
    "model_ci_low": "model CI low",
    "model_ci_high": "model CI high",
    "p_value": "p",
    "agree": "agree",
    "mean_steps": "mean steps",
    "mean_speed_m_s": "speed [m/s]",
    "mean_stride_m": "stride [m]",
}


def gait_table(report: Report) -> Table:
    cols = [
        Column("condition", "#"),
        Column("label", "condition label"),
        Column("mean_speed_m_s", "speed [m/s]"),
        Column("speed_std_m_s", "± sd"),
        Column("mean_stride_m", "stride [m]"),
        Column("stride_std_m", "± sd"),
        Column("mean_period_s", "period [s]"),
        Column("period_std_s", "± sd"),
        Column("energy_per_step_j", "energy [J/step]"),
        Column("specific_resistance", "SR"),
        Column("model_speed_m_s", "model speed [m/s]"),
        Column("model_stride_m", "model stride [m]"),
        Column("model_period_s", "model period [s]"),
        Column("model_energy_per_step_j", "model energy [J/step]"),
        Column("model_specific_resistance", "model SR"),
        Column("model_max_abs_eig", "max |eig|"),
        Column("model_stable", "stable"),
    ]
    note = (
        "Rig: mean ± sample sd over finished trials (period: over every step). Energy: net "
        "actuator work per step, ∫ u1 dl1 + u2 dl2 from /walker/state (– without state data); "
        "SR = energy / (M g stride). Model: the condition's steady gait (limit cycle); max |eig| "
        "of the step map, stable if < 1."
    )
    return Table("gait", "Gait: rig and model", cols, page_rows(report), note)


def survival_table(report: Report) -> Table:
    rows = []
    for c, rec in zip(report.conditions, page_rows(report), strict=True):
        sv = c.summary.survival
        rows.append({**rec, "failures": sv.failures, "censored": sv.censored})
    cols = [
        Column("condition", "#"),
        Column("label", "condition label"),
        Column("trials", "trials"),
        Column("failures", "falls", "trials"),
        Column("censored", "censored", "trials"),
        Column("hazard", "P(fail) per step"),
        Column("hazard_ci_low", "CI low"),
        Column("hazard_ci_high", "CI high"),
        Column("mfpt_steps", "MFPT [steps]"),
        Column("mfpt_ci_low", "CI low"),
        Column("mfpt_ci_high", "CI high"),
        Column("model_hazard", "model P(fail)"),
        Column("model_mfpt_steps", "model MFPT"),
    ]
    note = (
        "Constant-hazard model: failures / attempted steps (Wilson 95 %); mean first-passage "
        "time 1/h − 1 steps. Trials that ended at the track end or max_steps are censored. "
        "Model: its launches, censored at min_steps."
    )
    return Table("survival", "Step survival", cols, rows, note)


def _fit_row(name: str, fit: LogisticFit) -> dict[str, Any]:
    row: dict[str, Any] = {
        "fit": name,
        "formula": fit.formula,
        "status": fit.status,
        "n": fit.n_trials,
        "k": fit.successes,
        "note": fit.note,
    }
    for coef in ("l_6", "m_c"):
        try:
            c = fit.coef(coef)
        except KeyError:
            continue
        row[f"{coef}_est"] = c.estimate
        row[f"{coef}_lo"] = c.ci_low
        row[f"{coef}_hi"] = c.ci_high
        row[f"{coef}_p"] = c.p_value
    return row


def _masses_in_condition_order(report: Report) -> list[float]:
    """The per-mass fits' masses, in the order their first condition comes."""
    fitted = report.trend.per_mass
    first = {}
    for c in report.conditions:
        first.setdefault(round(c.m_c_kg, 9), c.index)
    return sorted(fitted, key=lambda m: (first.get(round(m, 9), math.inf), m))


def trend_table(report: Report) -> Table:
    per_mass = report.trend.per_mass
    rows = [_fit_row(f"m_c = {m:g} kg", per_mass[m]) for m in _masses_in_condition_order(report)]
    rows.append(_fit_row("pooled", report.trend.pooled))
    cols = [
        Column("fit", "fit"),
        Column("formula", "model"),
        Column("status", "status"),
        Column("n", "trials", "trials"),
        Column("k", "successes", "trials"),
        Column("l_6_est", "l_6 slope [1/m]", "coef"),
        Column("l_6_lo", "CI low", "coef"),
        Column("l_6_hi", "CI high", "coef"),
        Column("l_6_p", "p", "p_value"),
        Column("m_c_est", "m_c slope [1/kg]", "coef"),
        Column("m_c_p", "p", "p_value"),
        Column("note", "note"),
    ]
    note = (
        "Logistic regression of success (finished trials) on the counterweight arm l_6, per "
        "mass and pooled with the mass; log-odds per unit, Wald 95 % intervals. A status "
        "other than ok says why there is no fit."
    )
    if any(not c.has_counterweight for c in report.conditions):
        note += " Trials without a counterweight (m_c = 0) are left out: their l_6 means nothing."
    return Table("trend", "Success against counterweight length", cols, rows, note)


def trials_table(report: Report) -> Table:
    rows = []
    for t in report.trials:
        r = t.row
        rows.append(
            {
                "trial": r.trial,
                "attempt": r.attempt,
                "condition": r.condition,
                "outcome": r.outcome,
                "reason": r.reason,
                "steps": r.steps,
                "distance_m": r.distance_m,
                "duration_s": r.duration_s,
                "mean_speed_m_s": r.mean_speed_m_s,
                "mean_stride_m": r.mean_stride_m,
                "mean_period_s": t.desc.mean_period_s,
                "energy_per_step_j": t.desc.energy_per_step_j,
                "mcap_data": t.desc.data,
            }
        )
    cols = [
        Column("trial", "trial", "trials"),
        Column("attempt", "attempt", "trials"),
        Column("condition", "#"),
        Column("outcome", "outcome"),
        Column("reason", "reason"),
        Column("steps", "steps", "trials"),
        Column("distance_m", "distance [m]", "mean_stride_m"),
        Column("duration_s", "duration [s]", "mean_period_s"),
        Column("mean_speed_m_s", "speed [m/s]"),
        Column("mean_stride_m", "stride [m]"),
        Column("mean_period_s", "period [s]"),
        Column("energy_per_step_j", "energy [J/step]"),
        Column("mcap_data", "MCAP"),
    ]
    return Table("trials", "Trials", cols, rows, "Every finished trial attempt (trials.csv).")


def outcomes_table(report: Report) -> Table:
    cols = [
        Column("condition", "#"),
        Column("label", "condition label"),
        Column("successes", "successes"),
        Column("falls", "falls"),
        Column("aborted", "aborted"),
        Column("max_steps_reached", "most steps"),
        Column("fall_reasons", "falls by reason"),
        Column("abort_reasons", "aborts by reason"),
    ]
    note = "Aborted trials (rig faults, the operator) are not walks: they enter no rate."
    return Table("outcomes", "Outcomes", cols, page_rows(report), note)


def page_tables(report: Report) -> list[Table]:
    return [
        conditions_table(report),
        outcomes_table(report),
        gait_table(report),
        survival_table(report),
        trend_table(report),
        trials_table(report),
    ]
