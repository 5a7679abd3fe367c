"""The rig against the model over every condition at once (``rig.stats.pooled_comparison``,
pooled.csv, the "all conditions pooled" table): the numbers against a computation by hand,
a bias shared by every condition found where each condition alone is inconclusive, empty
cells, and no table without two conditions to pool.

The model's predictions are fixed (``tests.rig.test_report_compare.fixed_model``), so no
Monte Carlo runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize
from scipy import stats as sps

from rig.protocol import parse_protocol
from rig.report.csvfiles import POOLED_COLUMNS
from rig.report.fmt import display_csv
from rig.stats import pooled_comparison
from tests.rig.report_fixtures import MIXED
from tests.rig.test_report_compare import page_tables, quick, read_csv, run

#: (rig successes, rig trials, model successes, model launches) per condition: the rig
#: below the model in four of five, one condition with a zero cell (20/20).
STRATA = [(14, 20, 1812, 2000), (15, 20, 1760, 2000), (12, 20, 1500, 2000),
          (20, 20, 1900, 2000), (9, 20, 1300, 2000)]  # fmt: skip


def cells(k, n, kk, nn):
    """The 2x2 table a, b / c, d: rig walks, rig falls / model walks, model falls."""
    return k, n - k, kk, nn - kk, n + nn


def mh_by_hand(strata):
    return sum(a * d / t for a, b, c, d, t in map(lambda s: cells(*s), strata)) / sum(
        b * c / t for a, b, c, d, t in map(lambda s: cells(*s), strata)
    )


def cmh_by_hand(strata):
    """Sum over strata of a - E(a), squared, over the sum of the hypergeometric variances."""
    num, var = 0.0, 0.0
    for a, b, c, d, t in map(lambda s: cells(*s), strata):
        n1, n0, m1, m0 = a + b, c + d, a + c, b + d
        num += a - n1 * m1 / t
        var += n1 * n0 * m1 * m0 / (t * t * (t - 1))
    return num * num / var


def rbg_interval(strata, z=1.959963984540054):
    """Robins, Breslow and Greenland (1986): the variance of log MH from P, Q, R, S."""
    pr = ps_qr = qs = r_sum = s_sum = 0.0
    for a, b, c, d, t in map(lambda s: cells(*s), strata):
        p, q, r, s = (a + d) / t, (b + c) / t, a * d / t, b * c / t
        pr, ps_qr, qs = pr + p * r, ps_qr + p * s + q * r, qs + q * s
        r_sum, s_sum = r_sum + r, s_sum + s
    var = pr / (2 * r_sum**2) + ps_qr / (2 * r_sum * s_sum) + qs / (2 * s_sum**2)
    log_or = math.log(r_sum / s_sum)
    return math.exp(log_or - z * math.sqrt(var)), math.exp(log_or + z * math.sqrt(var))


def breslow_day_by_hand(strata, odds):
    """Each table's first cell at the common odds ratio (a root found numerically, not the
    quadratic's formula), Tarone's adjustment subtracted."""
    stat, dev, var_sum = 0.0, 0.0, 0.0
    for a, b, c, d, _ in map(lambda s: cells(*s), strata):
        n1, n0, m1 = a + b, c + d, a + c
        lo, hi = max(0, m1 - n0), min(n1, m1)

        def f(x, n1=n1, n0=n0, m1=m1):
            return x * (n0 - m1 + x) - odds * (n1 - x) * (m1 - x)

        e = optimize.brentq(f, lo, hi, xtol=1e-14)
        v = 1 / (1 / e + 1 / (n1 - e) + 1 / (m1 - e) + 1 / (n0 - m1 + e))
        stat += (a - e) ** 2 / v
        dev, var_sum = dev + a - e, var_sum + v
    return stat - dev**2 / var_sum


def test_the_numbers_are_mantel_haenszel_cmh_and_breslow_day():
    pc = pooled_comparison(STRATA)
    assert (pc.conditions, pc.informative) == (5, 5)
    assert (pc.rig_trials, pc.rig_successes, pc.model_launches) == (100, 70, 10000)
    assert pc.odds_ratio == pytest.approx(mh_by_hand(STRATA), rel=1e-12)
    assert (pc.or_ci_low, pc.or_ci_high) == pytest.approx(rbg_interval(STRATA), rel=1e-9)
    assert not pc.or_ci_corrected
    assert pc.cmh_chi2 == pytest.approx(cmh_by_hand(STRATA), rel=1e-12)  # no correction
    assert pc.cmh_p == pytest.approx(sps.chi2.sf(cmh_by_hand(STRATA), 1), rel=1e-9)
    bd = breslow_day_by_hand(STRATA, mh_by_hand(STRATA))
    assert pc.homogeneity_chi2 == pytest.approx(bd, rel=1e-7)
    assert pc.homogeneity_df == 4
    assert pc.homogeneity_p == pytest.approx(sps.chi2.sf(bd, 4), rel=1e-6)
    # four below (14/20 < 0.906 ...), one above (20/20 > 0.95): 2 * P(X <= 1), X ~ B(5, 1/2)
    assert (pc.below, pc.above, pc.ties) == (4, 1, 0)
    assert pc.sign_p == pytest.approx(2 * (1 + 5) / 2**5)


def test_a_tiny_p_keeps_its_digits():
    """statsmodels' 1 - cdf reads 0 below 1e-16; the chi-squared survival function does not."""
    strata = [(2, 20, 1800, 2000), (3, 20, 1900, 2000)]
    pc = pooled_comparison(strata)
    assert 0 < pc.cmh_p == pytest.approx(sps.chi2.sf(cmh_by_hand(strata), 1), rel=1e-9)
    assert pc.cmh_p < 1e-16


