"""The tables the report's HTML and Markdown pages show: the conditions.csv rows
(``rig.report.csvfiles``) as the pages show them, and the gait, survival, trend, trials and
outcome tables, so the pages agree with each other and with the CSV files.

Conditions without a counterweight (m_c = 0): the pages show "–" for their l_6 and theta_c
and a label without them (``rig.report.labels``), since no mass hangs on the arm.

Per-condition rows are in condition order (``Report.conditions``), trials in the order they
ran; the trend's per-mass fits in the order of each mass's first condition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rig.report.build import Report
from rig.report.csvfiles import (
    CONDITION_COLUMNS,
    NOT_IDENTIFIABLE,
    comparison_records,
    condition_records,
    pooled_records,
    trend_fits,
    trend_records,
)
from rig.report.fmt import DASH, display
from rig.report.labels import NO_COUNTERWEIGHT_NOTE
from rig.report.steady import TRANSIENT_STEPS, column, steady_records
from rig.stats import FIRTH_BELOW_EVENTS_PER_COEFFICIENT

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
        f"{test}'s exact test, rig against model (two-sided). Verdict: differs where that "
        "test, Holm-corrected over the conditions, rejects at 5 %; equivalent where the "
        f"equivalence test (TOST) shows the rates within ±{report.equivalence_margin:g}; "
        "inconclusive where neither (see the power below): not rejecting is not agreeing."
    )
    if not report.options.model:
        note = f"Success: at least {report.protocol.success.min_steps} heel strikes; "
        note += f"{ci} 95 % intervals. No model (--no-model)."
    note += (
        " Speed, stride (all trials): whole-trial means over every finished trial, falls "
        "and the launch's transient included; the steady gait is in the gait table."
    )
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
    "verdict": "verdict",
    "mean_steps": "mean steps",
    "mean_speed_m_s": "speed, all trials [m/s]",
    "mean_stride_m": "stride, all trials [m]",
}


def model_verdict_table(report: Report) -> Table:
    """Each condition against the model: the difference, the equivalence test, the power."""
    margin = report.equivalence_margin
    cols = [
        Column("condition", "#"),
        Column("label", "condition label"),
        Column("success_rate", "rig rate"),
        Column("model_p", "model rate"),
        Column("difference", "rig − model"),
        Column("diff_ci_low", "CI low"),
        Column("diff_ci_high", "CI high"),
        Column("p_value", "exact p"),
        Column("p_holm", "Holm p"),
        Column("tost_p", f"TOST p (±{margin:g})"),
        Column("tost_p_holm", "Holm p", "tost_p"),
        Column("power", f"power at ±{margin:g}"),
        Column("verdict", "verdict"),
    ]
    source = "the protocol's report.equivalence_margin" if report.protocol.report else (
        "the default; set report: {equivalence_margin: M} in the protocol")  # fmt: skip
    note = (
        "Difference of the success rates with Newcombe's 95 % interval (hybrid score, from "
        f"the two Wilson intervals). Exact p: {report.options.test.capitalize()}'s two-sided "
        "test; Holm-corrected over the conditions: differs below 0.05. TOST p: the larger of "
        f"two one-sided Miettinen-Nurminen score tests of a difference of ±{margin:g} or more "
        f"(margin {margin:g}: {source}), Holm-corrected: equivalent below 0.05. Power: the "
        f"chance that Fisher's test (5 %, before Holm) rejects when the true rate is {margin:g} "
        "above or below the model's (the smaller of the two; exact, over every outcome). "
        "Inconclusive with a low power: more trials are needed, not a conclusion."
    )
    return Table("vs_model", "Rig against model: difference, equivalence, power", cols,
                 page_rows(report), note, csv_cells=True)  # fmt: skip


def pooled_table(report: Report) -> Table:
    """The rig against the model over every condition at once (pooled.csv): a bias shared
    by the conditions, each too few trials to show it alone, shows here."""
    cols = [
        Column("conditions_pooled", "conditions"),
        Column("rig_trials", "rig trials"),
        Column("conditions_rig_below_model", "rig below model"),
        Column("conditions_rig_above_model", "rig above"),
        Column("conditions_rig_equal_model", "equal"),
        Column("sign_test_p", "sign test p"),
        Column("mh_odds_ratio_rig_over_model", "MH odds ratio, rig / model"),
        Column("mh_odds_ratio_ci_low", "CI low"),
        Column("mh_odds_ratio_ci_high", "CI high"),
        Column("cmh_chi2_1df", "CMH χ² (1 df)"),
        Column("cmh_p", "CMH p"),
        Column("breslow_day_tarone_chi2", "Breslow-Day χ²"),
        Column("breslow_day_df", "df"),
        Column("breslow_day_p", "Breslow-Day p"),
    ]
    pc = report.pooled
    note = (
        "Every condition with a prediction at once, the condition as the stratum: does the "
        "rig sit off the model overall? MH odds ratio: the Mantel-Haenszel common odds of a "
        "walk on the rig over the model's (below 1: the rig walks less), Robins-Breslow-"
        "Greenland 95 % interval. CMH p: the Cochran-Mantel-Haenszel test of a common odds "
        "ratio of 1, without continuity correction (at 9 conditions of 20 trials it rejects "
        "4.6-5.1 % of sessions drawn from the model at 5 %; corrected, 2.7-4.1 %). "
        "Breslow-Day (Tarone-adjusted): one odds ratio for every condition, rough with "
        "few trials per condition. Sign test: the conditions where the rig is below the "
        "model among those where it is not equal to it, two-sided exact binomial at 1/2 "
        "(only roughly 1/2 under the null for 20 trials at rates near 0 or 1). Not "
        "Holm-corrected with the rows above, and a small p says the rig is off the model "
        "on the whole, not in which condition: the rows say that, or cannot."
    )
    if pc is not None and pc.informative < pc.conditions:
        note += (
            f" {pc.conditions - pc.informative} of the {pc.conditions} conditions have no "
            "success or no failure on either side and add nothing to MH, CMH or Breslow-Day."
        )
    if pc is not None and pc.or_ci_corrected:
        note += (
            " Every condition's table has its empty cell on the same side, so the odds ratio "
            "is 0 or ∞; the interval's finite end adds 0.5 to each cell of those tables."
        )
    return Table("pooled", "Rig against the model, all conditions pooled", cols,
                 pooled_records(report), note, csv_cells=True)  # fmt: skip


def comparisons_table(report: Report) -> Table:
    """Conditions against each other (comparisons.csv)."""
    cols = [
        Column("label_a", "condition a"),
        Column("label_b", "against b"),
        Column("source", "why"),
        Column("successes_a", "a: walks", "trials"),
        Column("trials_a", "of", "trials"),
        Column("rate_a", "a rate"),
        Column("successes_b", "b: walks", "trials"),
        Column("trials_b", "of", "trials"),
        Column("rate_b", "b rate"),
        Column("difference", "a − b"),
        Column("diff_ci_low", "CI low"),
        Column("diff_ci_high", "CI high"),
        Column("odds_ratio", "odds ratio"),
        Column("or_ci_low", "CI low", "coef"),
        Column("or_ci_high", "CI high", "coef"),
        Column("test", "test"),
        Column("alternative", "hypothesis"),
        Column("p_value", "p"),
        Column("p_holm", "Holm p"),
    ]
    rows = []
    for rec in comparison_records(report):
        alt = {"two-sided": "a ≠ b", "greater": "a > b", "less": "a < b"}[rec["alternative"]]
        rows.append({**rec, SHOWN: {"alternative": alt}})
    note = (
        "Difference of success rates (a − b) with Newcombe's 95 % interval; odds ratio "
        "(odds of a walk in a over b): conditional maximum likelihood with its exact 95 % "
        "interval (0 or ∞ where a cell is empty). Test: two-sided, "
        f"{report.options.test.capitalize()}'s exact test (--test; Fisher's by default); "
        "one-sided (a direction the "
        "protocol's compare: declared), Boschloo's, which one-sided is never less powerful "
        "than Fisher's. Holm p: over the comparisons of this table. Pairs: the protocol's "
        "compare: section, or Model 2 against Model 1 where both are conditions."
    )
    return Table("comparisons", "Conditions compared", cols, rows, note, csv_cells=True)


#: The gait table's quantities beside the model's: (steady quantity, header, fmt kind).
_GAIT_SHOWN = (
    ("speed_m_s", "speed [m/s]", "m_s"),
    ("stride_m", "stride [m]", "m"),
    ("period_s", "period [s]", "s"),
    ("energy_per_step_j", "energy [J/step]", "j"),
)


def _interval(kind: str, low: float, high: float) -> str:
    if not (math.isfinite(low) and math.isfinite(high)):
        return DASH
    return f"{display(kind, low)}–{display(kind, high)}"


def gait_table(report: Report) -> Table:
    """The successes' steady steps beside the model's limit cycle, the falls' steps apart
    (``rig.report.steady``; steady.csv holds the same numbers)."""
    st = column
    cols = [
        Column("condition", "#"),
        Column("label", "condition label"),
        Column("steady_trials_steps", "successes / steady steps", "text"),
    ]
    for q, header, kind in _GAIT_SHOWN:
        name = header.split(" [")[0]
        cols += [
            Column(st("steady", q, "mean"), header, kind),
            Column(f"_ci_{q}", f"{name} 95 % CI", "text"),
            Column(st("steady", q, "sd"), f"{name} sd (steps)", kind),
            Column(f"model_{q}", f"model {header}", kind),
        ]
    cols += [
        Column(st("steady", "specific_resistance", "mean"), "SR", "sr"),
        Column("model_specific_resistance", "model SR", "sr"),
        Column("model_max_abs_eig", "max |eig|"),
        Column("model_stable", "stable"),
        Column("falls_trials_steps", "falls / their steps", "text"),
    ]
    cols += [Column(st("falls", q, "mean"), f"falls' {header}", kind)
             for q, header, kind in _GAIT_SHOWN]  # fmt: skip
    rows = []
    for base, rec in zip(page_rows(report), steady_records(report), strict=True):
        shown, title = dict(base[SHOWN]), dict(base[TITLE])
        for group in ("steady", "falls"):
            n_trials = rec["successes" if group == "steady" else "falls"]
            shown[f"{group}_trials_steps"] = f"{n_trials} / {rec[st(group, 'period_s', 'steps')]}"
        for q, _, kind in _GAIT_SHOWN:
            shown[f"_ci_{q}"] = _interval(kind, rec[st("steady", q, "ci_low")],
                                          rec[st("steady", q, "ci_high")])  # fmt: skip
        if rec[st("steady", "period_s", "steps")] == 0:
            why = ("no successful trial" if rec["successes"] == 0
                   else "no success reached its steady steps")  # fmt: skip
            for q, _, _ in _GAIT_SHOWN:
                title[st("steady", q, "mean")] = f"{why}: the falls' steps are not a gait"
        rows.append({**base, **rec, SHOWN: shown, TITLE: title})
    first = TRANSIENT_STEPS + 1
    note = (
        f"Rig: the successful trials' steady steps, from step {first} on (heel strikes "
        f"counted from 1): the first {TRANSIENT_STEPS} are the launch's transient, where "
        "the energy per step reads up to 2.4 times the later steps' and the periods spread "
        "0.03-0.05 s across trials, against under 0.02 s from step 5 (the virtual robot; "
        "rig.report.steady). "
        "Value: the mean over the trials of each trial's value (period, stride, energy: the "
        "mean of its steady steps; speed: their distance over their time; SR: their net work "
        "over M g times their distance); 95 % CI: Student's t over those trials, the trial "
        "as the unit, as a trial's steps are correlated (– under two trials); sd: over the "
        "steady steps. Energy: net actuator work per step, ∫ u1 dl1 + u2 dl2 from "
        "/walker/state (– without state data). Falls: every step of the trials that fell, "
        "apart (mean of the falls' trial values), never in the steady values; a condition "
        "without a success shows – there, not its falls. Model: the condition's steady gait "
        "(limit cycle); max |eig| of the step map, stable if < 1. steady.csv has every "
        "value, interval and count; conditions.csv's mean_speed_m_s, mean_stride_m, "
        "mean_period_s and energy_per_step_j are whole-trial means over every finished "
        "trial, falls and transient included, kept for the scripts that read them."
    )
    return Table("gait", "Gait: rig and model", cols, rows, note, csv_cells=True)


def survival_table(report: Report) -> Table:
    rows = []
    for rec in page_rows(report):
        shown = dict(rec[SHOWN])
        shown["launch_falls"] = f"{rec['launch_falls']} / {rec['launch_trials']}"
        shown["walking_falls"] = f"{rec['walking_falls']} / {rec['walking_steps_at_risk']}"
        rows.append({**rec, SHOWN: shown})
    cols = [
        Column("condition", "#"),
        Column("label", "condition label"),
        Column("trials", "trials"),
        Column("launch_falls", "launch falls / trials"),
        Column("launch_fail_p", "P(launch fall)"),
        Column("launch_fail_ci_low", "CI low"),
        Column("launch_fail_ci_high", "CI high"),
        Column("walking_falls", "falls / steps after"),
        Column("step_hazard", "P(fall) per step"),
        Column("step_hazard_ci_low", "CI low"),
        Column("step_hazard_ci_high", "CI high"),
        Column("walking_mfpt_steps", "walking MFPT [steps]"),
        Column("walking_mfpt_ci_low", "CI low"),
        Column("walking_mfpt_ci_high", "CI high"),
        Column("model_launch_fail_p", "model P(launch fall)"),
        Column("model_step_hazard", "model P(fall) per step"),
        Column("model_walking_mfpt_steps", "model MFPT"),
    ]
    note = (
        "The launch apart from the walk. Launch: the pushed step and the one after its "
        "impact, i.e. trials that fell before their second heel strike (Wilson 95 %). After "
        "it: falls per step attempted after the second heel strike "
        "(Clopper-Pearson exact 95 %); trials that ended at the track end or max_steps are "
        "censored there. Walking MFPT: the mean first-passage time from that per-step hazard "
        "only, (1 − h)/h heel strikes before a fall once walking; launch falls are not in it "
        "(∞: no fall after a launch). Model: its launches, censored at the success cap "
        f"({report.protocol.success.min_steps} steps). conditions.csv also keeps the older "
        "constant hazard over every step, the launch included (hazard, mfpt_steps)."
    )
    note += (
        " survival.csv: the Kaplan-Meier curve of the figure, at every whole step (at risk, "
        "falls, censored, S and its band, the model's S)."
    )
    return Table("survival", "Step survival", cols, rows, note, csv_cells=True)


#: A trend coefficient's name as the pages show it, with the unit of its slope.
_COEF_SHOWN = {"l_6": "l_6 [1/m]", "m_c": "m_c [1/kg]", "m_c*l_6": "m_c·l_6 [1/(kg m)]"}


def _named_fits(report: Report) -> list:
    """(name, fit) in the trend table's order (``rig.report.csvfiles.trend_fits``)."""
    return [(name, fit) for name, _, fit in trend_fits(report)]


