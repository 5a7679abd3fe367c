"""The report's comparisons: each condition against the model (difference, equivalence,
power, a verdict) and conditions against each other (the pairs and trends of the protocol's
``compare:``, or Model 2 against Model 1 by default). Pure functions on numbers and the
protocol; ``rig.report.build`` calls them.

Against the model a condition reads

- ``differs``: Fisher's exact test (Boschloo's with ``--test boschloo``), Holm-corrected over
  the conditions, rejects equal rates at 5 %;
- ``equivalent within ±0.15``: the two one-sided score tests (TOST), Holm-corrected the same
  way, reject a difference of the declared margin or more (``report: {equivalence_margin:
  0.15}``, the default);
- ``differs, within ±0.15`` when both (a small difference that many trials pin down);
- ``inconclusive`` when neither: the session cannot tell. Its ``power`` says how likely it
  was to see a difference as large as the margin, had there been one.

Not rejecting equal rates was once shown as "agree"; with 20 trials the test misses a true
difference of 0.15 most of the time, so that reading is gone from the pages (conditions.csv
keeps its ``agree`` column, "not rejected", for the scripts that read it).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from rig.protocol import Condition, Protocol
from rig.protocol.conditions import ALIASES
from rig.protocol.data import Comparisons, PairComparison, TrendComparison, walker_base_params
from rig.stats import (
    RateComparison,
    compare_rates,
    holm,
    newcombe_difference_interval,
    power_at_margin,
    tost_equivalence,
)
from sim_model.params import READINGS, WalkerParams

if TYPE_CHECKING:
    from rig.stats import ConditionSummary


class Compared(typing.Protocol):
    """What a comparison reads of a condition's result (``rig.report.build.ConditionResult``,
    named structurally: build imports this module, not the other way round)."""

    index: int
    label: str
    shown_label: str
    summary: ConditionSummary


DIFFERS = "differs"
INCONCLUSIVE = "inconclusive"


@dataclass(frozen=True)
class ModelVerdict:
    """One condition against the model's prediction (rig minus model)."""

    difference: float
    diff_ci_low: float
    diff_ci_high: float
    """Newcombe 95 % interval of the difference."""
    tost_p: float
    """TOST p-value that |difference| >= margin (small: equivalent)."""
    power: float
    """Fisher's test's power (5 %, before Holm) against a true rate the margin off the
    model's, the smaller of the two directions."""


def verdict_numbers(k: int, n: int, k_model: int, n_model: int, margin: float) -> ModelVerdict:
    """The difference, its interval, the TOST p and the power for one condition."""
    nan = math.nan
    if n == 0 or n_model == 0:
        return ModelVerdict(nan, nan, nan, nan, nan)
    lo, hi = newcombe_difference_interval(k, n, k_model, n_model)
    return ModelVerdict(
        difference=k / n - k_model / n_model,
        diff_ci_low=lo,
        diff_ci_high=hi,
        tost_p=tost_equivalence(k, n, k_model, n_model, margin).p_value,
        power=power_at_margin(n, n_model, k_model / n_model, margin),
    )


def verdict(differs: bool, equivalent: bool, margin: float) -> str:
    """The verdict from the two Holm-corrected decisions."""
    within = f"within ±{margin:g}"
    if differs:
        return f"{DIFFERS}, {within}" if equivalent else DIFFERS
    return f"equivalent {within}" if equivalent else INCONCLUSIVE


# --- conditions against each other ---------------------------------------------------------


@dataclass(frozen=True)
class PlannedPair:
    """Condition ``a`` against condition ``b`` (indices), and why the report compares them."""

    a: int
    b: int
    alternative: str
    source: str


@dataclass
class PairResult:
    """A planned pair with its numbers; ``p_holm`` over every pair of the report."""

    plan: PlannedPair
    label_a: str
    label_b: str
    stats: RateComparison
    p_holm: float = math.nan


def _close(a: WalkerParams, b: WalkerParams) -> bool:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, float) and isinstance(y, float):
            if not math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12):
                return False
        elif x != y:
            return False
    return True


def _is_preset(protocol: Protocol, c: Condition, name: str) -> bool:
    """The condition's walker is the preset's (with the protocol's controller); the arm's
    length and angle do not count without a counterweight."""
    mine = protocol.params_for(c)
    want = walker_base_params(name, {}, protocol.controller, protocol.success)
    if mine.m_c_kg == 0 and want.m_c_kg == 0:
        mine = mine.replace(l_6_m=want.l_6_m, theta_c_rad=want.theta_c_rad)
    return _close(mine, want)


