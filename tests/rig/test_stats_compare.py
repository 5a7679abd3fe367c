"""Two success rates compared (rig.stats): Newcombe's interval, the odds ratio, the
Miettinen-Nurminen score test and TOST, and the exact power of Fisher's test, each against
an independent computation (statsmodels, scipy, a numerical likelihood, brute force)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import stats as sps
from scipy.optimize import brentq, minimize_scalar
from statsmodels.stats.proportion import (
    confint_proportions_2indep,
    score_test_proportions_2indep,
    tost_proportions_2indep,
)

from rig.stats import (
    compare_rates,
    fisher_power,
    newcombe_difference_interval,
    odds_ratio,
    power_at_margin,
    score_test_difference,
    tost_equivalence,
)

TABLES = [(0, 4, 1200, 2000), (15, 20, 0, 20), (5, 20, 27, 100), (20, 20, 1900, 2000),
          (3, 7, 1, 9), (10, 20, 10, 20), (0, 20, 0, 2000), (1, 1, 0, 3)]  # fmt: skip


@pytest.mark.parametrize("k1,n1,k2,n2", TABLES)
@pytest.mark.parametrize("confidence", [0.95, 0.9])
def test_newcombe_matches_statsmodels(k1, n1, k2, n2, confidence):
    lo, hi = newcombe_difference_interval(k1, n1, k2, n2, confidence)
    ref = confint_proportions_2indep(k1, n1, k2, n2, method="newcomb", alpha=1 - confidence)
    assert lo == pytest.approx(float(ref[0]), abs=1e-12)
    assert hi == pytest.approx(float(ref[1]), abs=1e-12)
    assert -1.0 <= lo <= k1 / n1 - k2 / n2 <= hi <= 1.0


def test_newcombe_without_trials_is_nan():
    assert all(math.isnan(v) for v in newcombe_difference_interval(0, 0, 3, 10))


def _conditional_or(k1, n1, k2, n2, confidence):
    """The conditional MLE and Cornfield's exact interval from the noncentral hypergeometric
    (scipy.stats.nchypergeom_fisher), by root finding on the log odds ratio."""
    m, n = k1 + k2, n1 + n2
    lowest, highest = max(0, m - n2), min(n1, m)

    def dist(log_w):
        return sps.nchypergeom_fisher(n, n1, m, math.exp(log_w))

    def root(f):
        return math.exp(brentq(f, -30, 30))

    a = (1 - confidence) / 2
    lo = 0.0 if k1 == lowest else root(lambda lw: dist(lw).sf(k1 - 1) - a)
    hi = math.inf if k1 == highest else root(lambda lw: dist(lw).cdf(k1) - a)
    if k1 in (lowest, highest):
        est = 0.0 if k1 == lowest else math.inf
    else:
        est = root(lambda lw: dist(lw).mean() - k1)
    return est, lo, hi


@pytest.mark.parametrize("k1,n1,k2,n2", [(15, 20, 3, 20), (7, 12, 2, 12), (15, 20, 0, 20),
                                         (4, 20, 9, 20), (0, 5, 3, 5)])  # fmt: skip
def test_odds_ratio_is_the_conditional_mle_with_exact_interval(k1, n1, k2, n2):
    got = odds_ratio(k1, n1, k2, n2)
    est, lo, hi = _conditional_or(k1, n1, k2, n2, 0.95)
    for a, b in ((got.estimate, est), (got.ci_low, lo), (got.ci_high, hi)):
        assert a == b if math.isinf(b) or b == 0 else a == pytest.approx(b, rel=1e-5)
    assert got.ci_low <= got.estimate <= got.ci_high


def test_odds_ratio_of_an_uninformative_table_is_nan():
    for table in ((0, 5, 0, 5), (5, 5, 7, 7), (0, 0, 3, 4)):
        r = odds_ratio(*table)
        assert math.isnan(r.estimate) and math.isnan(r.ci_low) and math.isnan(r.ci_high)


def _score_p_numerical(k1, n1, k2, n2, delta, alternative):
    """Miettinen-Nurminen's score test with the restricted MLE found numerically."""

    def nll(p2):
        p1 = p2 + delta
        terms = [(k1, p1), (n1 - k1, 1 - p1), (k2, p2), (n2 - k2, 1 - p2)]
        return -sum(k * math.log(p) for k, p in terms if k)

    lo, hi = max(0.0, -delta), min(1.0, 1.0 - delta)
    r2 = minimize_scalar(nll, bounds=(lo, hi), method="bounded", options={"xatol": 1e-13}).x
    r1 = r2 + delta
    var = (r1 * (1 - r1) / n1 + r2 * (1 - r2) / n2) * (n1 + n2) / (n1 + n2 - 1)
    z = (k1 / n1 - k2 / n2 - delta) / math.sqrt(var)
    return sps.norm.sf(z) if alternative == "greater" else sps.norm.cdf(z)