def test_zero_cells():
    """A condition without a success or a failure on either side (0/20 against 0/2000,
    20/20 against 2000/2000) adds nothing and is left out of MH, CMH and Breslow-Day; a rig
    at 20/20 or 0/20 against a model that is not is used as it is, no 0.5 added."""
    empty = [(0, 20, 0, 2000), (20, 20, 2000, 2000)]
    pc = pooled_comparison(STRATA + empty)
    bare = pooled_comparison(STRATA)
    assert (pc.conditions, pc.informative, pc.ties) == (7, 5, 2)
    for name in ("odds_ratio", "or_ci_low", "or_ci_high", "cmh_chi2", "homogeneity_chi2"):
        assert getattr(pc, name) == pytest.approx(getattr(bare, name), rel=1e-12), name
    assert pc.homogeneity_df == 4 and pc.sign_p == bare.sign_p
    # the model at 2000/2000, the rig not: a zero cell, used as it is
    with_full_model = [*STRATA, (18, 20, 2000, 2000)]
    pc = pooled_comparison(with_full_model)
    assert pc.informative == 6 and pc.below == 5
    assert pc.odds_ratio == pytest.approx(mh_by_hand(with_full_model), rel=1e-12)
    assert pc.cmh_chi2 == pytest.approx(cmh_by_hand(with_full_model), rel=1e-12)
    assert math.isfinite(pc.homogeneity_chi2) and not pc.or_ci_corrected


def test_every_table_empty_on_one_side_gives_an_open_interval():
    """The rig never walks (0/20 in each) against a model that does: the MH estimate is 0,
    the interval 0 to a finite end taken from the tables with 0.5 added to every cell; the
    CMH test needs no correction and rejects."""
    strata = [(0, 20, 1800, 2000), (0, 20, 1500, 2000)]
    pc = pooled_comparison(strata)
    assert pc.odds_ratio == 0.0 and pc.or_ci_low == 0.0 and pc.or_ci_corrected
    shifted = [tuple(x + 0.5 for x in cells(*s)[:4]) for s in strata]
    as_strata = [(a, a + b, c, c + d) for a, b, c, d in shifted]
    assert pc.or_ci_high == pytest.approx(rbg_interval(as_strata)[1], rel=1e-9)
    assert pc.cmh_chi2 == pytest.approx(cmh_by_hand(strata), rel=1e-12) and pc.cmh_p < 1e-6
    assert math.isnan(pc.homogeneity_chi2)  # no finite common odds ratio to test against
    up = pooled_comparison([(20, 20, 1800, 2000), (20, 20, 1500, 2000)])
    assert math.isinf(up.odds_ratio) and math.isinf(up.or_ci_high) and up.or_ci_corrected
    assert 0 < up.or_ci_low < 1e3


def test_breslow_day_at_an_odds_ratio_of_one():
    """Two conditions off the model in opposite directions by as much: the MH estimate is
    exactly 1 (where statsmodels' quadratic degenerates), the odds are far from common."""
    strata = [(15, 20, 1000, 2000), (5, 20, 1000, 2000)]
    pc = pooled_comparison(strata)
    assert pc.odds_ratio == 1.0 and pc.cmh_chi2 == pytest.approx(0.0, abs=1e-12)
    assert pc.homogeneity_chi2 == pytest.approx(breslow_day_by_hand(strata, 1.0), rel=1e-9)
    assert pc.homogeneity_p < 0.01
    assert pooled_comparison([(10, 20, 1000, 2000), (5, 20, 500, 2000)]).homogeneity_p == (
        pytest.approx(1.0))  # fmt: skip