def trend_table(report: Report) -> Table:
    """Every fit the design supports, one row per slope; the others named in the note."""
    rows, left_out = [], []
    for name, fit in _named_fits(report):
        if fit.status in NOT_IDENTIFIABLE:
            left_out.append(f"{name} ({fit.note})")
    for rec in trend_records(report):
        if rec["status"] not in NOT_IDENTIFIABLE and rec["term"] != "intercept":
            rows.append({**rec, SHOWN: {"term": _COEF_SHOWN.get(rec["term"], rec["term"])}})
    cols = [
        Column("fit", "fit"),
        Column("formula", "model"),
        Column("method", "method"),
        Column("n_trials", "trials", "trials"),
        Column("successes", "successes", "trials"),
        Column("term", "slope of"),
        Column("estimate", "estimate", "coef"),
        Column("std_error", "SE", "coef"),
        Column("ci_low", "CI low", "coef"),
        Column("ci_high", "CI high", "coef"),
        Column("lr_p", "LR p"),
        Column("wald_p", "Wald p"),
        Column("note", "note"),
    ]
    note = (
        "Logistic regression of success (finished trials) on the counterweight arm l_6, per "
        "mass, pooled with the mass, and with the counterweight's static moment m_c·l_6 as "
        "its own term; slopes in log-odds per unit. Method: maximum likelihood, or Firth's "
        "penalized likelihood (Jeffreys prior) where the ML estimate does not exist "
        "(separation) or events are few (fewer than "
        f"{FIRTH_BELOW_EVENTS_PER_COEFFICIENT:g} of the rarer outcome per coefficient). CI: "
        "profile-likelihood 95 %; LR p: likelihood-ratio test of a zero slope (both of the "
        "penalized likelihood where Firth's); Wald p for comparison (it errs near separation)."
    )
    if left_out:
        note += " Not identifiable from this design, so not shown: " + "; ".join(left_out) + "."
    if any(not c.has_counterweight for c in report.conditions):
        note += " Trials without a counterweight (m_c = 0) are left out: their l_6 means nothing."
    if report.trend.moment is not None and report.trend.moment.ok:
        note += (
            " Pooled: one l_6 slope for every mass, which a small LR p of the m_c·l_6 term "
            "contradicts (then read the per-mass fits); with the moment term, the l_6 and m_c "
            "slopes are each at the other's zero (l_6's at m_c = 0, outside the trials fitted)."
        )
    note += " trend.csv: every coefficient, the intercepts and Wald intervals too."
    return Table("trend", "Success against counterweight length", cols, rows, note, True)


