"""Success statistics for the post-trial report: pure functions, no I/O.

- binomial intervals (Wilson, statsmodels'; Jeffreys, with the boundary rule statsmodels
  lacks) of a success rate;
- an exact two-sample test of the rig's success rate against the model's (or of two
  conditions'), and Holm's step-down correction over the conditions (statsmodels');
- two rates compared: the difference with Newcombe's interval, the conditional odds ratio
  with its exact interval, the Miettinen-Nurminen score test of a non-zero difference and the
  equivalence test made of two of them (TOST), and the exact power of Fisher's test;
- the rig against the model over every condition at once (Mantel-Haenszel, Cochran-Mantel-
  Haenszel, Breslow-Day, the sign test of the directions);
- the trend of success with the counterweight arm (logistic regression, Firth-penalized where
  separation threatens, with profile-likelihood intervals and likelihood-ratio tests);
- a predictive check of each condition's step counts against the model's;
- the survival of steps: the launch's failure probability apart from the per-step hazard
  after it, the walk's mean first-passage time, the Kaplan-Meier curve with its band, with
  trials that walked to the track end or to max_steps right-censored;
- a per-condition summary of the finished trials.

statsmodels is imported by the functions that use it (a second of imports).

Trial outcomes are those of ``rig.records``: ``success``, ``fall``, ``abort``. Aborted
trials are rig faults or the operator, not walking failures: they are counted apart and
never enter a rate.

One module (about 850 lines): each function is short and pure, and they share the
outcome rules above; the report's tests check them against statsmodels and scipy here.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy import stats as sps
from scipy.optimize import linprog

#: Reasons that end a walk without a fall: such trials are right-censored in the step survival.
CENSORING_REASONS = frozenset({"track_end", "max_steps"})

# --------------------------------------------------------------------------------------
# intervals


def _check_counts(k: int, n: int) -> tuple[int, int]:
    if int(k) != k or int(n) != n or n < 0 or not 0 <= k <= n:
        raise ValueError(f"need integers 0 <= k <= n, got k={k}, n={n}")
    return int(k), int(n)


def _z(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    return float(sps.norm.ppf(0.5 + confidence / 2.0))


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of k successes in n trials: good coverage even at 0/n and n/n,
    where the Wald interval collapses to a point. (nan, nan) for n = 0.

    statsmodels' ``proportion_confint(method="wilson")``, with its bounds exactly 0 at
    k = 0 and 1 at k = n (where its arithmetic may leave a rounding error)."""
    from statsmodels.stats.proportion import proportion_confint

    k, n = _check_counts(k, n)
    _z(confidence)
    if n == 0:
        return math.nan, math.nan
    lo, hi = proportion_confint(k, n, alpha=1.0 - confidence, method="wilson")
    return (0.0 if k == 0 else float(lo)), (1.0 if k == n else float(hi))


def jeffreys_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Equal-tailed Jeffreys interval (Beta(k + 1/2, n - k + 1/2) quantiles), with Brown, Cai
    & DasGupta's boundary rule lo = 0 at k = 0 and hi = 1 at k = n (statsmodels' plain
    quantiles would exclude the observed 0/n or n/n). (nan, nan) for n = 0."""
    k, n = _check_counts(k, n)
    _z(confidence)
    if n == 0:
        return math.nan, math.nan
    a = (1.0 - confidence) / 2.0
    lo = 0.0 if k == 0 else float(sps.beta.ppf(a, k + 0.5, n - k + 0.5))
    hi = 1.0 if k == n else float(sps.beta.ppf(1.0 - a, k + 0.5, n - k + 0.5))
    return lo, hi


# --------------------------------------------------------------------------------------
# rig against model


@lru_cache(maxsize=4096)
def _exact_p(k1: int, n1: int, k2: int, n2: int, method: str, alternative: str) -> float:
    if method == "fisher":
        table = [[k1, n1 - k1], [k2, n2 - k2]]  # Fisher's conditions on both margins
        return float(sps.fisher_exact(table, alternative=alternative).pvalue)
    if k1 + k2 in (0, n1 + n2):
        # both rates 0 or both 1: no evidence of a difference (scipy returns nan here)
        return 1.0
    # scipy's unconditional tests take each binomial sample as a column, and "greater" as
    # p1 > p2 of the columns: the rows' table would fix the successes' and failures' totals
    table = [[k1, k2], [n1 - k1, n2 - k2]]
    return float(sps.boschloo_exact(table, alternative=alternative).pvalue)


ALTERNATIVES = ("two-sided", "greater", "less")
"""Of a test of p1 against p2: ``greater`` is the hypothesis p1 > p2."""


def compare_success(
    k_obs: int,
    n_obs: int,
    k_model: int,
    n_model: int,
    method: str = "fisher",
    alternative: str = "two-sided",
) -> float:
    """Exact p-value that two binomial success rates are equal (the rig's and the model's,
    or two conditions'); ``alternative`` ``greater``: the first is the higher.

    Fisher's test conditions on the total successes; Boschloo's is unconditional (each
    sample's n fixed, as here) and uses Fisher's p as its statistic. One-sided, Boschloo's is
    uniformly more powerful than Fisher's (its p-value is never larger). Two-sided it is not:
    scipy doubles the smaller one-sided p, while Fisher's two-sided p sums the tables no more
    likely than the observed one, so either can be the smaller (16/20 against the model's
    1772/2000: Boschloo 0.297, Fisher 0.276; one-sided, rig below model, 0.149 against
    0.190). Boschloo costs seconds when n_model is in the thousands (results are memoised).
    nan when either n is 0; 1.0 when both rates are 0 or both are 1.
    """
    if method not in ("boschloo", "fisher"):
        raise ValueError(f"method must be 'boschloo' or 'fisher', got {method!r}")
    if alternative not in ALTERNATIVES:
        choices = ", ".join(ALTERNATIVES)
        raise ValueError(f"alternative must be one of {choices}, got {alternative!r}")
    k_obs, n_obs = _check_counts(k_obs, n_obs)
    k_model, n_model = _check_counts(k_model, n_model)
    if n_obs == 0 or n_model == 0:
        return math.nan
    return _exact_p(k_obs, n_obs, k_model, n_model, method, alternative)


def holm(pvalues: Sequence[float], alpha: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Holm's step-down adjustment (family-wise error alpha over the conditions):
    statsmodels' ``multipletests(method="holm")``.

    Returns (adjusted p-values, reject). nan p-values (conditions without a test) are passed
    through as nan, never rejected, and do not count towards the number of tests.
    """
    from statsmodels.stats.multitest import multipletests

    p = np.asarray(pvalues, dtype=float).ravel()
    adjusted = np.full(p.shape, np.nan)
    reject = np.zeros(p.shape, dtype=bool)
    ok = np.flatnonzero(~np.isnan(p))
    if ok.size == 0:
        return adjusted, reject
    reject[ok], adjusted[ok], _, _ = multipletests(p[ok], alpha=alpha, method="holm")
    return adjusted, reject


# --------------------------------------------------------------------------------------
# two success rates: difference, odds ratio, equivalence, power


def newcombe_difference_interval(
    k1: int, n1: int, k2: int, n2: int, confidence: float = 0.95
) -> tuple[float, float]:
    """Interval of p1 - p2: Newcombe's hybrid score interval (1998, method 10), built from
    each rate's Wilson interval. Unlike Wald's it stays inside [-1, 1] and keeps its coverage
    at 0/n and n/n and with unequal n (20 rig trials, 2000 model launches). nan without
    trials on either side."""
    k1, n1 = _check_counts(k1, n1)
    k2, n2 = _check_counts(k2, n2)
    if n1 == 0 or n2 == 0:
        return math.nan, math.nan
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson_interval(k1, n1, confidence)
    l2, u2 = wilson_interval(k2, n2, confidence)
    d = p1 - p2
    return (
        d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2),
        d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2),
    )


