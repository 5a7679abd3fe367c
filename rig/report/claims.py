"""The paper's claims, tested against the session: each claim of a claims file
(``targets/paper.yaml`` by default, ``rig report --claims FILE|paper|none``) that the
session's conditions can speak to, with the paper's value, the rig's with its 95 % interval,
the model's (nominal and calibrated) and a verdict from a stated test.

Three kinds of claim (the file's format: ``rig.targets``):

- steps (``claims``): "model M walked more than K steps with probability P". Steps are
  counted as the paper words the claim (more than K heel strikes), whatever the protocol's
  success criterion (at least ``min_steps``): the paper's "more than 8" is 9 or more heel
  strikes, where the paper session's criterion counts 8. Test: the exact binomial test
  (two-sided) of the rig's count against P; equivalence: two exact one-sided binomial tests
  at the claim's tolerance (``met_if``). A trial stopped by the rig (track end, max_steps) at
  K heel strikes or fewer cannot say whether it would have gone past K: then there is no test.
- gait values (``value_claims``, Tables II and III): one model's speed, restored energy or
  specific resistance at one amplitude A, from the successful trials (a fall's few steps are
  a transient, not the gait the tables describe): each trial's value over its steady steps
  (``rig.report.steady``: from step 5 on, as the gait table and figures), and their mean with
  its t interval. Test: the one-sample t-test against the paper's value; equivalence: two
  one-sided t-tests at the tolerance (TOST).
- trends (``trend_claims``, Fig. 13): the sign of a quantity's change with l_6 or m_c, over
  the conditions with a counterweight (at the claim's theta_c) that differ in that parameter
  only: the least-squares slope of the successful trials' values within each such group (one
  intercept per group), with its t interval. Verdict: "same sign" where the slope's t-test
  rejects zero and the slope has the paper's sign, "differs" where it rejects with the other
  sign, else "inconclusive".

The p-values of each column (difference, equivalence) are Holm-corrected over the claims
shown. As against the model (``rig.report.compare``), not rejecting is not agreeing: a claim
reads "equivalent" only where the equivalence tests reject, "inconclusive" where neither test
does. Which condition is the paper's Model 1 or Model 2: ``rig.report.compare.paper_models``
(either reading of Table I).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import stats as sps

from rig.protocol import Condition, Protocol
from rig.report.compare import _is_preset, paper_models
from rig.report.steady import trial_steady_values
from rig.stats import CENSORING_REASONS, holm, jeffreys_interval, wilson_interval
from rig.targets import TREND_VARIES, Claim, Targets, Tolerance, TrendClaim, ValueClaim
from sim_model.params import READINGS

if TYPE_CHECKING:
    from rig.predict import Prediction
    from rig.report.results import ConditionResult, TrialEntry

ALPHA = 0.05
SAME_SIGN = "same sign"
DIFFERS = "differs"
INCONCLUSIVE = "inconclusive"
CANNOT_TELL = "cannot tell"
#: Angles within this of a trend claim's theta_c count as that angle (files give 2 decimals).
THETA_TOL_RAD = 0.005

#: A claim's quantity -> (the page's name and unit, the model's Prediction field).
QUANTITY = {
    "speed_m_s": ("speed [m/s]", "speed_m_s"),
    "restored_energy_j": ("restored energy [J/step]", "energy_per_step_j"),
    "specific_resistance": ("specific resistance [-]", "specific_resistance"),
    "step_period_s": ("step period [s]", "period_s"),
    "step_length_m": ("step length [m]", "stride_m"),
}


@dataclass(frozen=True)
class ClaimRow:
    """One claim against the session (a row of the page's table and of claims.csv)."""

    id: str
    kind: str
    """``steps``, ``gait value`` or ``trend``."""
    what: str
    conditions: str
    """The session's condition(s) the claim is tested on (shown labels)."""
    quantity: str
    paper: float
    tolerance: str
    """What ``equivalent`` means here (the file's ``met_if``); '' for a trend."""
    n_trials: int
    """The trials the rig's value stands on."""
    k_trials: int | None
    """Steps claims: the trials that went past the claim's step count."""
    rig_value: float
    rig_ci_low: float
    rig_ci_high: float
    test: str
    p_value: float
    equivalence_p: float
    model_nominal: float
    model_calibrated: float
    note: str = ""
    p_holm: float = math.nan
    equivalence_p_holm: float = math.nan
    verdict: str = ""


@dataclass(frozen=True)
class ClaimsResult:
    """The claims file's rows for this session, and the claims it cannot speak to."""

    source: str
    """The file's name (``paper``) and what it quotes."""
    rows: tuple[ClaimRow, ...]
    absent: tuple[tuple[str, str], ...]
    """(claim id, why it is not tested here)."""


# --- which conditions ------------------------------------------------------------------------


def model_conditions(protocol: Protocol) -> dict[int, Condition]:
    """1 and 2 -> the session's condition that is the paper's Model 1 or Model 2 (either
    reading; both from one reading where the session has the pair)."""
    pair = paper_models(protocol)
    if pair is not None:
        return {1: pair[1], 2: pair[0]}
    out: dict[int, Condition] = {}
    for names in READINGS.values():
        for m, name in enumerate(names, start=1):
            if m not in out:
                hit = next((c for c in protocol.conditions if _is_preset(protocol, c, name)), None)
                if hit is not None:
                    out[m] = hit
    return out


def _amplitude_ok(protocol: Protocol, c: Condition, a_m: float | None) -> bool:
    return a_m is None or math.isclose(protocol.params_for(c).A_m, a_m, abs_tol=1e-9)


def step_caps(targets: Targets, protocol: Protocol) -> dict[int, int]:
    """Condition index -> the Monte Carlo cap a steps claim needs (more_than_steps + 1),
    where it is above the protocol's min_steps (the report's own predictions stop there)."""
    found = model_conditions(protocol)
    out: dict[int, int] = {}
    for cl in targets.claims:
        c = found.get(cl.model)
        need = cl.more_than_steps + 1
        if c is not None and need > protocol.success.min_steps:
            out[c.index] = max(out.get(c.index, 0), need)
    return out


def capped_protocol(protocol: Protocol, caps: Mapping[int, int]) -> Protocol | None:
    """The protocol cut to the conditions of ``caps``, its success criterion at their
    largest cap: the same launches and seed as the report's own predictions, walked further
    (predicted and cached like them); None without a cap."""
    if not caps:
        return None
    keep = tuple(c for c in protocol.conditions if c.index in caps)
    success = dataclasses.replace(protocol.success, min_steps=max(caps.values()))
    return dataclasses.replace(protocol, conditions=keep, success=success)


# --- the tests -------------------------------------------------------------------------------


def _tolerance_text(tol: Tolerance, paper: float) -> str:
    if math.isfinite(tol.low) and math.isfinite(tol.high):
        half = (tol.high - tol.low) / 2
        if math.isclose(tol.low + half, paper, rel_tol=1e-9, abs_tol=1e-12):
            return f"±{half:.3g}"
        return f"{tol.low:.3g}..{tol.high:.3g}"
    return f"≤ {tol.high:.3g}" if math.isinf(tol.low) else f"≥ {tol.low:.3g}"


def binomial_p(k: int, n: int, p0: float) -> float:
    """Exact two-sided binomial test of k of n against p0 (p0 0 or 1: 1 if the count is
    possible under it, else 0)."""
    if p0 <= 0:
        return 1.0 if k == 0 else 0.0
    if p0 >= 1:
        return 1.0 if k == n else 0.0
    return float(sps.binomtest(k, n, p0).pvalue)


def binomial_equivalence_p(k: int, n: int, tol: Tolerance) -> float:
    """The larger of the exact one-sided binomial p-values of rate <= tol.low and rate >=
    tol.high (a bound outside 0..1, or infinite, rejects by itself: p 0)."""
    p_low = float(sps.binom.sf(k - 1, n, tol.low)) if 0 < tol.low < 1 else 0.0
    if tol.low >= 1:
        p_low = 1.0
    p_high = float(sps.binom.cdf(k, n, tol.high)) if 0 < tol.high < 1 else 0.0
    if tol.high <= 0:
        p_high = 1.0
    return max(p_low, p_high)


def t_equivalence_p(x: np.ndarray, tol: Tolerance) -> float:
    """TOST: the larger of the one-sided t-test p-values of mean <= low and mean >= high."""
    p_low = (float(sps.ttest_1samp(x, tol.low, alternative="greater").pvalue)
             if math.isfinite(tol.low) else 0.0)  # fmt: skip
    p_high = (float(sps.ttest_1samp(x, tol.high, alternative="less").pvalue)
              if math.isfinite(tol.high) else 0.0)  # fmt: skip
    return max(p_low, p_high)


def mean_interval(x: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and its t interval (nan bounds under two values)."""
    if x.size == 0:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if x.size < 2:
        return m, math.nan, math.nan
    half = float(sps.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return m, m - half, m + half


@dataclass(frozen=True)
class Slope:
    """A within-group least-squares slope (one intercept per group)."""

    estimate: float
    ci_low: float
    ci_high: float
    p_value: float
    n: int


def within_slope(x: Sequence[float], y: Sequence[float], group: Sequence[object]) -> Slope:
    """Slope of y on x with one intercept per group; its t interval and two-sided p (nan
    where the residual has no degree of freedom or x does not vary within a group)."""
    xv, yv, g = np.asarray(x, float), np.asarray(y, float), list(group)
    xd, yd = xv.copy(), yv.copy()
    for key in set(g):
        sel = np.array([gi == key for gi in g])
        xd[sel] -= xv[sel].mean()
        yd[sel] -= yv[sel].mean()
    sxx = float(xd @ xd)
    nan = math.nan
    if sxx <= 1e-15:
        return Slope(nan, nan, nan, nan, len(g))
    b = float(xd @ yd) / sxx
    dof = len(g) - len(set(g)) - 1
    if dof < 1:
        return Slope(b, nan, nan, nan, len(g))
    s2 = float(((yd - b * xd) ** 2).sum()) / dof
    se = math.sqrt(s2 / sxx)
    if se == 0:
        return Slope(b, b, b, 0.0 if b else 1.0, len(g))
    half = float(sps.t.ppf(0.975, dof)) * se
    return Slope(b, b - half, b + half, float(2 * sps.t.sf(abs(b) / se, dof)), len(g))


# --- the rig's values --------------------------------------------------------------------------


#: A claim's quantity -> its name in ``rig.report.steady``.
STEADY_QUANTITY = {
    "speed_m_s": "speed_m_s",
    "step_length_m": "stride_m",
    "step_period_s": "period_s",
    "restored_energy_j": "energy_per_step_j",
    "specific_resistance": "specific_resistance",
}


def trial_value(t: TrialEntry, quantity: str, total_mass_kg: float, g_m_s2: float) -> float:
    """One trial's quantity over its steady steps (``rig.report.steady``: from step
    ``TRANSIENT_STEPS + 1`` on), as the gait table and figures give it: the tables describe
    the steady walk, not the launch's transient."""
    values = trial_steady_values(t, total_mass_kg, g_m_s2)
    return float(values[STEADY_QUANTITY[quantity]])


def _successful_values(c: ConditionResult, trials, quantity: str, g_m_s2: float) -> np.ndarray:
    v = [trial_value(t, quantity, c.total_mass_kg, g_m_s2) for t in trials
         if t.row.condition == c.index and t.row.outcome == "success"]  # fmt: skip
    a = np.asarray(v, dtype=float)
    return a[np.isfinite(a)]


def _model_value(p: Prediction | None, quantity: str) -> float:
    return float(getattr(p, QUANTITY[quantity][1])) if p is not None else math.nan


def _past(p: Prediction | None, k: int) -> float:
    """The model's fraction of launches past k heel strikes (nan if its cap is not above k)."""
    if p is None or not p.steps_reached or p.min_steps <= k:
        return math.nan
    return float(np.mean(np.asarray(p.steps_reached) > k))


def steps_row(cl: Claim, c: ConditionResult, trials, jeffreys: bool,
              nominal: Prediction | None, calibrated: Prediction | None) -> ClaimRow:  # fmt: skip
    """A steps claim on its condition's finished trials."""
    mine = [t for t in trials if t.row.condition == c.index and t.finished]
    k = sum(t.row.steps > cl.more_than_steps for t in mine)
    stopped = sum(t.row.steps <= cl.more_than_steps and t.row.reason in CENSORING_REASONS
                  for t in mine)  # fmt: skip
    n = len(mine)
    lo, hi = (jeffreys_interval if jeffreys else wilson_interval)(k, n)
    note, p, eq = "", math.nan, math.nan
    if stopped:
        note = (f"{stopped} trial(s) stopped by the rig (track end, max_steps) at "
                f"{cl.more_than_steps} heel strikes or fewer: no test")  # fmt: skip
    elif n:
        p, eq = binomial_p(k, n, cl.paper), binomial_equivalence_p(k, n, cl.met_if)
    return ClaimRow(
        id=cl.id, kind="steps", what=cl.what, conditions=c.shown_label or c.label,
        quantity=f"P(more than {cl.more_than_steps} steps)", paper=cl.paper,
        tolerance=_tolerance_text(cl.met_if, cl.paper), n_trials=n, k_trials=k,
        rig_value=k / n if n else math.nan, rig_ci_low=lo, rig_ci_high=hi,
        test=f"exact binomial, two-sided; {'Jeffreys' if jeffreys else 'Wilson'} interval",
        p_value=p, equivalence_p=eq,
        model_nominal=_past(nominal, cl.more_than_steps),
        model_calibrated=_past(calibrated, cl.more_than_steps), note=note,
    )  # fmt: skip


def value_row(cl: ValueClaim, c: ConditionResult, trials, g_m_s2: float) -> ClaimRow:
    """A Table II/III value on its condition's successful trials."""
    x = _successful_values(c, trials, cl.quantity, g_m_s2)
    m, lo, hi = mean_interval(x)
    p = eq = math.nan
    note = ""
    if x.size >= 2:
        p = float(sps.ttest_1samp(x, cl.paper).pvalue)
        eq = t_equivalence_p(x, cl.met_if)
    else:
        note = f"{x.size} successful trial(s) with a value: no test"
    return ClaimRow(
        id=cl.id, kind="gait value", what=cl.what, conditions=c.shown_label or c.label,
        quantity=QUANTITY[cl.quantity][0], paper=cl.paper,
        tolerance=_tolerance_text(cl.met_if, cl.paper), n_trials=int(x.size), k_trials=None,
        rig_value=m, rig_ci_low=lo, rig_ci_high=hi,
        test="one-sample t, two-sided; TOST", p_value=p, equivalence_p=eq,
        model_nominal=_model_value(c.prediction, cl.quantity),
        model_calibrated=_model_value(c.calibrated, cl.quantity), note=note,
    )  # fmt: skip


def trend_groups(cl: TrendClaim, protocol: Protocol) -> dict[tuple, list[Condition]]:
    """Conditions with a counterweight (at the claim's theta_c) grouped by every parameter
    but the varied one; groups with two levels or more."""
    field = TREND_VARIES[cl.vary]
    groups: dict[tuple, list[Condition]] = {}
    for c in protocol.conditions:
        params = protocol.params_for(c)
        if params.m_c_kg <= 0:
            continue
        if cl.theta_c_rad is not None and abs(params.theta_c_rad - cl.theta_c_rad) > THETA_TOL_RAD:
            continue
        rest = dataclasses.asdict(params)
        rest.pop(field)
        key = tuple((k, round(v, 9) if isinstance(v, float) else v) for k, v in rest.items())
        groups.setdefault(key, []).append(c)
    levels = {k: {round(getattr(protocol.params_for(c), field), 9) for c in v}
              for k, v in groups.items()}  # fmt: skip
    return {k: v for k, v in groups.items() if len(levels[k]) >= 2}


def trend_row(cl: TrendClaim, protocol: Protocol, groups: dict[tuple, list[Condition]],
              by_index: Mapping[int, ConditionResult], trials) -> ClaimRow:  # fmt: skip
    """A trend's slope from the successful trials, and the model's over the same conditions."""
    field = TREND_VARIES[cl.vary]
    x, y, g = [], [], []
    mx: dict[str, list] = {"nominal": [], "calibrated": []}
    labels = []
    for gi, (_, members) in enumerate(groups.items()):
        for c in members:
            res = by_index.get(c.index)
            if res is None:
                continue
            labels.append(res.shown_label or res.label)
            params = protocol.params_for(c)
            level = float(getattr(params, field))
            for v in _successful_values(res, trials, cl.quantity, params.g_m_s2):
                x.append(level)
                y.append(float(v))
                g.append(gi)
            for which, pred in (("nominal", res.prediction), ("calibrated", res.calibrated)):
                mv = _model_value(pred, cl.quantity)
                if math.isfinite(mv):
                    mx[which].append((level, mv, gi))
    s = within_slope(x, y, g)
    model = {w: within_slope(*zip(*v, strict=True)).estimate if len(v) >= 2 else math.nan
             for w, v in mx.items()}  # fmt: skip
    name, unit = QUANTITY[cl.quantity][0].rstrip("]").split(" [")
    per = {"l_6": "m", "m_c": "kg"}[cl.vary]
    return ClaimRow(
        id=cl.id, kind="trend", what=cl.what, conditions=", ".join(labels),
        quantity=f"slope of {name} on {cl.vary} [{unit} per {per}]",
        paper=float(cl.sign), tolerance="", n_trials=s.n, k_trials=None,
        rig_value=s.estimate, rig_ci_low=s.ci_low, rig_ci_high=s.ci_high,
        test="t-test of the within-group slope, two-sided", p_value=s.p_value,
        equivalence_p=math.nan, model_nominal=model["nominal"],
        model_calibrated=model["calibrated"],
        note="" if math.isfinite(s.p_value) else "too few successful trials for a slope",
    )  # fmt: skip


# --- verdicts ----------------------------------------------------------------------------------


def claim_verdict(row: ClaimRow) -> str:
    """From the Holm-corrected decisions (see the module docstring)."""
    if row.kind == "trend":
        if not row.p_holm < ALPHA:
            return INCONCLUSIVE if math.isfinite(row.p_holm) else CANNOT_TELL
        return SAME_SIGN if np.sign(row.rig_value) == np.sign(row.paper) else DIFFERS
    if not math.isfinite(row.p_holm):
        return CANNOT_TELL
    differs = row.p_holm < ALPHA
    equivalent = row.equivalence_p_holm < ALPHA
    within = f"within {row.tolerance}"
    if differs:
        return f"{DIFFERS}, {within}" if equivalent else DIFFERS
    return f"equivalent {within}" if equivalent else INCONCLUSIVE


def _with_holm(rows: list[ClaimRow]) -> list[ClaimRow]:
    adj, _ = holm([r.p_value for r in rows], ALPHA)
    eq_adj, _ = holm([r.equivalence_p for r in rows], ALPHA)
    out = []
    for r, a, e in zip(rows, adj, eq_adj, strict=True):
        r = dataclasses.replace(r, p_holm=float(a), equivalence_p_holm=float(e))
        out.append(dataclasses.replace(r, verdict=claim_verdict(r)))
    return out


def evaluate_claims(
    targets: Targets,
    protocol: Protocol,
    conds: Sequence[ConditionResult],
    trials: Sequence[TrialEntry],
    jeffreys: bool = False,
    capped_nominal: Mapping[int, Prediction] | None = None,
    capped_calibrated: Mapping[int, Prediction] | None = None,
) -> ClaimsResult:
    """Every claim of ``targets`` this session can speak to, tested (see the module
    docstring); ``capped_*``: the model's launches walked past min_steps (``cap_predictions``),
    for the steps claims above it."""
    by_index = {c.index: c for c in conds}
    found = model_conditions(protocol)
    rows: list[ClaimRow] = []
    absent: list[tuple[str, str]] = []

    def condition_for(cid: str, model: int, a_m: float | None) -> ConditionResult | None:
        c = found.get(model)
        if c is None:
            absent.append((cid, f"no Model {model} condition in this session"))
            return None
        if not _amplitude_ok(protocol, c, a_m):
            absent.append((cid, f"for A = {a_m:g} m, this session's is "
                                f"{protocol.params_for(c).A_m:g} m"))  # fmt: skip
            return None
        res = by_index.get(c.index)
        if res is None or res.summary.trials == 0:
            absent.append((cid, f"Model {model} has no finished trial"))
            return None
        return res

    for cl in targets.claims:
        res = condition_for(cl.id, cl.model, None)
        if res is not None:
            nom = res.prediction
            cal = res.calibrated
            if nom is not None and nom.min_steps <= cl.more_than_steps:
                nom = (capped_nominal or {}).get(res.index)
            if cal is not None and cal.min_steps <= cl.more_than_steps:
                cal = (capped_calibrated or {}).get(res.index)
            rows.append(steps_row(cl, res, trials, jeffreys, nom, cal))
    for vc in targets.value_claims:
        res = condition_for(vc.id, vc.model, vc.A_m)
        if res is not None:
            params = protocol.params_for(found[vc.model])
            rows.append(value_row(vc, res, trials, params.g_m_s2))
    for tc in targets.trend_claims:
        groups = trend_groups(tc, protocol)
        if not groups:
            at = f" at θ_c {tc.theta_c_rad:g} rad" if tc.theta_c_rad is not None else ""
            absent.append((tc.id, f"no conditions{at} that differ in {tc.vary} alone"))
            continue
        rows.append(trend_row(tc, protocol, groups, by_index, trials))
    source = targets.name + (f" ({targets.source})" if targets.source else "")
    return ClaimsResult(source, tuple(_with_holm(rows)), tuple(absent))


# --- claims.csv ------------------------------------------------------------------------------

#: claims.csv, one row per claim the pages show, in this order.
CLAIM_COLUMNS: tuple[str, ...] = (
    "claim_id",
    "claim_kind",
    "claim_what",
    "claim_conditions",
    "claim_quantity",
    "paper_value",
    "tolerance",
    "rig_trials",
    "rig_past_steps",
    "rig_value",
    "rig_ci_low",
    "rig_ci_high",
    "test",
    "p_value",
    "p_holm",
    "equivalence_p",
    "equivalence_p_holm",
    "verdict",
    "model_nominal",
    "model_calibrated",
    "claim_note",
)


def claim_records(result: ClaimsResult | None) -> list[dict[str, object]]:
    """claims.csv's rows as values (none without claims)."""
    if result is None:
        return []
    return [
        {
            "claim_id": r.id,
            "claim_kind": r.kind,
            "claim_what": r.what,
            "claim_conditions": r.conditions,
            "claim_quantity": r.quantity,
            "paper_value": r.paper,
            "tolerance": r.tolerance,
            "rig_trials": r.n_trials,
            "rig_past_steps": r.k_trials,
            "rig_value": r.rig_value,
            "rig_ci_low": r.rig_ci_low,
            "rig_ci_high": r.rig_ci_high,
            "test": r.test,
            "p_value": r.p_value,
            "p_holm": r.p_holm,
            "equivalence_p": r.equivalence_p,
            "equivalence_p_holm": r.equivalence_p_holm,
            "verdict": r.verdict,
            "model_nominal": r.model_nominal,
            "model_calibrated": r.model_calibrated,
            "claim_note": r.note,
        }
        for r in result.rows
    ]