def trend_tables(report: Report) -> list[Table]:
    """The trend table, or none where nothing varies (no fit the design supports)."""
    table = trend_table(report)
    return [table] if table.rows else []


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
    return Table("trials", "Trials", cols, rows, "Every finished trial attempt (trials.csv).",
                 csv_cells=True)  # fmt: skip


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
    return Table("outcomes", "Outcomes", cols, page_rows(report), note, csv_cells=True)


def calibration_table(report: Report) -> Table:
    """The nominal and the calibrated model side by side (``rig report --calibration``)."""
    cols = [
        Column("label", "condition label"),
        Column("success_rate", "rig rate"),
        Column("ci_low", "rig CI low"),
        Column("ci_high", "rig CI high"),
        Column("model_p", "nominal model p"),
        Column("calibrated_p", "calibrated model p"),
        Column("calibrated_ci_low", "calibrated CI low"),
        Column("calibrated_ci_high", "calibrated CI high"),
        Column("held_out", "held out of the fit"),
    ]
    rows = []
    for c, row in zip(report.conditions, page_rows(report), strict=True):
        p = c.calibrated
        rows.append({**row, "calibrated_p": p.p_success if p else math.nan,
                     "calibrated_ci_low": p.ci_low if p else math.nan,
                     "calibrated_ci_high": p.ci_high if p else math.nan,
                     "held_out": "held out" if c.held_out else ""})  # fmt: skip
    note = (
        f"The calibrated model ({report.calibration}) launches as the recorded trials "
        "did (rig calibrate); a held-out condition was not used to fit it, so its row tests "
        "the calibration."
    )
    return Table("calibration", "Nominal and calibrated model", cols, rows, note)