@dataclass(frozen=True)
class OddsRatio:
    """Odds of success of sample 1 over sample 2: the conditional maximum-likelihood
    estimate (the noncentral hypergeometric's, the one Fisher's test belongs to) with its
    exact interval (Cornfield's), scipy's ``odds_ratio(kind="conditional")``. A zero cell
    gives 0 or inf with a one-sided finite bound, not the arbitrary finite number of
    Haldane's +1/2; nan when the table says nothing (a sample empty, or no success or no
    failure at all)."""

    estimate: float
    ci_low: float
    ci_high: float


def odds_ratio(k1: int, n1: int, k2: int, n2: int, confidence: float = 0.95) -> OddsRatio:
    """``OddsRatio`` of k1/n1 against k2/n2."""
    from scipy.stats.contingency import odds_ratio as scipy_odds_ratio

    k1, n1 = _check_counts(k1, n1)
    k2, n2 = _check_counts(k2, n2)
    _z(confidence)
    if n1 == 0 or n2 == 0 or k1 + k2 in (0, n1 + n2):
        return OddsRatio(math.nan, math.nan, math.nan)
    res = scipy_odds_ratio([[k1, n1 - k1], [k2, n2 - k2]], kind="conditional")
    ci = res.confidence_interval(confidence_level=confidence)
    return OddsRatio(float(res.statistic), float(ci.low), float(ci.high))


def _restricted_rates(k1: int, n1: int, k2: int, n2: int, delta: float) -> tuple[float, float]:
    """The maximum-likelihood (p1, p2) under p1 - p2 = delta (Farrington & Manning 1990,
    the root of their cubic, in the trigonometric form)."""
    if delta == 0.0:
        p = (k1 + k2) / (n1 + n2)
        return p, p
    t = n2 / n1
    p1h, p2h = k1 / n1, k2 / n2
    a = 1.0 + t
    b = -(1.0 + t + p1h + t * p2h + delta * (t + 2.0))
    c = delta * delta + delta * (2.0 * p1h + t + 1.0) + p1h + t * p2h
    d = -p1h * delta * (1.0 + delta)
    v = b**3 / (27.0 * a**3) - b * c / (6.0 * a * a) + d / (2.0 * a)
    u = math.copysign(math.sqrt(max(b * b / (9.0 * a * a) - c / (3.0 * a), 0.0)), v)
    w = (math.pi + math.acos(max(-1.0, min(1.0, v / u**3)))) / 3.0 if u else math.pi / 3.0
    p1 = min(1.0, max(0.0, 2.0 * u * math.cos(w) - b / (3.0 * a)))
    p2 = min(1.0, max(0.0, p1 - delta))
    return p1, p2


def score_test_difference(
    k1: int, n1: int, k2: int, n2: int, delta: float, alternative: str
) -> float:
    """p-value of H0: p1 - p2 = delta (one-sided: ``greater``, H1 p1 - p2 > delta; ``less``)
    by the Miettinen-Nurminen score statistic: the variance at the rates restricted to the
    null, times N / (N - 1). Good size down to small samples, where Wald's is liberal."""
    if alternative not in ("greater", "less"):
        raise ValueError(f"alternative must be 'greater' or 'less', got {alternative!r}")
    k1, n1 = _check_counts(k1, n1)
    k2, n2 = _check_counts(k2, n2)
    if n1 == 0 or n2 == 0:
        return math.nan
    r1, r2 = _restricted_rates(k1, n1, k2, n2, delta)
    var = (r1 * (1.0 - r1) / n1 + r2 * (1.0 - r2) / n2) * (n1 + n2) / (n1 + n2 - 1.0)
    diff = k1 / n1 - k2 / n2 - delta
    if var <= 0.0:
        z = 0.0 if diff == 0.0 else math.copysign(math.inf, diff)
    else:
        z = diff / math.sqrt(var)
    return float(sps.norm.sf(z) if alternative == "greater" else sps.norm.cdf(z))


@dataclass(frozen=True)
class Equivalence:
    """Two one-sided tests (TOST) that |p1 - p2| < margin: equivalence is shown when both
    H0 p1 - p2 <= -margin and H0 p1 - p2 >= +margin are rejected, i.e. at level alpha when
    ``p_value`` (the larger of the two) is below alpha (Schuirmann; each by
    ``score_test_difference``). Not rejecting the difference shows nothing of the kind."""

    margin: float
    p_lower: float
    """Of H0 p1 - p2 <= -margin."""
    p_upper: float
    """Of H0 p1 - p2 >= +margin."""

    @property
    def p_value(self) -> float:
        return max(self.p_lower, self.p_upper)


def tost_equivalence(k1: int, n1: int, k2: int, n2: int, margin: float) -> Equivalence:
    """``Equivalence`` of k1/n1 and k2/n2 within +-margin (0 < margin < 1)."""
    if not 0.0 < margin < 1.0:
        raise ValueError(f"margin must be in (0, 1), got {margin}")
    return Equivalence(
        margin=margin,
        p_lower=score_test_difference(k1, n1, k2, n2, -margin, "greater"),
        p_upper=score_test_difference(k1, n1, k2, n2, margin, "less"),
    )


def _log_binom_pmf(n: int, p: float) -> np.ndarray:
    return sps.binom.logpmf(np.arange(n + 1), n, p)


