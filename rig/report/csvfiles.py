"""The report's CSV files: conditions.csv (one row per condition, CONDITION_COLUMNS first),
comparisons.csv (one row per comparison between two conditions, COMPARISON_COLUMNS),
pooled.csv (the rig against the model over every condition at once, POOLED_COLUMNS) and
trials.csv enriched with each trial's gait descriptors, survival.csv (the Kaplan-Meier curve
of the steps reached, one row per condition and whole step: SURVIVAL_COLUMNS) and trend.csv
(every coefficient of the logistic trend fits: TREND_COLUMNS; written only where the page
shows a trend table). The pages' tables (``rig.report.tables``) show the same rows, so pages
and files agree.

Survival: ``hazard`` and ``mfpt_steps`` keep their meaning (one constant hazard over every
attempted step, the launch included), for the scripts that read them; ``launch_fail_p``
(falls before the second heel strike: ``rig.stats.LAUNCH_STEPS``), ``step_hazard`` (per
step after it) and ``walking_mfpt_steps`` (from ``step_hazard`` only) are the ones the
pages show.

Gait: conditions.csv's ``mean_speed_m_s``, ``mean_stride_m`` (and ``speed_std_m_s``,
``stride_std_m``), ``mean_period_s``, ``period_std_s``, ``energy_per_step_j`` and
``specific_resistance`` are whole-trial means over every finished trial, falls and the
launch's transient included, kept as they were for the scripts that read them
(``rig.report.across``, ``rig.export``); the pages show them as "all trials". The steady
gait (the successes' steps after the transient, the falls' steps apart) is steady.csv
(``rig.report.steady``), which the gait table shows.

conditions.csv's ``verdict`` (differs, equivalent, inconclusive: ``rig.report.compare``)
replaced ``agree`` among the first columns; ``agree`` ("not rejected", which is not
agreement) stays among the extras for the scripts that read it by name.

Conditions without a counterweight (m_c = 0): the CSV files keep the numbers and the
protocol's label, by choice: they are the parameters the model ran with, and trials.csv
(written by ``rig run``) holds the same numbers for the same trials, so the two files join
and group on them without special cases; l_6_m and theta_c_rad stay plain floats for
analysis (no text among them, and no nan, which would say a setting is unknown when it is
known and merely irrelevant). ``m_c_kg == 0`` marks the rows where they do not matter.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from rig.report.build import ConditionResult, Report
from rig.report.fmt import csv_text
from rig.session import COLUMNS as TRIAL_COLUMNS
from rig.stats import CENSORING_REASONS, LogisticFit, StepSurvival, model_step_survival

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
    "verdict",
    "mean_steps",
    "mean_speed_m_s",
    "mean_stride_m",
)
CONDITION_EXTRAS: tuple[str, ...] = (
    "label",
    "difference",
    "diff_ci_low",
    "diff_ci_high",
    "equivalence_margin",
    "tost_p",
    "tost_p_holm",
    "power",
    "agree",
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
    "launch_trials",
    "launch_falls",
    "launch_fail_p",
    "launch_fail_ci_low",
    "launch_fail_ci_high",
    "walking_falls",
    "walking_steps_at_risk",
    "step_hazard",
    "step_hazard_ci_low",
    "step_hazard_ci_high",
    "walking_mfpt_steps",
    "walking_mfpt_ci_low",
    "walking_mfpt_ci_high",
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
    "model_launch_fail_p",
    "model_step_hazard",
    "model_walking_mfpt_steps",
    "model_no_gait_reason",
    "fall_reasons",
    "abort_reasons",
)
#: comparisons.csv: condition a against condition b (difference a - b, odds of a over b).
COMPARISON_COLUMNS: tuple[str, ...] = (
    "a",
    "b",
    "label_a",
    "label_b",
    "source",
    "trials_a",
    "successes_a",
    "rate_a",
    "trials_b",
    "successes_b",
    "rate_b",
    "difference",
    "diff_ci_low",
    "diff_ci_high",
    "odds_ratio",
    "or_ci_low",
    "or_ci_high",
    "test",
    "alternative",
    "p_value",
    "p_holm",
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


def model_survival(c: ConditionResult) -> StepSurvival | None:
    """The model's step survival from its launches (those that reached min_steps censored
    there); None without a prediction that kept its steps."""
    p = c.prediction
    if p is None or not p.steps_reached:
        return None
    return model_step_survival(p.steps_reached, p.min_steps)


def _survival_record(sv: StepSurvival, m: StepSurvival | None) -> dict[str, Any]:
    """The survival columns: the older constant hazard (launch included, kept for scripts),
    then the launch apart from the walk after it."""
    return {
        "hazard": sv.hazard,
        "hazard_ci_low": sv.hazard_ci_low,
        "hazard_ci_high": sv.hazard_ci_high,
        "mfpt_steps": sv.mfpt_steps,
        "mfpt_ci_low": sv.mfpt_ci_low,
        "mfpt_ci_high": sv.mfpt_ci_high,
        "launch_trials": sv.launch_trials,
        "launch_falls": sv.launch_failures,
        "launch_fail_p": sv.launch_fail_p,
        "launch_fail_ci_low": sv.launch_fail_ci_low,
        "launch_fail_ci_high": sv.launch_fail_ci_high,
        "walking_falls": sv.walking_failures,
        "walking_steps_at_risk": sv.walking_steps_at_risk,
        "step_hazard": sv.step_hazard,
        "step_hazard_ci_low": sv.step_hazard_ci_low,
        "step_hazard_ci_high": sv.step_hazard_ci_high,
        "walking_mfpt_steps": sv.walking_mfpt_steps,
        "walking_mfpt_ci_low": sv.walking_mfpt_ci_low,
        "walking_mfpt_ci_high": sv.walking_mfpt_ci_high,
        "model_hazard": m.hazard if m else NAN,
        "model_mfpt_steps": m.mfpt_steps if m else NAN,
        "model_launch_fail_p": m.launch_fail_p if m else NAN,
        "model_step_hazard": m.step_hazard if m else NAN,
        "model_walking_mfpt_steps": m.walking_mfpt_steps if m else NAN,
    }


def condition_record(c: ConditionResult, report: Report) -> dict[str, Any]:
    """One conditions.csv row as values (CONDITION_COLUMNS, then CONDITION_EXTRAS)."""
    s, p, sv = c.summary, c.prediction, c.summary.survival
    lo, hi = c.ci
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
        "verdict": c.verdict,
        "mean_steps": s.steps_mean,
        "mean_speed_m_s": s.speed_mean_m_s,
        "mean_stride_m": s.stride_mean_m,
        "label": c.label,
        "difference": c.difference,
        "diff_ci_low": c.diff_ci_low,
        "diff_ci_high": c.diff_ci_high,
        "equivalence_margin": report.equivalence_margin if p else NAN,
        "tost_p": c.tost_p,
        "tost_p_holm": c.tost_p_holm,
        "power": c.power,
        "agree": c.agree,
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
        **_survival_record(sv, model_survival(c)),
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
        "model_no_gait_reason": p.no_gait_reason if p else "",
        "fall_reasons": _reasons(s.fall_reasons),
        "abort_reasons": _reasons(s.abort_reasons),
    }


def condition_records(report: Report) -> list[dict[str, Any]]:
    return [condition_record(c, report) for c in report.conditions]


def comparison_records(report: Report) -> list[dict[str, Any]]:
    """One comparisons.csv row per comparison between conditions, as values."""
    out = []
    for r in report.comparisons:
        st = r.stats
        out.append({
            "a": r.plan.a,
            "b": r.plan.b,
            "label_a": r.label_a,
            "label_b": r.label_b,
            "source": r.plan.source,
            "trials_a": st.n1,
            "successes_a": st.k1,
            "rate_a": st.rate1,
            "trials_b": st.n2,
            "successes_b": st.k2,
            "rate_b": st.rate2,
            "difference": st.difference,
            "diff_ci_low": st.diff_ci_low,
            "diff_ci_high": st.diff_ci_high,
            "odds_ratio": st.odds.estimate,
            "or_ci_low": st.odds.ci_low,
            "or_ci_high": st.odds.ci_high,
            "test": st.test,
            "alternative": st.alternative,
            "p_value": st.p_value,
            "p_holm": r.p_holm,
        })  # fmt: skip
    return out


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


def write_csv(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> Path:
    """One report CSV (``csv_string``) written to ``path``; the path back."""
    path.write_text(csv_string(columns, rows), encoding="utf-8")
    return path


def write_comparisons_csv(report: Report, out: Path) -> Path:
    """comparisons.csv in ``out`` (its header alone when nothing is compared)."""
    return write_csv(out / "comparisons.csv", COMPARISON_COLUMNS, comparison_records(report))


def write_claims_csv(report: Report, out: Path) -> Path:
    """claims.csv in ``out``: the page's claims table (its header alone without claims)."""
    from rig.report.claims import CLAIM_COLUMNS, claim_records

    return write_csv(out / "claims.csv", CLAIM_COLUMNS, claim_records(report.claims))