@pytest.mark.parametrize("k1,n1,k2,n2", [t for t in TABLES if 0 < t[2] < t[3]])
@pytest.mark.parametrize("delta", [-0.15, 0.15, 0.3])
def test_score_test_matches_the_numerical_restricted_likelihood(k1, n1, k2, n2, delta):
    """statsmodels 0.15's restricted MLE for a difference has a wrong cubic coefficient
    (statsmodels issue 10269: count0 where nobs0 belongs), so the reference here maximises
    the restricted likelihood itself."""
    for alt in ("greater", "less"):
        got = score_test_difference(k1, n1, k2, n2, delta, alt)
        assert got == pytest.approx(_score_p_numerical(k1, n1, k2, n2, delta, alt), rel=1e-6)


@pytest.mark.parametrize("k1,n1,k2,n2", [(15, 20, 100, 100), (3, 7, 9, 9), (20, 20, 50, 50)])
def test_tost_matches_statsmodels_where_its_bug_is_inert(k1, n1, k2, n2):
    """With k2 = n2 statsmodels' wrong coefficient (count0 for nobs0) is the right one."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref = tost_proportions_2indep(k1, n1, k2, n2, -0.15, 0.15, method="score")
        one = score_test_proportions_2indep(k1, n1, k2, n2, value=0.15, alternative="smaller")
    got = tost_equivalence(k1, n1, k2, n2, 0.15)
    assert got.p_value == pytest.approx(float(ref.pvalue), rel=1e-9)
    assert got.p_upper == pytest.approx(float(one.pvalue), rel=1e-9)


def test_tost_says_equivalent_only_with_enough_data():
    # 0/4 against the model's 0.60: far from equivalent (and not rejected as different either)
    assert tost_equivalence(0, 4, 1200, 2000, 0.15).p_value > 0.9
    # 12 of 20 against 0.60: the rates are equal, but 20 trials cannot bound them within 0.15
    assert tost_equivalence(12, 20, 1200, 2000, 0.15).p_value > 0.05
    # 600 of 1000 against 0.60 can
    assert tost_equivalence(600, 1000, 1200, 2000, 0.15).p_value < 1e-6
    with pytest.raises(ValueError):
        tost_equivalence(1, 2, 3, 4, 0.0)


def _fisher_power_brute(n1, n2, p1, p2, alpha=0.05):
    total = 0.0
    for a in range(n1 + 1):
        for b in range(n2 + 1):
            if sps.fisher_exact([[a, n1 - a], [b, n2 - b]]).pvalue <= alpha:
                total += sps.binom.pmf(a, n1, p1) * sps.binom.pmf(b, n2, p2)
    return total


@pytest.mark.parametrize("n1,n2,p1,p2", [(6, 15, 0.2, 0.7), (20, 60, 0.45, 0.6),
                                         (12, 5, 0.9, 0.3), (4, 30, 0.0, 0.6)])  # fmt: skip
def test_fisher_power_is_the_sum_over_every_rejected_outcome(n1, n2, p1, p2):
    assert fisher_power(n1, n2, p1, p2) == pytest.approx(
        _fisher_power_brute(n1, n2, p1, p2), abs=1e-12
    )


def test_power_at_margin_with_twenty_trials_is_low():
    """The issue's finding: 20 trials against 2000 launches see a true rate 0.15 off the
    model's far less than half the time (the smaller of the two directions); the size (no
    difference) stays below alpha; 200 trials would see it."""
    power = power_at_margin(20, 2000, 0.6, 0.15)
    assert power == pytest.approx(0.2259, abs=1e-3)
    assert power == min(fisher_power(20, 2000, 0.45, 0.6), fisher_power(20, 2000, 0.75, 0.6))
    # next to 1 the upper direction is nearly invisible: 20 of 20 is likely at 0.85 too
    assert power_at_margin(20, 2000, 0.85, 0.15) == pytest.approx(fisher_power(20, 2000, 1.0, 0.85))
    assert power_at_margin(20, 2000, 0.85, 0.15) < 0.05 < fisher_power(20, 2000, 0.7, 0.85)
    assert fisher_power(20, 2000, 0.6, 0.6) <= 0.05
    assert power_at_margin(200, 2000, 0.6, 0.15) > 0.95
    assert math.isnan(power_at_margin(0, 2000, 0.5, 0.15))


def test_compare_rates_one_sided_uses_boschloo():
    two = compare_rates(15, 20, 3, 20)
    one = compare_rates(15, 20, 3, 20, alternative="greater")
    table = [[15, 3], [5, 17]]
    assert two.test == "fisher" and two.p_value == pytest.approx(
        sps.fisher_exact([[15, 5], [3, 17]]).pvalue
    )
    assert one.test == "boschloo" and one.p_value == pytest.approx(
        sps.boschloo_exact(table, alternative="greater").pvalue
    )
    assert one.difference == pytest.approx(0.6) and two.rate1 == 0.75
    assert (one.diff_ci_low, one.diff_ci_high) == newcombe_difference_interval(15, 20, 3, 20)
    assert np.isfinite(one.odds.estimate) and one.odds.ci_low > 1