def fisher_power(n1: int, n2: int, p1: float, p2: float, alpha: float = 0.05) -> float:
    """Power of Fisher's two-sided exact test at level alpha (scipy's rule: a table's p sums
    the tables of its margin no more likely than itself) when the true rates are p1 and p2:
    computed exactly, summing the binomial probability of every outcome (k1, k2) it rejects.

    The rejection region is made margin by margin (total successes m) from the hypergeometric
    probabilities, so n2 in the thousands (the model's launches) costs a fraction of a second.
    """
    n1, n2 = int(n1), int(n2)
    if n1 < 1 or n2 < 1:
        return math.nan
    if not (0.0 <= p1 <= 1.0 and 0.0 <= p2 <= 1.0):
        raise ValueError(f"rates must be in [0, 1], got {p1}, {p2}")
    from scipy.special import gammaln

    def log_choose(n: int, k: np.ndarray) -> np.ndarray:
        return gammaln(n + 1) - gammaln(k + 1) - gammaln(n - k + 1)

    small, large, ps, pl = (n1, n2, p1, p2) if n1 <= n2 else (n2, n1, p2, p1)
    x = np.arange(small + 1)
    log_b_small = _log_binom_pmf(small, ps)
    log_b_large = _log_binom_pmf(large, pl)
    n = small + large
    power = 0.0
    chunk = max(1, 2_000_000 // ((small + 1) ** 2))
    for start in range(0, n + 1, chunk):
        m = np.arange(start, min(n, start + chunk - 1) + 1)
        y = m[None, :] - x[:, None]  # the large sample's successes, (x, m)
        ok = (y >= 0) & (y <= large)
        yc = np.clip(y, 0, large)
        log_h = log_choose(small, x)[:, None] + log_choose(large, yc) - log_choose(n, m)[None, :]
        h = np.where(ok, np.exp(log_h), 0.0)
        # p of each table: the tables of its margin no more likely than it (scipy's 1e-7)
        le = h[None, :, :] <= h[:, None, :] * (1.0 + 1e-7)
        pval = np.einsum("ijm,jm->im", le, h)
        reject = ok & (pval <= alpha)
        prob = np.exp(log_b_small[:, None] + log_b_large[yc]) * reject
        power += float(prob.sum())
    return min(power, 1.0)


def power_at_margin(n1: int, n2: int, p2: float, margin: float, alpha: float = 0.05) -> float:
    """The power Fisher's test had to see a true p1 = p2 +- margin (n1 trials against n2):
    the smaller of the two directions that stay within [0, 1] (nan if neither does)."""
    out = [
        fisher_power(n1, n2, p2 + s * margin, p2, alpha)
        for s in (-1.0, 1.0)
        if 0.0 <= p2 + s * margin <= 1.0
    ]
    return min(out) if out else math.nan


@dataclass(frozen=True)
class RateComparison:
    """Sample 1 (k1 of n1) against sample 2: the difference p1 - p2 with its Newcombe
    interval, the odds ratio with its exact interval, and an exact test's p-value."""

    k1: int
    n1: int
    k2: int
    n2: int
    difference: float
    diff_ci_low: float
    diff_ci_high: float
    odds: OddsRatio
    test: str
    """``fisher`` or ``boschloo``."""
    alternative: str
    p_value: float

    @property
    def rate1(self) -> float:
        return self.k1 / self.n1 if self.n1 else math.nan

    @property
    def rate2(self) -> float:
        return self.k2 / self.n2 if self.n2 else math.nan


def compare_rates(
    k1: int,
    n1: int,
    k2: int,
    n2: int,
    alternative: str = "two-sided",
    two_sided_test: str = "fisher",
    confidence: float = 0.95,
) -> RateComparison:
    """``RateComparison`` of two conditions. One-sided (a direction the protocol declared
    before the trials), Boschloo's test, never less powerful than Fisher's; two-sided,
    ``two_sided_test`` (Fisher's by default: two-sided, Boschloo's is not uniformly better)."""
    test = "boschloo" if alternative != "two-sided" else two_sided_test
    lo, hi = newcombe_difference_interval(k1, n1, k2, n2, confidence)
    diff = k1 / n1 - k2 / n2 if n1 and n2 else math.nan
    return RateComparison(
        k1=int(k1),
        n1=int(n1),
        k2=int(k2),
        n2=int(n2),
        difference=diff,
        diff_ci_low=lo,
        diff_ci_high=hi,
        odds=odds_ratio(k1, n1, k2, n2, confidence),
        test=test,
        alternative=alternative,
        p_value=compare_success(k1, n1, k2, n2, test, alternative),
    )


#: Below this distance from 1 the pooled odds ratio is taken as 1 in the Breslow-Day test:
#: statsmodels solves a quadratic whose leading coefficient is 1 - OR, and near 1 its root
#: cancels to noise (at |1 - OR| = 1e-12 the expected cell is wrong in its first digit).
_OR_ONE = 1e-8


@dataclass(frozen=True)
class PooledComparison:
    """The rig against the model over every condition at once, the condition as the
    stratum: the Mantel-Haenszel common odds ratio (odds of a walk on the rig over the
    model's) with its Robins-Breslow-Greenland 95 % interval, the Cochran-Mantel-Haenszel
    test of a common odds ratio of 1, the Breslow-Day test (Tarone-adjusted) of one odds
    ratio for every condition, and the sign test of how many conditions the rig is below
    the model in.

    A stratum without a success or without a failure on either side (rig and model both
    0/n, or both n/n) adds nothing to the MH sums or to the CMH statistic; it is left out of
    them and of the Breslow-Day test (``informative`` counts the others), and counts as a
    tie in the sign test. Zero cells elsewhere need no correction: the estimate, the
    interval and the CMH test take them as they are. Only where the estimate is 0 or inf
    (every informative condition's table has its zero on the same side) is the interval's
    finite end taken from the tables with 0.5 added to each cell of a table with an empty
    cell (``or_ci_corrected``); the other end stays 0 or inf."""

    conditions: int
    informative: int
    rig_trials: int
    rig_successes: int
    model_launches: int
    below: int
    """Conditions whose rig rate is below the model's."""
    above: int
    ties: int
    sign_p: float
    """Two-sided exact binomial test of ``below`` among ``below + above`` at 1/2."""
    odds_ratio: float
    or_ci_low: float
    or_ci_high: float
    or_ci_corrected: bool
    cmh_chi2: float
    """Without continuity correction (chi-squared, 1 df)."""
    cmh_p: float
    homogeneity_chi2: float
    homogeneity_df: int
    homogeneity_p: float


def _breslow_day(st: Any, odds: float) -> tuple[float, float]:
    """(Tarone-adjusted Breslow-Day statistic, p) of a StratifiedTable at the pooled odds
    ratio: statsmodels' ``test_equal_odds(adjust=True)``, but at an odds ratio of 1 (where
    its quadratic degenerates) with each table's expected cell under independence."""
    if abs(odds - 1.0) >= _OR_ONE:
        stat = float(st.test_equal_odds(adjust=True).statistic)
        return stat, float(sps.chi2.sf(stat, st.table.shape[2] - 1))
    t = st.table
    n1, m1 = t[0, 0] + t[0, 1], t[0, 0] + t[1, 0]
    n0 = t[1, 0] + t[1, 1]
    n = n1 + n0
    e = n1 * m1 / n
    v = 1.0 / (1.0 / e + 1.0 / (m1 - e) + 1.0 / (n1 - e) + 1.0 / (n0 - m1 + e))
    stat = float(np.sum((t[0, 0] - e) ** 2 / v) - np.sum(t[0, 0] - e) ** 2 / np.sum(v))
    return stat, float(sps.chi2.sf(stat, t.shape[2] - 1))


def pooled_comparison(
    strata: Sequence[tuple[int, int, int, int]], confidence: float = 0.95
) -> PooledComparison:
    """``PooledComparison`` of the strata (k rig successes of n, K model successes of N),
    one per condition. A bias shared by every condition (the rig below the model in each,
    each difference too small for its 20 trials) shows here and in no single row."""
    from statsmodels.stats.contingency_tables import StratifiedTable

    counts = [(*_check_counts(k, n), *_check_counts(kk, nn)) for k, n, kk, nn in strata]
    counts = [(k, n, kk, nn) for k, n, kk, nn in counts if n > 0 and nn > 0]
    below = sum(1 for k, n, kk, nn in counts if k * nn < kk * n)
    above = sum(1 for k, n, kk, nn in counts if k * nn > kk * n)
    sign_p = sps.binomtest(below, below + above, 0.5).pvalue if below + above else math.nan
    tables = [np.array([[k, n - k], [kk, nn - kk]], dtype=float) for k, n, kk, nn in counts
              if 0 < k + kk < n + nn]  # fmt: skip
    nan = math.nan
    odds, lo, hi, corrected = nan, nan, nan, False
    cmh, cmh_p, bd, bd_p = nan, nan, nan, nan
    if tables:
        st = StratifiedTable(tables)
        with np.errstate(divide="ignore"):  # inf where every b c is 0: the rig never fails
            odds = float(st.oddsratio_pooled)
        if 0.0 < odds < math.inf:
            lo, hi = (float(x) for x in st.oddsratio_pooled_confint(1.0 - confidence))
        else:
            corrected = True
            s_lo, s_hi = StratifiedTable(tables, shift_zeros=True).oddsratio_pooled_confint(
                1.0 - confidence
            )
            lo, hi = (0.0, float(s_hi)) if odds == 0.0 else (float(s_lo), math.inf)
        cmh = float(st.test_null_odds(correction=False).statistic)
        cmh_p = float(sps.chi2.sf(cmh, 1))  # statsmodels' 1 - cdf reads 0 below 1e-16
        if len(tables) >= 2 and 0.0 < odds < math.inf:
            bd, bd_p = _breslow_day(st, odds)
    return PooledComparison(
        conditions=len(counts),
        informative=len(tables),
        rig_trials=sum(n for _, n, _, _ in counts),
        rig_successes=sum(k for k, _, _, _ in counts),
        model_launches=sum(nn for _, _, _, nn in counts),
        below=below,
        above=above,
        ties=len(counts) - below - above,
        sign_p=float(sign_p),
        odds_ratio=odds,
        or_ci_low=lo,
        or_ci_high=hi,
        or_ci_corrected=corrected,
        cmh_chi2=cmh,
        cmh_p=cmh_p,
        homogeneity_chi2=bd,
        homogeneity_df=max(len(tables) - 1, 0),
        homogeneity_p=bd_p,
    )


# --------------------------------------------------------------------------------------
# logistic trend of success with the counterweight arm

#: Firth's penalty is used below this many of the rarer outcome per coefficient (Peduzzi et
#: al. 1996's 10 events per variable): there, separation threatens and ML's estimates are
#: biased away from zero; it is always used where the ML estimate does not exist.
FIRTH_BELOW_EVENTS_PER_COEFFICIENT = 10.0
#: The coefficients' likelihood-ratio (profile) intervals: 95 %.
TREND_CONFIDENCE = 0.95


@dataclass(frozen=True)
class Coefficient:
    """One logistic-regression coefficient, on the log-odds scale per unit of its variable
    (``l_6``: per metre, ``m_c``: per kilogram, ``m_c*l_6``: per kg m).

    ``ci_low``/``ci_high``: the profile-likelihood 95 % interval, and ``p_value``: the
    likelihood-ratio test of the coefficient being 0 (both of the penalized likelihood
    where the fit is Firth's); they hold where Wald's do not (a steep likelihood near
    separation). ``wald_*`` and ``std_error``: from the (penalized) information at the
    estimate, for comparison. An interval end is +-inf where the likelihood never falls
    far enough."""

    name: str
    estimate: float
    std_error: float
    ci_low: float
    ci_high: float
    p_value: float
    lr_statistic: float = math.nan
    wald_ci_low: float = math.nan
    wald_ci_high: float = math.nan
    wald_p: float = math.nan


@dataclass(frozen=True)
class LogisticFit:
    """A logistic regression (logit link) fit, or why there is none.

    ``status``: ``ok`` (fitted); ``empty`` (no trials); ``single_value`` (a regressor has
    fewer than two distinct values, so its slope is not identifiable); ``rank_deficient``
    (the design cannot tell the regressors apart); ``failed`` (the iterations did not
    converge). Coefficients are nan unless ``ok``.

    ``method``: ``ml`` (maximum likelihood) or ``firth`` (Firth's penalized likelihood,
    Jeffreys prior: where the ML estimate does not exist, ``separated``, or where events are
    few, see ``FIRTH_BELOW_EVENTS_PER_COEFFICIENT``); ``note`` says why.
    """

    formula: str
    status: str
    note: str
    n_trials: int
    successes: int
    coefficients: tuple[Coefficient, ...]
    method: str = ""
    separated: bool = False
    """True: the outcomes are (quasi-)completely separated: no finite ML estimate."""
    log_likelihood: float = math.nan
    """At the estimate (penalized where ``firth``)."""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def coef(self, name: str) -> Coefficient:
        for c in self.coefficients:
            if c.name == name:
                return c
        raise KeyError(f"no coefficient {name!r} in {self.formula}")


@dataclass(frozen=True)
class TrendFit:
    """Success against the counterweight arm: one fit per mass and pooled over masses."""

    per_mass: dict[float, LogisticFit]
    """m_c [kg] -> fit of success ~ 1 + l_6."""
    pooled: LogisticFit
    """success ~ 1 + l_6 + m_c over all trials."""
    moment: LogisticFit | None = None
    """success ~ 1 + l_6 + m_c + m_c*l_6: the counterweight's static moment about the hip
    as its own term (its likelihood-ratio test: does the moment matter beyond the two)."""


def _nan_fit(formula, names, status, note, y) -> LogisticFit:
    nan = math.nan
    return LogisticFit(
        formula=formula,
        status=status,
        note=note,
        n_trials=int(y.size),
        successes=int(y.sum()),
        coefficients=tuple(Coefficient(n, nan, nan, nan, nan, nan) for n in names),
    )


def _separated(X: np.ndarray, y: np.ndarray) -> bool:
    """True if the logistic MLE does not exist (complete or quasi-complete separation).

    Albert & Anderson: with X of full column rank, the MLE fails to exist iff some beta != 0
    has s_i x_i . beta >= 0 for every trial (s = +1 success, -1 failure). Konis' linear
    programme finds it: maximise sum s_i x_i . beta subject to those constraints, beta in
    [-1, 1]; the optimum is positive exactly when such a beta exists.
    """
    scale = np.maximum(np.abs(X).max(axis=0), 1e-300)
    A = (2.0 * y - 1.0)[:, None] * (X / scale)
    res = linprog(
        -A.sum(axis=0),
        A_ub=-A,
        b_ub=np.zeros(len(y)),
        bounds=[(-1.0, 1.0)] * X.shape[1],
        method="highs",
    )
    return bool(res.status == 0 and -res.fun > 1e-7 * len(y))


def logit_loglik(X: np.ndarray, y: np.ndarray, beta: np.ndarray, firth: bool) -> float:
    """The log-likelihood at ``beta``; with ``firth``, plus 1/2 log det of the Fisher
    information (Firth's penalty: the Jeffreys prior)."""
    eta = X @ beta
    ll = float(np.sum(y * eta - np.logaddexp(0.0, eta)))
    if firth:
        p = 0.5 * (1.0 + np.tanh(0.5 * eta))
        sign, logdet = np.linalg.slogdet(X.T @ ((p * (1.0 - p))[:, None] * X))
        ll += 0.5 * logdet if sign > 0 else -math.inf
    return ll


def _score(X: np.ndarray, y: np.ndarray, beta: np.ndarray, firth: bool):
    """The (penalized) log-likelihood's gradient and the Fisher information at ``beta``.
    Firth's modified score U* = X'(y - p + h (1/2 - p)), h the hat matrix's diagonal, is
    the penalized likelihood's exact gradient."""
    p = 0.5 * (1.0 + np.tanh(0.5 * (X @ beta)))
    w = p * (1.0 - p)
    info = X.T @ (w[:, None] * X)
    resid = y - p
    if firth:
        h = w * np.einsum("ij,jk,ik->i", X, np.linalg.inv(info), X)
        resid = resid + h * (0.5 - p)
    return X.T @ resid, info


def _newton(
    X: np.ndarray,
    y: np.ndarray,
    firth: bool,
    beta0: np.ndarray,
    fixed: int | None = None,
    max_iter: int = 200,
) -> tuple[np.ndarray, bool]:
    """Maximise the (penalized) log-likelihood over every coefficient but ``fixed`` (kept at
    ``beta0``'s value), by Newton's method with step halving. ML: the Fisher information is
    the Hessian. Firth: the Hessian of the penalized likelihood is the modified score's
    Jacobian, by central differences (the Fisher information alone converges only linearly
    where the penalty dominates, e.g. all successes); the Fisher information where that is
    not negative definite."""
    beta = beta0.astype(float).copy()
    free = np.array([i for i in range(X.shape[1]) if i != fixed])
    ll = logit_loglik(X, y, beta, firth)
    for _ in range(max_iter):
        try:
            full, info = _score(X, y, beta, firth)
            score = full[free]
            if np.max(np.abs(score)) < 1e-10:
                return beta, True
            hess = info[np.ix_(free, free)]
            if firth:
                jac = np.empty((free.size, free.size))
                for col, i in enumerate(free):
                    d = 1e-6 * (1.0 + abs(beta[i]))
                    up, down = beta.copy(), beta.copy()
                    up[i] += d
                    down[i] -= d
                    jac[:, col] = (_score(X, y, up, True)[0] - _score(X, y, down, True)[0])[
                        free
                    ] / (2 * d)
                neg = -0.5 * (jac + jac.T)
                if np.all(np.linalg.eigvalsh(neg) > 0):
                    hess = neg
            step = np.linalg.solve(hess, score)
        except np.linalg.LinAlgError:
            return beta, False
        t = 1.0
        for _ in range(40):
            trial = beta.copy()
            trial[free] += t * step
            ll_trial = logit_loglik(X, y, trial, firth)
            if ll_trial >= ll - 1e-12 * max(1.0, abs(ll)):
                break
            t *= 0.5
        beta, ll = trial, ll_trial
        if np.max(np.abs(t * step)) < 1e-12 * (1.0 + np.max(np.abs(beta))):
            return beta, True
    return beta, False


def _profile(X, y, firth, beta_hat, j) -> float:
    """The profile (penalized) log-likelihood of coefficient ``j`` at ``beta_hat[j]``."""
    beta, _ = _newton(X, y, firth, beta_hat, fixed=j)
    return logit_loglik(X, y, beta, firth)


def _profile_bound(X, y, firth, beta_hat, j, ll_hat, se, direction) -> float:
    """Where the profile log-likelihood of coefficient ``j`` falls chi2_1(0.95) / 2 below its
    maximum, on one side (``direction`` +1 or -1); +-inf if it never does."""
    from scipy.optimize import brentq

    drop = 0.5 * sps.chi2.ppf(TREND_CONFIDENCE, 1)
    start = beta_hat.copy()

    def f(b: float) -> float:
        trial = start.copy()
        trial[j] = b
        return _profile(X, y, firth, trial, j) - (ll_hat - drop)

    width = se if math.isfinite(se) and se > 0 else 1.0
    inner = beta_hat[j]
    for _ in range(40):
        outer = beta_hat[j] + direction * width
        if f(outer) < 0.0:
            lo, hi = sorted((inner, outer))
            return float(brentq(f, lo, hi, xtol=1e-10 * (1.0 + abs(beta_hat[j])), rtol=1e-12))
        inner, width = outer, 2.0 * width
    return direction * math.inf


def fit_logistic(
    y: np.ndarray, columns: dict[str, np.ndarray], formula: str, method: str = "auto"
) -> LogisticFit:
    """success ~ 1 + columns. ``method``: ``auto`` (Firth where separation threatens: see
    ``LogisticFit.method``), ``ml`` or ``firth`` (forced; ``ml`` on separated data gives
    status ``failed``)."""
    if method not in ("auto", "ml", "firth"):
        raise ValueError(f"method {method!r}: use auto, ml or firth")
    y = np.asarray(y, dtype=float).ravel()
    columns = {k: np.asarray(v, dtype=float).ravel() for k, v in columns.items()}
    names = ["intercept", *columns]
    if y.size == 0:
        return _nan_fit(formula, names, "empty", "no trials", y)
    for name, x in columns.items():
        if np.unique(x).size < 2:
            return _nan_fit(
                formula,
                names,
                "single_value",
                f"{name} takes a single value ({x[0]:g}): its slope is not identifiable",
                y,
            )
    X = np.column_stack([np.ones(y.size), *columns.values()])
    distinct = np.unique(X, axis=0).shape[0]
    if np.linalg.matrix_rank(X) < X.shape[1] or distinct < X.shape[1]:
        return _nan_fit(
            formula,
            names,
            "rank_deficient",
            f"{distinct} distinct settings cannot tell {X.shape[1]} coefficients apart",
            y,
        )
    k = int(y.sum())
    same = y.min() == y.max()
    separated = bool(same or _separated(X, y))
    epv = min(k, y.size - k) / X.shape[1]
    if separated:
        what = ("all successes" if y[0] == 1 else "all falls") if same else (
            "outcomes (quasi-)perfectly separated by the regressors")  # fmt: skip
        note = f"{what}: no ML estimate; Firth-penalized"
    elif epv < FIRTH_BELOW_EVENTS_PER_COEFFICIENT:
        note = (
            f"few events ({min(k, y.size - k)} of the rarer outcome for {X.shape[1]} "
            "coefficients): Firth-penalized"
        )
    else:
        note = ""
    firth = bool(note) if method == "auto" else method == "firth"
    if method == "ml" and separated:
        return _nan_fit(formula, names, "failed", f"{what}: no ML estimate", y)
    if method != "auto" and not separated:
        note = "Firth-penalized (requested)" if firth else ""
    # centred and scaled columns for the iterations; the estimates mapped back exactly
    centre = np.r_[0.0, X[:, 1:].mean(axis=0)]
    scale = np.r_[1.0, X[:, 1:].std(axis=0)]
    Z = np.column_stack([np.ones(y.size), (X[:, 1:] - centre[1:]) / scale[1:]])
    gamma, converged = _newton(Z, y, firth, np.zeros(X.shape[1]))
    if not converged or not np.all(np.isfinite(gamma)):
        return _nan_fit(formula, names, "failed", "the iterations did not converge", y)
    # beta = T gamma: beta_j = gamma_j / s_j, intercept gamma_0 - sum gamma_j c_j / s_j
    T = np.diag(1.0 / scale)
    T[0, 1:] = -centre[1:] / scale[1:]
    beta_hat = T @ gamma
    ll_hat = logit_loglik(X, y, beta_hat, firth)
    p = 0.5 * (1.0 + np.tanh(0.5 * (X @ beta_hat)))
    cov = np.linalg.inv(X.T @ ((p * (1.0 - p))[:, None] * X))
    z = _z(TREND_CONFIDENCE)
    coefs = []
    for j, name in enumerate(names):
        se = float(math.sqrt(cov[j, j]))
        b = float(beta_hat[j])
        zero = beta_hat.copy()
        zero[j] = 0.0
        lr = max(0.0, 2.0 * (ll_hat - _profile(X, y, firth, zero, j)))
        coefs.append(
            Coefficient(
                name=name,
                estimate=b,
                std_error=se,
                ci_low=_profile_bound(X, y, firth, beta_hat, j, ll_hat, se, -1),
                ci_high=_profile_bound(X, y, firth, beta_hat, j, ll_hat, se, +1),
                p_value=float(sps.chi2.sf(lr, 1)),
                lr_statistic=float(lr),
                wald_ci_low=b - z * se,
                wald_ci_high=b + z * se,
                wald_p=float(2.0 * sps.norm.sf(abs(b) / se)),
            )
        )
    return LogisticFit(formula, "ok", note, int(y.size), k, tuple(coefs),
                       "firth" if firth else "ml", separated, ll_hat)  # fmt: skip


def logistic_trend(success, l_6_m, m_c_kg) -> TrendFit:
    """Logistic regression of success (0/1 per finished trial) on the counterweight arm.

    Per mass: success ~ 1 + l_6; pooled: success ~ 1 + l_6 + m_c; and with the static
    moment: success ~ 1 + l_6 + m_c + m_c*l_6. Firth's penalty where separation threatens
    (``LogisticFit.method``); profile-likelihood intervals and likelihood-ratio tests.
    Degenerate data give a fit with an explicit ``status`` and nan coefficients, never an
    exception. Masses are grouped after rounding to 1e-9 kg.
    """
    y = np.asarray(success, dtype=float).ravel()
    l6 = np.asarray(l_6_m, dtype=float).ravel()
    mc = np.round(np.asarray(m_c_kg, dtype=float).ravel(), 9)
    if not y.size == l6.size == mc.size:
        raise ValueError(f"lengths differ: success {y.size}, l_6 {l6.size}, m_c {mc.size}")
    if not np.all((y == 0) | (y == 1)):
        raise ValueError("success must be 0/1 (or bool)")
    per_mass = {
        float(m): fit_logistic(y[mc == m], {"l_6": l6[mc == m]}, "success ~ 1 + l_6")
        for m in np.unique(mc)
    }
    pooled = fit_logistic(y, {"l_6": l6, "m_c": mc}, "success ~ 1 + l_6 + m_c")
    moment = fit_logistic(
        y, {"l_6": l6, "m_c": mc, "m_c*l_6": mc * l6}, "success ~ 1 + l_6 + m_c + m_c*l_6"
    )
    return TrendFit(per_mass=per_mass, pooled=pooled, moment=moment)


# --------------------------------------------------------------------------------------
# predictive check of step counts


@dataclass(frozen=True)
class PredictiveCheck:
    """Whether a condition's step counts (heel strikes reached, capped at ``cap``) look
    like draws from the model's: not only the success rate, the whole distribution.

    Statistic: the G statistic (2 sum obs log(obs / expected)) of the observed counts
    per step against the model's probabilities (its launches' histogram, half a launch
    added to every bin so that a count the model never produced is rare, not
    impossible). Reference: the same statistic of ``replicates`` sessions of the same
    size drawn from the model (a parametric predictive p-value, with a fixed seed so a
    report is reproducible); small p: the robot falls at other steps than the model."""

    n: int
    cap: int
    observed: tuple[int, ...]
    """Trials that reached 0, 1, ..., cap heel strikes."""
    expected: tuple[float, ...]
    """The model's probability of each."""
    g_statistic: float
    p_value: float
    observed_mean_steps: float
    model_mean_steps: float
    replicates: int


def predictive_check(
    observed_steps: Sequence[int],
    model_steps: Sequence[int],
    cap: int,
    replicates: int = 4000,
    seed: int = 0,
) -> PredictiveCheck:
    """``PredictiveCheck`` of ``observed_steps`` against the model's ``model_steps``."""
    if cap < 1 or replicates < 1:
        raise ValueError(f"cap {cap} and replicates {replicates} must be at least 1")
    obs = np.bincount(np.minimum(np.asarray(observed_steps, dtype=int), cap), minlength=cap + 1)
    mod = np.bincount(np.minimum(np.asarray(model_steps, dtype=int), cap), minlength=cap + 1)
    n = int(obs.sum())
    prob = (mod + 0.5) / (mod.sum() + 0.5 * (cap + 1))
    mean_obs = float(np.dot(np.arange(cap + 1), obs) / n) if n else math.nan
    mean_mod = float(np.dot(np.arange(cap + 1), mod) / mod.sum()) if mod.sum() else math.nan

    def g(counts: np.ndarray) -> np.ndarray:
        counts = np.atleast_2d(counts)
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(counts > 0, counts * np.log(counts / (n * prob)), 0.0)
        return 2.0 * terms.sum(axis=1)

    if n == 0:
        return PredictiveCheck(0, cap, tuple(int(x) for x in obs), tuple(prob.tolist()),
                               math.nan, math.nan, mean_obs, mean_mod, 0)  # fmt: skip
    g_obs = float(g(obs)[0])
    sims = np.random.default_rng(seed).multinomial(n, prob, size=replicates)
    p = (1 + int(np.sum(g(sims) >= g_obs - 1e-9))) / (replicates + 1)
    return PredictiveCheck(n, cap, tuple(int(x) for x in obs), tuple(prob.tolist()), g_obs, p,
                           mean_obs, mean_mod, replicates)  # fmt: skip


# --------------------------------------------------------------------------------------
# survival of steps


@dataclass(frozen=True)
class StepSurvival:
    """How long trials keep walking, in steps (heel strikes).

    The launch apart from the walk: most falls come at the launch (a hand launch outside
    the gait's basin), so one constant hazard over every step extrapolates them over the
    whole walk. Hence two parts:

    - launch: ``launch_fail_p`` = trials that fell before their ``LAUNCH_STEPS``-th heel
      strike / trials observed through it (a trial censored earlier is not), Wilson
      interval;
    - the walk after it: ``step_hazard`` = falls after the L-th strike / steps attempted
      after it (a trial that fell after k >= L strikes attempted k - L + 1 steps after the
      L-th, the last failed; one censored at k >= L attempted k - L and survived them),
      Clopper-Pearson (exact binomial) interval, since such falls are few;
    - ``walking_mfpt_steps``: the mean first-passage time of that walk from the per-step
      hazard only, (1 - h) / h = the expected heel strikes a walking robot still completes
      before it falls (inf with no fall after a launch); its interval maps the hazard's.

    ``hazard`` and ``mfpt_steps`` (and ``steps_at_risk``): the older constant hazard over
    every attempted step, launch included (failures / attempted steps, Wilson), kept for the
    scripts that read it; it mixes the two parts above.

    Kaplan-Meier: ``km_survival[k]`` is S(k) = P(a trial completes at least k steps), for
    integer k = ``km_steps`` = 0..max. A fall after k strikes is an event at step k + 1; a
    censored trial that reached k is at risk up to and including step k. ``km_std_error``:
    Greenwood's; ``km_ci_low``/``km_ci_high``: the pointwise log-log (Kalbfleisch-Prentice)
    band, which stays in [0, 1].
    """

    n_trials: int
    failures: int
    censored: int
    steps_at_risk: int
    """Attempted steps over all trials (the constant hazard's denominator)."""
    hazard: float
    hazard_ci_low: float
    hazard_ci_high: float
    mfpt_steps: float
    mfpt_ci_low: float
    mfpt_ci_high: float
    km_steps: tuple[int, ...]
    km_survival: tuple[float, ...]
    km_at_risk: tuple[int, ...]
    """Trials at risk for step k (k = 0: all trials, by convention)."""
    km_std_error: tuple[float, ...]
    note: str = ""
    launch_trials: int = 0
    """Trials observed through the launch (all but those censored at 0 strikes)."""
    launch_failures: int = 0
    launch_fail_p: float = math.nan
    launch_fail_ci_low: float = math.nan
    launch_fail_ci_high: float = math.nan
    walking_failures: int = 0
    """Falls after at least ``launch_steps`` heel strikes."""
    walking_steps_at_risk: int = 0
    """Steps attempted after the launch's last heel strike."""
    step_hazard: float = math.nan
    step_hazard_ci_low: float = math.nan
    step_hazard_ci_high: float = math.nan
    walking_mfpt_steps: float = math.nan
    walking_mfpt_ci_low: float = math.nan
    walking_mfpt_ci_high: float = math.nan
    km_ci_low: tuple[float, ...] = ()
    km_ci_high: tuple[float, ...] = ()
    confidence: float = 0.95
    launch_steps: int = 1
    """The steps the launch spans (``LAUNCH_STEPS`` unless asked otherwise)."""


LAUNCH_STEPS = 2
"""Steps counted as the launch: a fall before the second heel strike is a launch failure.
The launch is the pushed step and the first step after its impact: a push short of the
gait's basin either fails in its own step or strikes after a short stride (0.14-0.25 m
against 0.27-0.54 m) and fails in the next. Measured on the paper session (virtual robot,
40 trials): the falls came after 0, 0, 1, 1, 1, 1, 1, 1 and 6 strikes (Model 2's five all
after 1); in the model's 2000 launches per model they came after 0 / 1 / 2-3 / 4-7 strikes
207 / 8 / 0 / 13 times (Model 1) and 186 / 3 / 0 / 39 (Model 2). No fall after 2-3
strikes in either: the first two steps are the launch's, and counting only the first
would put Model 2's launch failures into its walking hazard (0/20 launch falls, a
"walking" hazard of 0.026 per step)."""


def _mfpt(h: float) -> float:
    if math.isnan(h):
        return math.nan
    return math.inf if h == 0.0 else 1.0 / h - 1.0


def clopper_pearson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) binomial interval; (nan, nan) for n = 0."""
    k, n = _check_counts(k, n)
    if n == 0:
        return math.nan, math.nan
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(sps.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(sps.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def model_step_survival(
    steps_reached: Sequence[int], min_steps: int, launch_steps: int = LAUNCH_STEPS
) -> StepSurvival:
    """The model's launches' survival: the Monte Carlo stops a walk at the success cap
    (``min_steps``), so those that reached it are censored there."""
    failed = [k < min_steps for k in steps_reached]
    return step_survival(steps_reached, failed, launch_steps=launch_steps)


def _loglog_band(s: float, greenwood: float, z: float) -> tuple[float, float]:
    """Kalbfleisch-Prentice: log(-log S) +- z sqrt(V) / |log S|, mapped back."""
    if s >= 1.0 or s <= 0.0 or not math.isfinite(greenwood):
        return s, s
    w = z * math.sqrt(greenwood) / abs(math.log(s))
    return s ** math.exp(w), s ** math.exp(-w)


def step_survival(
    steps, failed, confidence: float = 0.95, launch_steps: int = LAUNCH_STEPS
) -> StepSurvival:
    """Launch failure, per-step hazard after the launch, mean first-passage time and the
    Kaplan-Meier curve with its band.

    ``steps``: heel strikes each trial reached; ``failed``: True for a fall, False for a trial
    right-censored (track end, max_steps: ``CENSORING_REASONS``; the model's launches at the
    success cap, min_steps). ``launch_steps``: the steps the launch spans (at least 1).
    """
    if int(launch_steps) != launch_steps or launch_steps < 1:
        raise ValueError(f"launch_steps must be a whole number >= 1, not {launch_steps}")
    L = int(launch_steps)
    s = np.asarray(steps).ravel()
    f = np.asarray(failed, dtype=bool).ravel()
    if s.size != f.size:
        raise ValueError(f"lengths differ: steps {s.size}, failed {f.size}")
    if s.size and (np.any(s < 0) or np.any(s != np.round(s))):
        raise ValueError("steps must be non-negative integers")
    s = s.astype(int)
    n = int(s.size)
    if n == 0:
        nan = math.nan
        return StepSurvival(0, 0, 0, 0, nan, nan, nan, nan, nan, nan, (), (), (), (), "no trials",
                            confidence=confidence, launch_steps=L)  # fmt: skip
    n_fail = int(f.sum())
    at_risk = int(s.sum() + n_fail)
    if at_risk == 0:
        # only censored trials with zero steps: nothing was attempted
        nan = math.nan
        h, lo, hi = nan, nan, nan
        note = "no step was attempted"
    else:
        h = n_fail / at_risk
        lo, hi = wilson_interval(n_fail, at_risk, confidence)
        note = "" if n_fail else "no failures: hazard 0, mean first-passage time infinite"
    # the launch (its L steps), then the walk after its L-th heel strike
    launch_n = int(np.sum((s >= L) | f))
    launch_d = int(np.sum((s < L) & f))
    l_lo, l_hi = wilson_interval(launch_d, launch_n, confidence)
    walked = s >= L
    walk_d = int(np.sum(walked & f))
    walk_n = int(np.sum(s[walked] - L + f[walked]))
    wh = walk_d / walk_n if walk_n else math.nan
    w_lo, w_hi = clopper_pearson_interval(walk_d, walk_n, confidence)
    # Kaplan-Meier on event times T = steps + failed
    t = s + f.astype(int)
    t_max = int(t.max())
    km_k = tuple(range(t_max + 1))
    z = _z(confidence)
    surv, risk, se, band_lo, band_hi = [1.0], [n], [0.0], [1.0], [1.0]
    cur, greenwood = 1.0, 0.0
    for k in range(1, t_max + 1):
        n_k = int(np.sum(t >= k))
        d_k = int(np.sum((t == k) & f))
        if n_k > 0 and d_k > 0:
            cur *= 1.0 - d_k / n_k
            greenwood = greenwood + d_k / (n_k * (n_k - d_k)) if n_k > d_k else math.inf
        surv.append(cur)
        risk.append(n_k)
        se.append(cur * math.sqrt(greenwood) if math.isfinite(greenwood) else 0.0)
        b_lo, b_hi = _loglog_band(cur, greenwood, z)
        band_lo.append(b_lo)
        band_hi.append(b_hi)
    return StepSurvival(
        n_trials=n,
        failures=n_fail,
        censored=n - n_fail,
        steps_at_risk=at_risk,
        hazard=h,
        hazard_ci_low=lo,
        hazard_ci_high=hi,
        mfpt_steps=_mfpt(h),
        mfpt_ci_low=_mfpt(hi),
        mfpt_ci_high=_mfpt(lo),
        km_steps=km_k,
        km_survival=tuple(surv),
        km_at_risk=tuple(risk),
        km_std_error=tuple(se),
        note=note,
        launch_trials=launch_n,
        launch_failures=launch_d,
        launch_fail_p=launch_d / launch_n if launch_n else math.nan,
        launch_fail_ci_low=l_lo,
        launch_fail_ci_high=l_hi,
        walking_failures=walk_d,
        walking_steps_at_risk=walk_n,
        step_hazard=wh,
        step_hazard_ci_low=w_lo,
        step_hazard_ci_high=w_hi,
        walking_mfpt_steps=_mfpt(wh),
        walking_mfpt_ci_low=_mfpt(w_hi),
        walking_mfpt_ci_high=_mfpt(w_lo),
        km_ci_low=tuple(band_lo),
        km_ci_high=tuple(band_hi),
        confidence=confidence,
        launch_steps=L,
    )


# --------------------------------------------------------------------------------------
# per-condition summary


@dataclass(frozen=True)
class TrialRow:
    """What the summary needs of one trial (a TrialResult plus its steps)."""

    outcome: str
    """``success``, ``fall`` or ``abort``."""
    reason: str
    steps: int
    mean_speed_m_s: float = math.nan
    mean_stride_m: float = math.nan
    step_periods_s: tuple[float, ...] = ()
    energy_per_step_j: float | None = None
    """Mean actuator energy per step, when the rig measured it."""


#: Other names the summary accepts for TrialRow's fields.
_ALIASES = {"step_periods": "step_periods_s", "energy_per_step": "energy_per_step_j"}

_ROW_FIELDS = (
    "outcome",
    "reason",
    "steps",
    "mean_speed_m_s",
    "mean_stride_m",
    "step_periods_s",
    "energy_per_step_j",
)


def as_row(row: Any) -> TrialRow:
    """A TrialRow from a TrialRow, a mapping or any object with those attributes."""
    if isinstance(row, TrialRow):
        return row
    get = row.get if isinstance(row, Mapping) else lambda k, d=None: getattr(row, k, d)
    values = {k: get(k) for k in _ROW_FIELDS if get(k) is not None}
    for alias, name in _ALIASES.items():
        if name not in values and get(alias) is not None:
            values[name] = get(alias)
    values["step_periods_s"] = tuple(float(v) for v in values.get("step_periods_s", ()))
    return TrialRow(**values)


@dataclass(frozen=True)
class ConditionSummary:
    """One condition's finished trials (successes and falls; aborts counted apart).

    Rates and intervals are over finished trials. Steps reached: over finished trials. Speed
    and stride: mean and sample std (ddof 1) over finished trials of each trial's mean (nan
    entries, e.g. a trial with no step, skipped). Step period: over every step of every
    finished trial. nan where there is nothing to average (std: fewer than two values).
    """

    trials: int
    successes: int
    falls: int
    aborted: int
    success_rate: float
    ci_low: float
    ci_high: float
    """Wilson interval at ``confidence``."""
    confidence: float
    jeffreys_low: float | None
    jeffreys_high: float | None
    """Jeffreys interval; None unless requested."""
    steps_mean: float
    steps_median: float
    steps_std: float
    speed_mean_m_s: float
    speed_std_m_s: float
    stride_mean_m: float
    stride_std_m: float
    step_period_mean_s: float
    step_period_std_s: float
    n_step_periods: int
    energy_per_step_mean_j: float
    """Mean over trials that measured it; nan if none did."""
    fall_reasons: dict[str, int]
    abort_reasons: dict[str, int]
    survival: StepSurvival


def _mean_std(values: Iterable[float]) -> tuple[float, float]:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    mean = float(v.mean()) if v.size else math.nan
    std = float(v.std(ddof=1)) if v.size > 1 else math.nan
    return mean, std


def _counts(reasons: Iterable[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in reasons:
        out[r or "unknown"] = out.get(r or "unknown", 0) + 1
    return dict(sorted(out.items()))


def summarize_condition(
    rows: Iterable[Any], confidence: float = 0.95, jeffreys: bool = False
) -> ConditionSummary:
    """Summary of one condition's trials (TrialRow, mappings or objects with its fields).

    A condition with no finished trial gives trials 0 and nan rates, no exception. In the step
    survival a trial is censored if its walk ended by ``CENSORING_REASONS`` (a success that fell
    after min_steps is a failure at its step).
    """
    all_rows = [as_row(r) for r in rows]
    for r in all_rows:
        if r.outcome not in ("success", "fall", "abort"):
            raise ValueError(f"unknown outcome {r.outcome!r}")
    done = [r for r in all_rows if r.outcome != "abort"]
    aborted = [r for r in all_rows if r.outcome == "abort"]
    n = len(done)
    k = sum(r.outcome == "success" for r in done)
    lo, hi = wilson_interval(k, n, confidence)
    j_lo, j_hi = jeffreys_interval(k, n, confidence) if jeffreys else (None, None)
    steps = np.asarray([r.steps for r in done], dtype=float)
    speed = _mean_std(r.mean_speed_m_s for r in done)
    stride = _mean_std(r.mean_stride_m for r in done)
    periods = [p for r in done for p in r.step_periods_s]
    period = _mean_std(periods)
    energy, _ = _mean_std(r.energy_per_step_j for r in done)
    survival = step_survival(
        [r.steps for r in done], [r.reason not in CENSORING_REASONS for r in done], confidence
    )
    return ConditionSummary(
        trials=n,
        successes=k,
        falls=n - k,
        aborted=len(aborted),
        success_rate=k / n if n else math.nan,
        ci_low=lo,
        ci_high=hi,
        confidence=confidence,
        jeffreys_low=j_lo,
        jeffreys_high=j_hi,
        steps_mean=float(steps.mean()) if n else math.nan,
        steps_median=float(np.median(steps)) if n else math.nan,
        steps_std=float(steps.std(ddof=1)) if n > 1 else math.nan,
        speed_mean_m_s=speed[0],
        speed_std_m_s=speed[1],
        stride_mean_m=stride[0],
        stride_std_m=stride[1],
        step_period_mean_s=period[0],
        step_period_std_s=period[1],
        n_step_periods=int(np.isfinite(np.asarray(periods, dtype=float)).sum()),
        energy_per_step_mean_j=energy,
        fall_reasons=_counts(r.reason for r in done if r.outcome == "fall"),
        abort_reasons=_counts(r.reason for r in aborted),
        survival=survival,
    )