def write_steady_csv(report: Report, out: Path) -> Path:
    """steady.csv in ``out``: the gait table's steady values and the falls' apart, one row
    per condition (``rig.report.steady``: STEADY_COLUMNS, units in the names)."""
    from rig.report.steady import STEADY_COLUMNS, steady_records

    return write_csv(out / "steady.csv", STEADY_COLUMNS, steady_records(report))


#: pooled.csv: the rig against the model over every condition with a prediction, one row
#: (``rig.stats.PooledComparison``; the header alone with fewer than two such conditions).
POOLED_COLUMNS: tuple[str, ...] = (
    "conditions_pooled",
    "conditions_informative",
    "rig_trials",
    "rig_successes",
    "model_launches",
    "conditions_rig_below_model",
    "conditions_rig_above_model",
    "conditions_rig_equal_model",
    "sign_test_p",
    "mh_odds_ratio_rig_over_model",
    "mh_odds_ratio_ci_low",
    "mh_odds_ratio_ci_high",
    "mh_odds_ratio_ci_method",
    "cmh_chi2_1df",
    "cmh_p",
    "breslow_day_tarone_chi2",
    "breslow_day_df",
    "breslow_day_p",
)


def pooled_records(report: Report) -> list[dict[str, Any]]:
    """pooled.csv's row (none without a pooled comparison)."""
    pc = report.pooled
    if pc is None:
        return []
    method = "Robins-Breslow-Greenland 95 %"
    if pc.or_ci_corrected:
        method += ", finite end with 0.5 added to tables with an empty cell"
    return [{
        "conditions_pooled": pc.conditions,
        "conditions_informative": pc.informative,
        "rig_trials": pc.rig_trials,
        "rig_successes": pc.rig_successes,
        "model_launches": pc.model_launches,
        "conditions_rig_below_model": pc.below,
        "conditions_rig_above_model": pc.above,
        "conditions_rig_equal_model": pc.ties,
        "sign_test_p": pc.sign_p,
        "mh_odds_ratio_rig_over_model": pc.odds_ratio,
        "mh_odds_ratio_ci_low": pc.or_ci_low,
        "mh_odds_ratio_ci_high": pc.or_ci_high,
        "mh_odds_ratio_ci_method": method,
        "cmh_chi2_1df": pc.cmh_chi2,
        "cmh_p": pc.cmh_p,
        "breslow_day_tarone_chi2": pc.homogeneity_chi2,
        "breslow_day_df": pc.homogeneity_df,
        "breslow_day_p": pc.homogeneity_p,
    }]  # fmt: skip