def paper_models(protocol: Protocol) -> tuple[Condition, Condition] | None:
    """(Model 2, Model 1): the first conditions that are the paper's two walkers (either
    reading of Table I, ``sim_model.params.READINGS``), or None."""
    for m1, m2 in READINGS.values():
        one = next((c for c in protocol.conditions if _is_preset(protocol, c, m1)), None)
        two = next((c for c in protocol.conditions if _is_preset(protocol, c, m2)), None)
        if one is not None and two is not None:
            return two, one
    return None


def _level(protocol: Protocol, c: Condition, field: str) -> float | None:
    if field in ("l_6_m", "theta_c_rad") and c.m_c_kg == 0:
        return None
    value = getattr(protocol.params_for(c), field)
    return float(value) if isinstance(value, int | float) else None


def _trend_pairs(protocol: Protocol, t: TrendComparison) -> list[PlannedPair]:
    """Each level of ``t.vary`` against the reference level, within each group of conditions
    equal in every other parameter."""
    field = ALIASES[t.vary]
    groups: dict[tuple, list[tuple[float, Condition]]] = {}
    for c in protocol.conditions:
        level = _level(protocol, c, field)
        if level is None:
            continue
        rest = dataclasses.asdict(protocol.params_for(c))
        rest.pop(field)
        key = tuple((k, round(v, 12) if isinstance(v, float) else v) for k, v in rest.items())
        groups.setdefault(key, []).append((level, c))
    out = []
    for members in groups.values():
        levels = [x for x, _ in members]
        if len(set(levels)) < 2:
            continue
        if t.reference == "lowest":
            ref_level, what = min(levels), "the lowest"
        elif t.reference == "highest":
            ref_level, what = max(levels), "the highest"
        else:
            ref_level, what = float(t.reference), f"{float(t.reference):g}"
        ref = next((c for x, c in members if math.isclose(x, ref_level, abs_tol=1e-12)), None)
        if ref is None:
            continue
        source = f"each {t.vary} against {what} ({ref_level:g})"
        out += [PlannedPair(c.index, ref.index, t.alternative, source)
                for _, c in members if c.index != ref.index]  # fmt: skip
    return out


def planned_pairs(protocol: Protocol) -> list[PlannedPair]:
    """The comparisons the report makes: the protocol's ``compare:`` (pairs, then trends), or
    without one, Model 2 against Model 1 where both are conditions (two-sided)."""
    index = {c.label: c.index for c in protocol.conditions}
    compare: Comparisons | None = protocol.compare
    if compare is None:
        models = paper_models(protocol)
        if models is None:
            return []
        two, one = models
        return [PlannedPair(two.index, one.index, "two-sided", "Model 2 against Model 1 (default)")]
    out: list[PlannedPair] = []
    pair: PairComparison
    for pair in compare.pairs:
        if pair.a in index and pair.b in index:
            out.append(PlannedPair(index[pair.a], index[pair.b], pair.alternative, "compare.pairs"))
    for t in compare.trends:
        out.extend(_trend_pairs(protocol, t))
    seen, unique = set(), []
    for p in out:  # a pair named twice is tested once
        if (p.a, p.b, p.alternative) not in seen:
            seen.add((p.a, p.b, p.alternative))
            unique.append(p)
    return unique


def compare_conditions(
    plans: list[PlannedPair], conds: Sequence[Compared], two_sided_test: str, alpha: float
) -> list[PairResult]:
    """Every planned pair's numbers, Holm-corrected together (pairs with a p-value)."""
    by_index = {c.index: c for c in conds}
    out = []
    for plan in plans:
        a, b = by_index.get(plan.a), by_index.get(plan.b)
        if a is None or b is None:
            continue
        stats = compare_rates(a.summary.successes, a.summary.trials, b.summary.successes,
                              b.summary.trials, plan.alternative, two_sided_test)  # fmt: skip
        out.append(PairResult(plan, a.shown_label or a.label, b.shown_label or b.label, stats))
    adjusted, _ = holm([r.stats.p_value for r in out], alpha)
    for r, adj in zip(out, adjusted, strict=True):
        r.p_holm = float(adj)
    return out