def test_nothing_to_pool():
    pc = pooled_comparison([(0, 20, 0, 2000), (20, 20, 2000, 2000)])
    assert pc.informative == 0 and pc.ties == 2
    assert all(math.isnan(x) for x in (pc.odds_ratio, pc.cmh_p, pc.sign_p, pc.homogeneity_p))


#: MIXED at 20 trials a condition, 2000 model launches.
PROTOCOL = MIXED.replace("repetitions: 2", "repetitions: 20").replace(
    "model: {trials: 20}", "model: {trials: 2000}"
)


def test_a_bias_in_every_condition_is_found_where_no_row_shows_it(tmp_path, monkeypatch):
    """The rig 16/20 (0.80) against the model's 0.90 in three conditions and 20/20 against
    2000/2000 in the fourth: each row is inconclusive, the pooled test rejects, and the page
    shows the pooled table right under the verdicts with pooled.csv's numbers."""
    protocol = parse_protocol(PROTOCOL, "mixed.yaml")
    outcomes = {i: [quick("s")] * 16 + [quick("f")] * 4 for i in (1, 2, 3)}
    outcomes[4] = [quick("s")] * 20
    files = run(tmp_path, monkeypatch, protocol, outcomes, {1: 0.9, 2: 0.9, 3: 0.9, 4: 1.0})
    rows = read_csv(files.conditions_csv)
    assert [r["verdict"] for r in rows] == ["inconclusive"] * 4
    assert all(float(r["p_holm"]) > 0.05 for r in rows)
    (row,) = read_csv(files.out / "pooled.csv")
    assert tuple(row) == POOLED_COLUMNS
    strata = [(16, 20, 1800, 2000)] * 3
    assert int(row["conditions_pooled"]) == 4 and int(row["conditions_informative"]) == 3
    assert (row["conditions_rig_below_model"], row["conditions_rig_above_model"],
            row["conditions_rig_equal_model"]) == ("3", "0", "1")  # fmt: skip
    assert float(row["mh_odds_ratio_rig_over_model"]) == pytest.approx(16 * 200 / (4 * 1800))
    assert float(row["cmh_chi2_1df"]) == pytest.approx(cmh_by_hand(strata), rel=1e-12)
    # each condition alone: not even its uncorrected exact p is below 5 %; pooled, it is
    assert float(row["cmh_p"]) < 0.05 < min(float(r["p_value"]) for r in rows)
    assert float(row["mh_odds_ratio_ci_high"]) < 1
    html = files.index_html.read_text(encoding="utf-8")
    assert html.index('id="vs_model"') < html.index('id="pooled"') < html.index('id="outcomes"')
    (shown,) = page_tables(html)["pooled"]
    assert shown["CMH p"] == display_csv("cmh_p", row["cmh_p"])
    assert shown["MH odds ratio, rig / model"] == "0.444"
    assert shown["rig below model"] == "3"
    assert "not in which condition" in html and "add nothing to MH" in html
    md = files.report_md.read_text(encoding="utf-8")
    assert "## Rig against the model, all conditions pooled" in md


def test_no_pooled_table_with_one_condition(tmp_path, monkeypatch):
    """One condition with trials: the row says all there is; pooled.csv keeps its header."""
    protocol = parse_protocol(PROTOCOL, "mixed.yaml")
    outcomes = {1: [quick("s")] * 3 + [quick("f")] * 3}
    files = run(tmp_path, monkeypatch, protocol, outcomes, {1: 0.9, 2: 0.9, 3: 0.9, 4: 0.9})
    assert files.report.pooled is None
    assert (files.out / "pooled.csv").read_text(encoding="utf-8").strip() == ",".join(
        POOLED_COLUMNS
    )
    assert 'id="pooled"' not in files.index_html.read_text(encoding="utf-8")
    assert "all conditions pooled" not in files.report_md.read_text(encoding="utf-8")


def test_the_sign_test_counts_directions():
    """Eight of nine below and one equal: the tie is dropped, 2 / 2^8 two-sided."""
    strata = [(16, 20, 1800, 2000)] * 8 + [(18, 20, 1800, 2000)]
    pc = pooled_comparison(strata)
    assert (pc.below, pc.above, pc.ties) == (8, 0, 1)
    assert pc.sign_p == pytest.approx(2 / 2**8)
    assert np.isclose(pc.sign_p, sps.binomtest(8, 8).pvalue)