def write_pooled_csv(report: Report, out: Path) -> Path:
    """pooled.csv in ``out``: the page's pooled table (its header alone without one)."""
    return write_csv(out / "pooled.csv", POOLED_COLUMNS, pooled_records(report))


#: survival.csv: the Kaplan-Meier curve of the steps reached, one row per condition and whole
#: step (the launch and the per-step hazard after it are conditions.csv's launch_fail_* and
#: step_hazard_* columns, not repeated here).
SURVIVAL_COLUMNS: tuple[str, ...] = (
    "condition",
    "label",
    "step",
    "at_risk",
    "falls",
    "censored",
    "survival",
    "std_error",
    "band_low",
    "band_high",
    "model_survival",
)


def _km_counts(steps: list[int], failed: list[bool], k: int) -> tuple[int, int]:
    """(falls, censored) at step ``k``: falls attempting step k (after k - 1 heel strikes),
    trials censored having reached k, so that at_risk(k + 1) = at_risk(k) - both."""
    falls = sum(1 for s, f in zip(steps, failed, strict=True) if f and s + 1 == k)
    censored = sum(1 for s, f in zip(steps, failed, strict=True) if not f and s == k)
    return falls, censored


def survival_records(report: Report) -> list[dict[str, Any]]:
    """survival.csv's rows: each condition's S(k) = P(at least k heel strikes) with its
    Greenwood error and log-log band at k = 0, 1, ... (the survival figure's points), and
    the model's S(k) up to its success cap (nan past it or without a model). A rig column is
    nan (at_risk 0) past the rig's last trial where the model's curve runs further."""
    out = []
    for c in report.conditions:
        sv, m = c.summary.survival, model_survival(c)
        done = [t.row for t in report.trials if t.row.condition == c.index and t.finished]
        steps = [r.steps for r in done]
        failed = [r.reason not in CENSORING_REASONS for r in done]
        model_s = m.km_survival if m else ()
        for k in range(max(len(sv.km_steps), len(model_s))):
            rig = k < len(sv.km_steps)
            falls, censored = _km_counts(steps, failed, k) if rig else (0, 0)
            out.append({
                "condition": c.index,
                "label": c.shown_label or c.label,
                "step": k,
                "at_risk": sv.km_at_risk[k] if rig else 0,
                "falls": falls,
                "censored": censored,
                "survival": sv.km_survival[k] if rig else NAN,
                "std_error": sv.km_std_error[k] if rig else NAN,
                "band_low": sv.km_ci_low[k] if rig else NAN,
                "band_high": sv.km_ci_high[k] if rig else NAN,
                "model_survival": model_s[k] if k < len(model_s) else NAN,
            })  # fmt: skip
    return out


