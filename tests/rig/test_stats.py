import math
import warnings

import numpy as np
import pytest
from scipy import stats as sps
from scipy.optimize import minimize
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.proportion import proportion_confint

from rig.stats import (
    TrialRow,
    compare_success,
    holm,
    jeffreys_interval,
    logistic_trend,
    step_survival,
    summarize_condition,
    wilson_interval,
)

COUNTS = [(0, 1), (1, 1), (0, 10), (10, 10), (3, 10), (1, 7), (25, 100), (499, 500)]


@pytest.mark.parametrize("k,n", COUNTS)
@pytest.mark.parametrize("confidence", [0.95, 0.9])
def test_wilson_matches_statsmodels_and_scipy(k, n, confidence):
    lo, hi = wilson_interval(k, n, confidence)
    sm_lo, sm_hi = proportion_confint(k, n, alpha=1 - confidence, method="wilson")
    ci = sps.binomtest(k, n).proportion_ci(confidence, method="wilson")
    assert lo == pytest.approx(sm_lo, abs=1e-12) and hi == pytest.approx(sm_hi, abs=1e-12)
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    if k == 0:
        assert lo == 0.0
    if k == n:
        assert hi == 1.0


@pytest.mark.parametrize("k,n", COUNTS)
def test_jeffreys_matches_statsmodels(k, n):
    lo, hi = jeffreys_interval(k, n)
    sm_lo, sm_hi = proportion_confint(k, n, alpha=0.05, method="jeffreys")
    # statsmodels gives the plain Beta quantiles; at k = 0 (k = n) the lower (upper) bound is
    # set to 0 (1), Brown, Cai & DasGupta's modification, so the interval contains 0/n (n/n)
    assert lo == (0.0 if k == 0 else pytest.approx(sm_lo, abs=1e-12))
    assert hi == (1.0 if k == n else pytest.approx(sm_hi, abs=1e-12))
    assert lo <= k / n <= hi


def test_intervals_of_no_trials_are_nan_and_bad_counts_raise():
    for f in (wilson_interval, jeffreys_interval):
        assert all(math.isnan(v) for v in f(0, 0))
        with pytest.raises(ValueError):
            f(3, 2)
        with pytest.raises(ValueError):
            f(-1, 2)


def test_compare_success_is_scipy_on_the_same_table():
    k1, n1, k2, n2 = 3, 12, 30, 50
    rows = [[k1, n1 - k1], [k2, n2 - k2]]
    # scipy's unconditional tests take the samples as columns
    columns = [[k1, k2], [n1 - k1, n2 - k2]]
    assert compare_success(k1, n1, k2, n2, method="boschloo") == pytest.approx(
        sps.boschloo_exact(columns, alternative="two-sided").pvalue, rel=1e-12
    )
    assert compare_success(k1, n1, k2, n2) == pytest.approx(
        sps.fisher_exact(rows).pvalue, rel=1e-12
    )
    for alt in ("greater", "less"):
        assert compare_success(k1, n1, k2, n2, "boschloo", alt) == pytest.approx(
            sps.boschloo_exact(columns, alternative=alt).pvalue, rel=1e-12
        )
        assert compare_success(k1, n1, k2, n2, "fisher", alt) == pytest.approx(
            sps.fisher_exact(rows, alternative=alt).pvalue, rel=1e-12
        )


def test_boschloo_fixes_each_samples_n_not_the_success_total():
    """With the rows' table scipy would fix the total successes and failures instead of the
    rig's and the model's n: another test, with another p-value (0.045, not 0.036)."""
    p = compare_success(0, 4, 12, 20, method="boschloo")
    assert p == pytest.approx(0.036190511655, rel=1e-6)
    assert p != pytest.approx(sps.boschloo_exact([[0, 4], [12, 8]]).pvalue, rel=1e-3)


@pytest.mark.parametrize("k1,n1,k2,n2", [(15, 20, 3, 20), (7, 12, 2, 12), (9, 20, 4, 20)])
def test_one_sided_boschloo_is_never_above_one_sided_fisher(k1, n1, k2, n2):
    """The claim that holds: one-sided, Boschloo's p is at most Fisher's."""
    b = compare_success(k1, n1, k2, n2, "boschloo", "greater")
    f = compare_success(k1, n1, k2, n2, "fisher", "greater")
    assert b <= f + 1e-12


def test_two_sided_boschloo_can_exceed_fisher():
    """The claim that does not: scipy's two-sided Boschloo doubles the smaller one-sided p,
    which can be larger than Fisher's two-sided p (so it is not uniformly more powerful)."""
    b = compare_success(5, 20, 4, 60, method="boschloo")
    f = compare_success(5, 20, 4, 60, method="fisher")
    assert b == pytest.approx(0.04603, abs=1e-4) and f == pytest.approx(0.03895, abs=1e-4)