def _histogram(check) -> str:
    """``0:1 2:3 8:16``: how many trials reached each number of heel strikes."""
    return " ".join(f"{k}:{n}" for k, n in enumerate(check.observed) if n)


def step_check_table(report: Report) -> Table:
    """Each condition's step counts against the model's (and the calibrated model's):
    the predictive check of ``rig.stats.predictive_check``."""
    calibrated = report.calibration is not None
    cols = [
        Column("label", "condition label"),
        Column("steps_observed", "trials by heel strikes reached"),
        Column("observed_mean_steps", "rig mean steps"),
        Column("nominal_mean_steps", "nominal model mean steps"),
        Column("nominal_check_p", "nominal check p"),
    ]
    if calibrated:
        cols += [
            Column("calibrated_mean_steps", "calibrated model mean steps"),
            Column("calibrated_check_p", "calibrated check p"),
            Column("held_out", "held out of the fit"),
        ]
    rows = []
    for c in report.conditions:
        n, k = c.check_nominal, c.check_calibrated
        first = n or k
        if first is None:
            continue
        rows.append({
            "label": c.shown_label or c.label,
            "steps_observed": _histogram(first),
            "observed_mean_steps": first.observed_mean_steps,
            "nominal_mean_steps": n.model_mean_steps if n else math.nan,
            "nominal_check_p": n.p_value if n else math.nan,
            "calibrated_mean_steps": k.model_mean_steps if k else math.nan,
            "calibrated_check_p": k.p_value if k else math.nan,
            "held_out": "held out" if c.held_out else "",
        })  # fmt: skip
    cap = next((c.check_nominal or c.check_calibrated for c in report.conditions
                if c.check_nominal or c.check_calibrated), None)  # fmt: skip
    note = (
        "Not only the success rate: the whole distribution of heel strikes reached "
        f"(capped at {cap.cap if cap else '-'}), against the model's launches. Check p: "
        "the G statistic of the trials' counts against the model's probabilities, referred "
        "to sessions of the same size drawn from the model; a small p says the robot falls "
        "at other steps than the model does, even where the success rates agree."
    )
    return Table("step_check", "Step counts against the model", cols, rows, note)