def write_survival_csv(report: Report, out: Path) -> Path:
    """survival.csv in ``out`` (its header alone where no condition has a finished trial)."""
    return write_csv(out / "survival.csv", SURVIVAL_COLUMNS, survival_records(report))


#: trend.csv: every coefficient of every trend fit (rig.stats.logistic_trend), the intercepts
#: and the fits the design cannot identify included (their numbers nan, ``note`` says why).
TREND_COLUMNS: tuple[str, ...] = (
    "fit",
    "m_c_kg",
    "formula",
    "term",
    "estimate_unit",
    "estimate",
    "std_error",
    "ci_low",
    "ci_high",
    "ci_kind",
    "lr_statistic",
    "lr_p",
    "wald_ci_low",
    "wald_ci_high",
    "wald_p",
    "method",
    "separated",
    "n_trials",
    "successes",
    "status",
    "note",
)
#: Fits that cannot be made from this design: trend.csv keeps them, the page names them.
NOT_IDENTIFIABLE = ("empty", "single_value", "rank_deficient")
#: A term's estimate: log-odds of success per unit of its variable.
_TERM_UNIT = {
    "intercept": "log-odds",
    "l_6": "log-odds/m",
    "m_c": "log-odds/kg",
    "m_c*l_6": "log-odds/(kg m)",
}