def test_compare_success_disagreement_and_agreement():
    # the rig: 2 of 20 walk; the model: 80 of 100
    assert compare_success(2, 20, 80, 100, method="boschloo") < 0.01
    assert compare_success(2, 20, 80, 100, method="fisher") < 0.01
    # the paper's one fourth against a model at 0.27
    assert compare_success(5, 20, 27, 100, method="boschloo") > 0.5
    assert compare_success(5, 20, 27, 100, method="fisher") > 0.5


def test_compare_success_edge_cases():
    assert math.isnan(compare_success(0, 0, 5, 10))
    assert math.isnan(compare_success(3, 5, 0, 0))
    assert compare_success(10, 10, 40, 40) == 1.0  # both always walk: no difference
    assert compare_success(0, 10, 0, 40) == 1.0
    assert compare_success(10, 10, 40, 40, method="boschloo", alternative="greater") == 1.0
    with pytest.raises(ValueError):
        compare_success(1, 2, 3, 4, method="chi2")
    with pytest.raises(ValueError):
        compare_success(1, 2, 3, 4, alternative="larger")


@pytest.mark.parametrize(
    "p",
    [
        [0.01, 0.04, 0.03, 0.5],
        [0.001, 0.002, 0.2, 0.04, 0.013],
        [0.2, 0.3],
        [0.0125, 0.025, 0.05],
        [1e-6],
    ],
)
def test_holm_matches_statsmodels(p):
    adj, rej = holm(p, alpha=0.05)
    sm_rej, sm_adj, _, _ = multipletests(p, alpha=0.05, method="holm")
    np.testing.assert_allclose(adj, sm_adj, rtol=1e-12)
    np.testing.assert_array_equal(rej, sm_rej)


def test_holm_passes_nan_through():
    p = [0.01, math.nan, 0.04, 0.03, math.nan]
    adj, rej = holm(p)
    finite = [0.01, 0.04, 0.03]
    sm_rej, sm_adj, _, _ = multipletests(finite, alpha=0.05, method="holm")
    assert np.isnan(adj[[1, 4]]).all() and not rej[[1, 4]].any()
    np.testing.assert_allclose(adj[[0, 2, 3]], sm_adj)
    np.testing.assert_array_equal(rej[[0, 2, 3]], sm_rej)
    adj, rej = holm([math.nan, math.nan])
    assert np.isnan(adj).all() and not rej.any()
    adj, rej = holm([])
    assert adj.size == 0 and rej.size == 0


