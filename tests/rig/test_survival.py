"""Step survival (the launch apart from the walk, Kaplan-Meier bands) and the trend fits
(Firth's penalized likelihood, profile-likelihood intervals, likelihood-ratio tests),
each against an independent computation: scipy, statsmodels or a direct maximisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps
from scipy.optimize import minimize

from rig.stats import (
    LAUNCH_STEPS,
    fit_logistic,
    logistic_trend,
    model_step_survival,
    step_survival,
)

# --- the launch apart from the walk --------------------------------------------------------


def test_launch_and_walking_hazard_by_hand():
    # two launch falls; falls after 3 and 5 strikes; two walks censored at 12 strikes
    steps = [0, 0, 3, 5, 12, 12]
    failed = [True, True, True, True, False, False]
    s = step_survival(steps, failed)
    assert LAUNCH_STEPS == 2 and s.launch_steps == 2
    assert (s.launch_trials, s.launch_failures) == (6, 2)
    assert s.launch_fail_p == pytest.approx(2 / 6)
    ci = sps.binomtest(2, 6).proportion_ci(0.95, method="wilson")
    assert (s.launch_fail_ci_low, s.launch_fail_ci_high) == pytest.approx((ci.low, ci.high))
    # after the second strike: 2 + 4 attempted by the falls (the last failed), 10 + 10 survived
    assert (s.walking_failures, s.walking_steps_at_risk) == (2, 26)
    assert s.step_hazard == pytest.approx(2 / 26)
    exact = sps.binomtest(2, 26).proportion_ci(0.95, method="exact")
    assert (s.step_hazard_ci_low, s.step_hazard_ci_high) == pytest.approx((exact.low, exact.high))
    assert s.walking_mfpt_steps == pytest.approx(26 / 2 - 1)
    assert s.walking_mfpt_ci_low == pytest.approx(1 / exact.high - 1)
    assert s.walking_mfpt_ci_high == pytest.approx(1 / exact.low - 1)
    # the older constant hazard keeps its meaning: every attempted step, the launch included
    assert s.hazard == pytest.approx(4 / (1 + 1 + 4 + 6 + 12 + 12))
    # and it is what extrapolated the launch: its MFPT is far below the walk's
    assert s.mfpt_steps == pytest.approx(8.0) and s.mfpt_steps < s.walking_mfpt_steps


def test_a_fall_after_the_first_strike_is_a_launch_failure():
    """A short first step that strikes and then falls (Model 2's falls on the virtual
    robot) belongs to the launch, not to the walk; with launch_steps=1 it would not."""
    steps, failed = [1, 1, 0, 9, 9], [True, True, True, False, False]
    s = step_survival(steps, failed)
    assert (s.launch_failures, s.launch_trials) == (3, 5)
    assert (s.walking_failures, s.walking_steps_at_risk) == (0, 7 + 7)
    one = step_survival(steps, failed, launch_steps=1)
    assert (one.launch_failures, one.launch_trials) == (1, 5)
    assert (one.walking_failures, one.walking_steps_at_risk) == (2, 1 + 1 + 8 + 8)
    with pytest.raises(ValueError, match="launch_steps"):
        step_survival(steps, failed, launch_steps=0)


def test_no_fall_after_the_launch_gives_an_infinite_mfpt_with_a_finite_bound():
    s = step_survival([0, 8, 8, 8], [True, False, False, False])
    assert s.launch_fail_p == 0.25 and s.step_hazard == 0.0
    assert s.walking_mfpt_steps == math.inf
    assert s.step_hazard_ci_low == 0.0
    assert s.step_hazard_ci_high == pytest.approx(1 - 0.025 ** (1 / 18))  # exact, k = 0
    assert math.isfinite(s.walking_mfpt_ci_low) and s.walking_mfpt_ci_high == math.inf


def test_a_trial_censored_before_the_launch_ends_is_not_a_launch():
    s = step_survival([0, 1, 0, 4], [False, False, True, False])
    assert (s.launch_trials, s.launch_failures) == (2, 1)
    assert s.walking_steps_at_risk == 2 and s.walking_failures == 0
    s = step_survival([0, 1], [True, True])  # nobody walked: no walking hazard at all
    assert s.launch_fail_p == 1.0 and math.isnan(s.step_hazard)
    assert s.walking_steps_at_risk == 0 and math.isnan(s.walking_mfpt_steps)


@pytest.mark.parametrize("launch_steps", [1, 2])
def test_the_decomposition_recovers_a_launch_and_a_step_hazard(launch_steps):
    """Simulated walks: a launch of ``launch_steps`` steps falls with 0.3, every later step
    with 0.04, censored at 12 strikes; both estimates within their 95 % intervals of the
    truth, and the constant hazard's MFPT far below the true walk's."""
    rng = np.random.default_rng(5)
    n = 4000
    launch_fall = rng.random(n) < 0.3
    fell_at = rng.integers(0, launch_steps, n)  # the launch's step it fell in
    # strikes reached by a walk: L + the steps survived after the L-th (geometric)
    walk = launch_steps + rng.geometric(0.04, n) - 1
    steps = np.where(launch_fall, fell_at, np.minimum(walk, 12))
    failed = launch_fall | (walk < 12)
    s = step_survival(steps, failed, launch_steps=launch_steps)
    assert s.launch_fail_ci_low < 0.3 < s.launch_fail_ci_high
    assert s.step_hazard_ci_low < 0.04 < s.step_hazard_ci_high
    assert s.walking_mfpt_ci_low < 1 / 0.04 - 1 < s.walking_mfpt_ci_high
    assert s.mfpt_steps < 0.6 * (1 / 0.04 - 1)


def test_model_survival_is_censored_at_the_success_cap():
    s = model_step_survival([0, 2, 8, 8, 8], min_steps=8)
    assert (s.failures, s.censored) == (2, 3)
    assert s.launch_fail_p == pytest.approx(1 / 5)
    assert (s.walking_failures, s.walking_steps_at_risk) == (1, 1 + 6 * 3)


# --- Kaplan-Meier and its band -------------------------------------------------------------


def test_kaplan_meier_and_its_band_match_statsmodels():
    from statsmodels.duration.survfunc import SurvfuncRight

    steps = np.array([0, 0, 1, 2, 2, 3, 5, 5, 7, 8, 8, 8, 4, 6])
    failed = np.array([1, 1, 1, 1, 0, 1, 1, 0, 1, 0, 0, 0, 0, 1], bool)
    s = step_survival(steps, failed)
    ref = SurvfuncRight(steps + failed, failed.astype(int))
    z = sps.norm.ppf(0.975)
    for t, sp, se in zip(ref.surv_times, ref.surv_prob, ref.surv_prob_se, strict=True):
        k = int(t)
        assert s.km_survival[k] == pytest.approx(sp, abs=1e-12)
        assert s.km_std_error[k] == pytest.approx(se, abs=1e-12)
        # log-log band from statsmodels' Greenwood: S^exp(+-z se / (S |log S|))
        w = z * se / (sp * abs(math.log(sp)))
        assert s.km_ci_low[k] == pytest.approx(sp ** math.exp(w), abs=1e-12)
        assert s.km_ci_high[k] == pytest.approx(sp ** math.exp(-w), abs=1e-12)
    lo, hi, est = map(np.asarray, (s.km_ci_low, s.km_ci_high, s.km_survival))
    assert np.all((lo >= 0) & (lo <= est) & (est <= hi) & (hi <= 1))
    assert s.km_steps == tuple(range(len(s.km_survival)))  # one value per integer step
    assert (lo[0], hi[0]) == (1.0, 1.0)


# --- Firth's penalized likelihood ----------------------------------------------------------


def _penalized_nll(beta, X, y):
    """An independent -(log L + 1/2 log det I): the Jeffreys-prior penalty."""
    eta = X @ beta
    p = 1 / (1 + np.exp(-eta))
    info = X.T @ (X * (p * (1 - p))[:, None])
    return -(np.sum(y * eta - np.log1p(np.exp(eta))) + 0.5 * np.linalg.slogdet(info)[1])


def _direct_max(X, y, fixed=None, value=0.0, start=None):
    """The penalized maximum by Nelder-Mead then BFGS (fixed: coefficient held at value)."""
    free = [i for i in range(X.shape[1]) if i != fixed]

    def f(b_free):
        b = np.empty(X.shape[1])
        b[free] = b_free
        if fixed is not None:
            b[fixed] = value
        return _penalized_nll(b, X, y)

    x0 = np.zeros(len(free)) if start is None else np.asarray(start)[free]
    opts = {"xatol": 1e-10, "fatol": 1e-13, "maxiter": 40000, "maxfev": 40000}
    r = minimize(f, x0, method="Nelder-Mead", options=opts)
    r = minimize(f, r.x, method="BFGS", options={"gtol": 1e-10})
    return r.x, -r.fun


#: Separated by l_6 (every walk at the longer arms), and an overlapping set.
SEPARATED = ([0, 0, 0, 0, 1, 1, 1, 1, 1], [0.05, 0.05, 0.08, 0.08, 0.11, 0.11, 0.14, 0.14, 0.17])
OVERLAP = (
    [0, 1, 0, 0, 1, 0, 1, 1, 0, 1, 1, 1, 0, 1, 1],
    [0.05, 0.05, 0.05, 0.08, 0.08, 0.08, 0.11, 0.11, 0.11, 0.14, 0.14, 0.14, 0.17, 0.17, 0.17],
)


@pytest.mark.parametrize("data", [SEPARATED, OVERLAP], ids=["separated", "overlap"])
def test_firth_matches_a_direct_maximisation(data):
    y, l6 = (np.asarray(v, dtype=float) for v in data)
    fit = fit_logistic(y, {"l_6": l6}, "success ~ 1 + l_6", method="firth")
    X = np.column_stack([np.ones(y.size), l6])
    # a direct search on centred columns (the same maximum), mapped back
    Zc = np.column_stack([np.ones(y.size), (l6 - l6.mean()) / l6.std()])
    g, _ = _direct_max(Zc, y)
    ref = np.array([g[0] - g[1] * l6.mean() / l6.std(), g[1] / l6.std()])
    est = np.array([fit.coef("intercept").estimate, fit.coef("l_6").estimate])
    np.testing.assert_allclose(est, ref, rtol=1e-6, atol=1e-6)
    # the penalty moves by a constant with the parametrisation: compare on X's own
    pll = -_penalized_nll(ref, X, y)
    assert fit.log_likelihood == pytest.approx(pll, abs=1e-9)
    # the profile interval's ends: where the penalized profile falls chi2(0.95)/2 below
    drop = sps.chi2.ppf(0.95, 1) / 2
    c = fit.coef("l_6")
    for end in (c.ci_low, c.ci_high):
        _, prof = _direct_max(X, y, fixed=1, value=end, start=est)
        assert prof == pytest.approx(pll - drop, abs=1e-6)
    # the penalized likelihood-ratio test of a zero slope
    _, at_zero = _direct_max(X, y, fixed=1, value=0.0, start=est)
    assert c.lr_statistic == pytest.approx(2 * (pll - at_zero), abs=1e-6)
    assert c.p_value == pytest.approx(sps.chi2.sf(2 * (pll - at_zero), 1), rel=1e-5)


def test_separated_data_get_a_finite_firth_estimate_and_say_so():
    y, l6 = SEPARATED
    fit = logistic_trend(y, l6, [0.05] * len(y)).per_mass[0.05]
    assert fit.ok and fit.method == "firth" and fit.separated
    assert "separated" in fit.note and "Firth" in fit.note
    c = fit.coef("l_6")
    assert 0 < c.estimate < math.inf and math.isfinite(c.std_error)
    assert c.ci_low < c.estimate < c.ci_high and math.isfinite(c.ci_high)
    # ML cannot: no estimate, and it says why
    ml = fit_logistic(np.asarray(y, float), {"l_6": np.asarray(l6)}, "f", method="ml")
    assert ml.status == "failed" and "no ML estimate" in ml.note
    # all successes too: Firth's intercept is logit((k + 1/2) / (n + 1)) without regressors
    same = logistic_trend([1] * 6, [0.1, 0.1, 0.2, 0.2, 0.3, 0.3], [0.05] * 6).per_mass[0.05]
    assert same.ok and same.separated and "all successes" in same.note
    assert math.isfinite(same.coef("l_6").estimate)


def test_firth_is_close_to_ml_on_well_behaved_data():
    rng = np.random.default_rng(2)
    l6 = np.repeat([0.05, 0.08, 0.11, 0.14, 0.17], 200)
    y = (rng.random(l6.size) < 1 / (1 + np.exp(-(-1.5 + 15 * l6)))).astype(float)
    ml = fit_logistic(y, {"l_6": l6}, "f", method="ml")
    firth = fit_logistic(y, {"l_6": l6}, "f", method="firth")
    auto = fit_logistic(y, {"l_6": l6}, "f")
    assert auto.method == "ml"  # plenty of events: no penalty
    a, b = ml.coef("l_6"), firth.coef("l_6")
    assert abs(a.estimate - b.estimate) < 0.05 * a.std_error
    assert abs(b.estimate) < abs(a.estimate)  # Firth shrinks towards zero


def test_ml_intervals_and_tests_match_statsmodels():
    import statsmodels.api as sm

    rng = np.random.default_rng(4)
    l6 = np.tile([0.05, 0.1, 0.15, 0.2], 150)
    mc = np.repeat([0.05, 0.1, 0.2], 200)
    eta = -2.0 + 12.0 * l6 + 3.0 * mc
    y = (rng.random(l6.size) < 1 / (1 + np.exp(-eta))).astype(float)
    fit = logistic_trend(y, l6, mc).pooled
    assert fit.method == "ml"
    X = np.column_stack([np.ones(y.size), l6, mc])
    full = sm.Logit(y, X).fit(disp=0)
    np.testing.assert_allclose([c.estimate for c in fit.coefficients], full.params, rtol=1e-7)
    np.testing.assert_allclose([c.std_error for c in fit.coefficients], full.bse, rtol=1e-6)
    np.testing.assert_allclose([c.wald_p for c in fit.coefficients], full.pvalues, rtol=1e-6)
    for j, name in ((1, "l_6"), (2, "m_c")):
        reduced = sm.Logit(y, np.delete(X, j, axis=1)).fit(disp=0)
        lr = 2 * (full.llf - reduced.llf)
        c = fit.coef(name)
        assert c.lr_statistic == pytest.approx(lr, rel=1e-7)
        assert c.p_value == pytest.approx(sps.chi2.sf(lr, 1), rel=1e-6)
        # profile ends: statsmodels' offset fits at the bound give the chi2 drop
        drop = sps.chi2.ppf(0.95, 1) / 2
        for end in (c.ci_low, c.ci_high):
            off = sm.Logit(y, np.delete(X, j, axis=1), offset=end * X[:, j]).fit(disp=0)
            assert off.llf == pytest.approx(full.llf - drop, abs=1e-7)


def test_the_moment_term_is_tested_by_its_likelihood_ratio():
    """Success that depends on the static moment m_c l_6 only: the moment model's
    interaction is found, and its LR statistic is the two nested fits' deviance gap."""
    rng = np.random.default_rng(8)
    l6 = np.tile(np.repeat([0.05, 0.1, 0.15, 0.2], 60), 3)
    mc = np.repeat([0.05, 0.15, 0.3], 240)
    y = (rng.random(l6.size) < 1 / (1 + np.exp(-(-2.0 + 80.0 * mc * l6)))).astype(float)
    t = logistic_trend(y, l6, mc)
    assert t.moment is not None and t.moment.ok and t.moment.method == "ml"
    c = t.moment.coef("m_c*l_6")
    assert c.ci_low < 80.0 < c.ci_high and c.p_value < 0.01
    gap = 2 * (t.moment.log_likelihood - t.pooled.log_likelihood)
    assert c.lr_statistic == pytest.approx(gap, rel=1e-6)


def test_nothing_varies_no_fit_has_a_slope():
    t = logistic_trend([0, 1, 1, 0, 1], [0.17] * 5, [0.05] * 5)
    assert t.per_mass[0.05].status == "single_value"
    assert t.pooled.status == "single_value" and t.moment.status == "single_value"