def trend_fits(report: Report) -> list[tuple[str, float, LogisticFit]]:
    """(name, mass [kg] or nan, fit): the per-mass fits in the order of each mass's first
    condition, then the pooled and the moment fits (the trend table's order)."""
    t = report.trend
    first: dict[float, int] = {}
    for c in report.conditions:
        first.setdefault(round(c.m_c_kg, 9), c.index)
    masses = sorted(t.per_mass, key=lambda m: (first.get(round(m, 9), math.inf), m))
    fits = [(f"m_c = {m:g} kg", m, t.per_mass[m]) for m in masses]
    fits.append(("pooled", NAN, t.pooled))
    if t.moment is not None:
        fits.append(("pooled + moment", NAN, t.moment))
    return fits


def fit_method(fit: LogisticFit) -> str:
    """How the fit was made, in words (the page shows the same)."""
    if fit.method == "firth":
        return "Firth (separation)" if fit.separated else "Firth (few events)"
    return "ML" if fit.method == "ml" else ""


def trend_records(report: Report) -> list[dict[str, Any]]:
    """trend.csv's rows: one per coefficient of every fit, in the trend table's order."""
    out = []
    for name, mass, fit in trend_fits(report):
        kind = ""
        if fit.ok:
            kind = "profile penalized likelihood (Firth) 95 %" if fit.method == "firth" else (
                "profile likelihood 95 %")  # fmt: skip
        for c in fit.coefficients:
            out.append({
                "fit": name,
                "m_c_kg": mass,
                "formula": fit.formula,
                "term": c.name,
                "estimate_unit": _TERM_UNIT.get(c.name, ""),
                "estimate": c.estimate,
                "std_error": c.std_error,
                "ci_low": c.ci_low,
                "ci_high": c.ci_high,
                "ci_kind": kind,
                "lr_statistic": c.lr_statistic,
                "lr_p": c.p_value,
                "wald_ci_low": c.wald_ci_low,
                "wald_ci_high": c.wald_ci_high,
                "wald_p": c.wald_p,
                "method": fit_method(fit),
                "separated": fit.separated,
                "n_trials": fit.n_trials,
                "successes": fit.successes,
                "status": fit.status,
                "note": fit.note if fit.ok else f"{fit.status}: {fit.note}",
            })  # fmt: skip
    return out


def trend_shown(records: list[dict[str, Any]]) -> bool:
    """The page shows a trend table: some fit the design supports (not where nothing varies)."""
    return any(r["status"] not in NOT_IDENTIFIABLE for r in records)


def write_trend_csv(report: Report, out: Path) -> Path | None:
    """trend.csv in ``out`` where the page shows a trend table, else None (and an earlier
    report's trend.csv removed, so the folder never holds a fit this session did not make)."""
    path = out / "trend.csv"
    records = trend_records(report)
    if not trend_shown(records):
        path.unlink(missing_ok=True)
        return None
    return write_csv(path, TREND_COLUMNS, records)


def write_csvs(report: Report, out: Path) -> tuple[Path, Path]:
    """conditions.csv, trials.csv, claims.csv, pooled.csv, steady.csv, survival.csv and
    trend.csv (where the page shows a trend table) in ``out`` (the first two returned)."""
    cond = write_csv(out / "conditions.csv", CONDITION_COLUMNS + CONDITION_EXTRAS,
                     condition_records(report))  # fmt: skip
    trials = write_csv(out / "trials.csv", TRIAL_COLUMNS + TRIAL_EXTRAS, trial_records(report))
    write_claims_csv(report, out)
    write_pooled_csv(report, out)
    write_steady_csv(report, out)
    write_survival_csv(report, out)
    write_trend_csv(report, out)
    return cond, trials