def claims_table(report: Report) -> Table:
    """The claims file's claims tested on this session (claims.csv; ``rig.report.claims``)."""
    from rig.report.claims import claim_records

    result = report.claims
    cols = [
        Column("claim_what", "claim"),
        Column("claim_conditions", "condition"),
        Column("claim_quantity", "quantity"),
        Column("paper_value", "paper"),
        Column("rig_value", "rig"),
        Column("rig_ci_low", "CI low"),
        Column("rig_ci_high", "CI high"),
        Column("rig_trials", "trials"),
        Column("model_nominal", "model nominal"),
        Column("model_calibrated", "model calibrated"),
        Column("test", "test"),
        Column("p_value", "p"),
        Column("p_holm", "Holm p"),
        Column("tolerance", "tolerance"),
        Column("equivalence_p", "equivalence p"),
        Column("equivalence_p_holm", "Holm p", "equivalence_p"),
        Column("verdict", "verdict"),
        Column("claim_note", "note"),
    ]
    rows = []
    for rec in claim_records(result):
        shown, title = {}, {}
        if rec["claim_kind"] == "trend":
            shown["paper_value"] = "rises" if rec["paper_value"] > 0 else "falls"
        elif rec["claim_kind"] == "steps":
            shown["rig_value"] = (f"{rec['rig_past_steps']}/{rec['rig_trials']} = "
                                  + display("rig_value", rec["rig_value"]))  # fmt: skip
        title["claim_what"] = str(rec["claim_id"])
        rows.append({**rec, SHOWN: shown, TITLE: title})
    why_absent: dict[str, list[str]] = {}
    for cid, why in result.absent if result else ():
        why_absent.setdefault(why, []).append(cid)
    absent = "; ".join(f"{', '.join(ids)} ({why})" for why, ids in why_absent.items())
    min_steps = report.protocol.success.min_steps
    note = (
        f"Claims: {result.source if result else '-'} (rig report --claims FILE|paper|none). "
        "Steps are counted as the paper words each claim: more than K heel strikes, "
        f"whatever the protocol's success criterion (at least {min_steps}); the paper's "
        "'more than 8 steps' is 9 heel strikes or more. Steps claims: the finished trials' "
        "share past K with its 95 % interval, the exact two-sided binomial test against the "
        "paper's probability, and two exact one-sided binomial tests at the tolerance. "
        "Gait values (Tables II, III): each successful trial's value over its steady steps "
        f"(from step {TRANSIENT_STEPS + 1}, as in the gait table; falls are a transient, not "
        "the steady gait the tables give), their mean with its t interval, "
        "the one-sample t-test against the paper's value and TOST at the tolerance "
        "(10 % of the paper's value in paper.yaml: the file's choice, the paper gives no "
        "uncertainty). Trends (Fig. 13): the slope of the successful trials' values on the "
        "parameter within groups of conditions equal in everything else, its t interval "
        "and two-sided t-test. p-values Holm-corrected over the claims shown. Verdict: "
        "differs (the test rejects the paper's value, or the slope has the other sign), "
        "equivalent within the tolerance (the equivalence tests reject), same sign (the "
        "slope is the paper's sign and not zero), inconclusive (neither: not rejecting "
        "is not agreeing). Model: the steps claims over the model's launches (walked on "
        "past the success criterion where a claim counts further), the gait values "
        "from its limit cycle."
    )
    if absent:
        note += f" Not in this session: {absent}."
    return Table("claims", "The paper's claims", cols, rows, note, csv_cells=True)


def page_tables(report: Report) -> list[Table]:
    extra = [calibration_table(report)] if report.calibration else []
    checks = [step_check_table(report)] if any(
        c.check_nominal or c.check_calibrated for c in report.conditions
    ) else []  # fmt: skip
    with_model = any(c.verdict for c in report.conditions)
    return [
        conditions_table(report),
        *([model_verdict_table(report)] if with_model else []),
        *([pooled_table(report)] if with_model and report.pooled else []),
        *([comparisons_table(report)] if report.comparisons else []),
        *([claims_table(report)] if report.claims and report.claims.rows else []),
        *extra,
        *checks,
        outcomes_table(report),
        gait_table(report),
        survival_table(report),
        *trend_tables(report),
        trials_table(report),
    ]