def _synthetic(seed, b0, b_l6, b_mc, masses, n_per=400):
    rng = np.random.default_rng(seed)
    l6 = np.tile(np.linspace(0.0, 0.25, 11), n_per // 11 + 1)[:n_per]
    rows = []
    for m in masses:
        eta = b0 + b_l6 * l6 + b_mc * m
        y = rng.random(l6.size) < 1.0 / (1.0 + np.exp(-eta))
        rows.append((y.astype(int), l6.copy(), np.full(l6.size, m)))
    return [np.concatenate(c) for c in zip(*rows, strict=True)]


def _nll_fit(X, y):
    def nll(b):
        eta = X @ b
        return np.sum(np.logaddexp(0.0, eta) - y * eta)

    def grad(b):
        return X.T @ (1.0 / (1.0 + np.exp(-X @ b)) - y)

    return minimize(nll, np.zeros(X.shape[1]), jac=grad, method="BFGS", tol=1e-10).x


def test_logistic_trend_recovers_known_coefficients():
    import statsmodels.api as sm

    b0, b_l6, b_mc = -1.0, 12.0, 4.0
    y, l6, mc = _synthetic(1, b0, b_l6, b_mc, masses=[0.05, 0.2, 0.3], n_per=1500)
    fit = logistic_trend(y, l6, mc)
    pooled = fit.pooled
    assert pooled.ok and pooled.n_trials == y.size and pooled.successes == y.sum()
    X = np.column_stack([np.ones(y.size), l6, mc])
    ref = sm.Logit(y, X).fit(disp=0)
    est = [pooled.coef(n).estimate for n in ("intercept", "l_6", "m_c")]
    np.testing.assert_allclose(est, ref.params, rtol=1e-6)
    np.testing.assert_allclose(est, _nll_fit(X, y), rtol=1e-4)
    np.testing.assert_allclose([pooled.coef(n).std_error for n in ("l_6", "m_c")], ref.bse[1:])
    # recovered within a few standard errors of the truth
    for name, true in zip(("intercept", "l_6", "m_c"), (b0, b_l6, b_mc), strict=True):
        c = pooled.coef(name)
        assert abs(c.estimate - true) < 4 * c.std_error
        assert c.ci_low < c.estimate < c.ci_high
    assert pooled.coef("l_6").p_value < 1e-6
    assert set(fit.per_mass) == {0.05, 0.2, 0.3}
    for m, f in fit.per_mass.items():
        sel = mc == m
        Xm = np.column_stack([np.ones(sel.sum()), l6[sel]])
        ref_m = sm.Logit(y[sel], Xm).fit(disp=0)
        assert f.ok
        np.testing.assert_allclose(
            [f.coef("intercept").estimate, f.coef("l_6").estimate], ref_m.params, rtol=1e-6
        )
        c = f.coef("l_6")
        assert abs(c.estimate - b_l6) < 4 * c.std_error


def test_logistic_trend_degenerate_data_never_raise():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning may leak either
        # all successes / all failures: no ML estimate, so Firth's (finite), and it says so
        fit = logistic_trend([1] * 6, [0.1, 0.1, 0.2, 0.2, 0.3, 0.3], [0.05] * 3 + [0.2] * 3)
        for f in (fit.pooled, *fit.per_mass.values()):
            assert f.ok and f.method == "firth" and f.separated and "all successes" in f.note
            assert all(math.isfinite(c.estimate) for c in f.coefficients)
        assert fit.moment.ok and fit.moment.separated  # 4 settings for 4 coefficients
        zero = logistic_trend([0] * 4, [0.1, 0.2, 0.1, 0.2], [0.0] * 4).per_mass[0.0]
        assert zero.separated and "all falls" in zero.note
        # perfect separation by l_6
        fit = logistic_trend([0, 0, 0, 1, 1, 1], [0.0, 0.05, 0.1, 0.15, 0.2, 0.25], [0.1] * 6)
        sep = fit.per_mass[0.1]
        assert sep.separated and sep.method == "firth" and "separated" in sep.note
        assert math.isfinite(sep.coef("l_6").estimate) and sep.coef("l_6").estimate > 0
        assert fit.pooled.status == "single_value"  # one mass: m_c is not identifiable
        # quasi-complete separation: overlap at a single l_6 only
        y = [0, 0, 0, 1, 0, 1, 1, 1]
        l6 = [0.0, 0.05, 0.1, 0.1, 0.1, 0.1, 0.2, 0.25]
        assert logistic_trend(y, l6, [0.1] * 8).per_mass[0.1].separated
        # a single l_6 value
        fit = logistic_trend([0, 1, 1, 0], [0.17] * 4, [0.05, 0.05, 0.1, 0.1])
        assert fit.per_mass[0.05].status == "single_value"
        assert fit.pooled.status == "single_value"
        assert math.isnan(fit.pooled.coef("l_6").estimate)
        # l_6 and m_c collinear
        fit = logistic_trend([0, 1, 1, 0, 1, 0], [0.1, 0.1, 0.2, 0.2, 0.3, 0.3], [1, 1, 2, 2, 3, 3])
        assert fit.pooled.status == "rank_deficient"
        # empty
        fit = logistic_trend([], [], [])
        assert fit.pooled.status == "empty" and fit.per_mass == {}
    with pytest.raises(ValueError):
        logistic_trend([0, 2], [0.1, 0.2], [0.0, 0.0])


def test_logistic_trend_overlapping_data_fits():
    y = [0, 1, 0, 0, 1, 1, 0, 1, 1, 1]
    l6 = [0.0, 0.0, 0.05, 0.05, 0.1, 0.1, 0.15, 0.15, 0.2, 0.2]
    fit = logistic_trend(y, l6, [0.05] * 10).per_mass[0.05]
    # 4 falls for 2 coefficients: separation threatens, so Firth's, and the note says why
    assert fit.ok and fit.coef("l_6").estimate > 0 and not fit.separated
    assert fit.method == "firth" and fit.note.startswith("few events (4 ")


def test_step_survival_by_hand():
    # falls at 2, 0, 5 strikes; censored at 5, 3
    steps = [2, 0, 5, 5, 3]
    failed = [True, True, True, False, False]
    s = step_survival(steps, failed)
    # attempted steps: 3 + 1 + 6 + 5 + 3 = 18, failures 3
    assert s.steps_at_risk == 18 and s.failures == 3 and s.censored == 2 and s.n_trials == 5
    assert s.hazard == pytest.approx(3 / 18)
    assert (s.hazard_ci_low, s.hazard_ci_high) == pytest.approx(wilson_interval(3, 18))
    assert s.mfpt_steps == pytest.approx(18 / 3 - 1)
    assert s.mfpt_ci_low < s.mfpt_steps < s.mfpt_ci_high
    # event times T = steps + failed: 3 (d), 1 (d), 6 (d), 5 (c), 3 (c)
    # k:        0  1    2    3               4    5    6
    # at risk:  5  5    4    4               2    2    1
    # deaths:   -  1    0    1               0    0    1
    expected = [1.0, 4 / 5, 4 / 5, 4 / 5 * 3 / 4, 3 / 5, 3 / 5, 0.0]
    assert s.km_steps == tuple(range(7))
    np.testing.assert_allclose(s.km_survival, expected)
    assert s.km_at_risk == (5, 5, 4, 4, 2, 2, 1)
    # Greenwood at k = 3: S^2 (1/(5*4) + 1/(4*3))
    assert s.km_std_error[3] == pytest.approx(0.6 * math.sqrt(1 / 20 + 1 / 12))


def test_step_survival_without_censoring_is_the_empirical_curve():
    steps = np.array([0, 1, 1, 4, 2, 7])
    s = step_survival(steps, np.ones(6, bool))
    for k, v in zip(s.km_steps, s.km_survival, strict=True):
        assert v == pytest.approx(np.mean(steps >= k))


def test_step_survival_edge_cases():
    s = step_survival([8, 8, 8], [False, False, False])
    assert s.hazard == 0.0 and s.mfpt_steps == math.inf and s.hazard_ci_high > 0
    assert s.km_survival == (1.0,) * 9 and "no failures" in s.note
    s = step_survival([0, 0, 0, 0], [True] * 4)
    assert s.hazard == 1.0 and s.mfpt_steps == 0.0 and s.km_survival == (1.0, 0.0)
    s = step_survival([], [])
    assert s.n_trials == 0 and math.isnan(s.hazard) and math.isnan(s.mfpt_steps)
    assert s.km_survival == ()
    s = step_survival([0], [False])
    assert math.isnan(s.hazard) and s.km_survival == (1.0,)


def test_summarize_condition():
    rows = [
        TrialRow("success", "track_end", 9, 0.8, 0.40, (0.50, 0.48, 0.49), 1.0),
        TrialRow("success", "leg_angle_limit", 8, 0.9, 0.44, (0.47,), None),
        TrialRow("fall", "step_timeout", 2, 0.6, 0.30, (0.6, 0.7), None),
        {"outcome": "fall", "reason": "hip_too_low", "steps": 0, "mean_speed_m_s": math.nan},
        TrialRow("abort", "operator", 3, 0.7, 0.4, (0.5,), 2.0),
    ]
    s = summarize_condition(rows, jeffreys=True)
    assert (s.trials, s.successes, s.falls, s.aborted) == (4, 2, 2, 1)
    assert s.success_rate == 0.5
    assert (s.ci_low, s.ci_high) == pytest.approx(wilson_interval(2, 4))
    assert (s.jeffreys_low, s.jeffreys_high) == pytest.approx(jeffreys_interval(2, 4))
    assert s.steps_mean == pytest.approx(19 / 4) and s.steps_median == 5.0
    assert s.steps_std == pytest.approx(np.std([9, 8, 2, 0], ddof=1))
    assert s.speed_mean_m_s == pytest.approx(np.mean([0.8, 0.9, 0.6]))
    assert s.speed_std_m_s == pytest.approx(np.std([0.8, 0.9, 0.6], ddof=1))
    assert s.stride_mean_m == pytest.approx(np.mean([0.40, 0.44, 0.30]))
    periods = [0.50, 0.48, 0.49, 0.47, 0.6, 0.7]
    assert s.step_period_mean_s == pytest.approx(np.mean(periods)) and s.n_step_periods == 6
    assert s.step_period_std_s == pytest.approx(np.std(periods, ddof=1))
    assert s.energy_per_step_mean_j == 1.0  # the aborted trial's 2.0 is not counted
    assert s.fall_reasons == {"hip_too_low": 1, "step_timeout": 1}
    assert s.abort_reasons == {"operator": 1}
    # only the track-end trial is censored: the success that fell after 8 steps is a failure
    assert s.survival.failures == 3 and s.survival.censored == 1
    assert s.survival.steps_at_risk == 9 + 9 + 3 + 1
    assert summarize_condition(rows).jeffreys_low is None


def test_summarize_condition_without_finished_trials():
    for rows in ([], [TrialRow("abort", "board_silent", 0)]):
        s = summarize_condition(rows)
        assert s.trials == 0 and s.successes == 0
        assert math.isnan(s.success_rate) and math.isnan(s.ci_low) and math.isnan(s.ci_high)
        assert math.isnan(s.steps_mean) and math.isnan(s.speed_mean_m_s)
        assert math.isnan(s.energy_per_step_mean_j) and s.survival.n_trials == 0
    assert summarize_condition([TrialRow("abort", "board_silent", 0)]).aborted == 1
    with pytest.raises(ValueError):
        summarize_condition([TrialRow("crashed", "", 0)])
