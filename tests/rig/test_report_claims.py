"""The report's "paper's claims" table (``rig.report.claims``): each claim's numbers against
an independent computation (scipy, statsmodels) from the same trials, a claim met and one
not, claims whose condition is not in the session, the page against claims.csv, and
``rig report --claims``."""

from __future__ import annotations

import csv
import html as htmllib
import re
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps
from statsmodels.stats.proportion import proportion_confint

from rig.cli import main
from rig.predict import predict
from rig.protocol import parse_protocol
from rig.report import ReportOptions, build_report, make_report
from rig.report.fmt import display_csv
from rig.session import load_session
from tests.rig.report_fixtures import (
    MIXED,
    TrialSpec,
    make_session,
    mixed_protocol,
    paper_protocol,
)

#: Model 1: 17 of 20 past 5 steps (the issue's rig figure); Model 2: 15 of 20 past 8.
MODEL1 = ["s"] * 17 + [TrialSpec("fall", steps=3)] * 3
MODEL2 = ["s"] * 15 + [TrialSpec("fall", steps=2)] * 5


def _claims_file(tmp_path: Path, speed_m_s: float) -> Path:
    """A lab's claims: the paper's two steps claims, a speed the session meets, an energy it
    does not, one at another amplitude and a trend the session cannot speak to."""
    p = tmp_path / "lab.yaml"
    p.write_text(f"""
name: lab
claims:
  - {{id: m1_5, model: 1, more_than_steps: 5, paper: 0.0, trials: 20, met_if: {{at_most: 0.05}}}}
  - {{id: m2_8, model: 2, more_than_steps: 8, paper: 0.25, trials: 20,
     met_if: {{between: [0.15, 0.35]}}}}
value_claims:
  - {{id: m2_speed, model: 2, A_m: 0.08, quantity: speed_m_s, paper: {speed_m_s!r},
     met_if: {{within_percent: 10}}}}
  - {{id: m1_energy, model: 1, quantity: restored_energy_j, paper: 100.0,
     met_if: {{within_percent: 10}}}}
  - {{id: m2_speed_a10, model: 2, A_m: 0.10, quantity: speed_m_s, paper: 0.9358,
     met_if: {{within_percent: 10}}}}
trend_claims:
  - {{id: l6_trend, quantity: speed_m_s, vary: l_6, sign: 1, theta_c_rad: 1.18}}
""")
    return p


@pytest.fixture(scope="module")
def paper_session(tmp_path_factory) -> Path:
    return make_session(tmp_path_factory.mktemp("paper") / "s", {1: MODEL1, 2: MODEL2},
                        protocol=paper_protocol())  # fmt: skip


def _successes(session: Path, condition: int, column: str) -> np.ndarray:
    rows = load_session(session).trials
    return np.array([getattr(r, column) for r in rows
                     if r.condition == condition and r.outcome == "success"])  # fmt: skip


def _steady_speeds(session: Path, condition: int) -> np.ndarray:
    """Each success's distance over time of its steps from the fifth (index 4) on, from
    its MCAP's step records: the steady gait the claims' values stand on (not trials.csv's
    whole-trial speed, the launch's transient in it)."""
    s = load_session(session)
    out = []
    for r in s.trials:
        if r.condition == condition and r.outcome == "success":
            steps = sorted(s.read(r).steps, key=lambda x: x.index)[4:]
            out.append(sum(x.stride_m for x in steps) / sum(x.period_s for x in steps))
    return np.array(out)


def _report(session: Path, claims: str, tmp_path: Path, **kw):
    opts = ReportOptions(out=tmp_path / "r", model=False, show_progress=False, claims=claims, **kw)
    return build_report(session, opts)


def test_steps_claims_are_the_exact_binomial_tests_of_the_trials(paper_session, tmp_path):
    speed = float(_steady_speeds(paper_session, 2).mean())
    rep = _report(paper_session, str(_claims_file(tmp_path, speed)), tmp_path)
    rows = {r.id: r for r in rep.claims.rows}
    m1, m2 = rows["m1_5"], rows["m2_8"]
    # Model 1: 17 of 20 went past 5 steps, where the paper says none did
    assert (m1.k_trials, m1.n_trials) == (17, 20)
    assert m1.p_value == 0.0 and m1.verdict == "differs"
    # Model 2: 15 of 20 past 8 (9 heel strikes or more), against the paper's quarter
    assert (m2.k_trials, m2.n_trials) == (15, 20) and m2.rig_value == 0.75
    assert m2.p_value == pytest.approx(sps.binomtest(15, 20, 0.25).pvalue, rel=1e-12)
    assert m2.p_value == pytest.approx(3.8e-6, rel=0.05)  # the figure
    lo, hi = proportion_confint(15, 20, alpha=0.05, method="wilson")
    assert (m2.rig_ci_low, m2.rig_ci_high) == pytest.approx((lo, hi), rel=1e-9)
    eq = max(sps.binomtest(15, 20, 0.15, alternative="greater").pvalue,
             sps.binomtest(15, 20, 0.35, alternative="less").pvalue)  # fmt: skip
    assert m2.equivalence_p == pytest.approx(eq, rel=1e-9)
    # Holm over the claims shown: the smallest p times their number, and so on
    ps = np.array([r.p_value for r in rep.claims.rows])
    order = np.argsort(ps)
    holm = np.maximum.accumulate(np.minimum(1, ps[order] * (len(ps) - np.arange(len(ps)))))
    assert [rep.claims.rows[i].p_holm for i in order] == pytest.approx(list(holm))
    assert m2.verdict == "differs" and m2.tolerance == "±0.1"


def test_a_gait_value_met_and_one_not_with_the_t_tests_of_the_successful_trials(
    paper_session, tmp_path
):
    speeds = _steady_speeds(paper_session, 2)
    whole = _successes(paper_session, 2, "mean_speed_m_s")  # the old, whole-trial value
    assert not np.allclose(speeds, whole, rtol=1e-9)
    rep = _report(paper_session, str(_claims_file(tmp_path, float(speeds.mean()))), tmp_path)
    rows = {r.id: r for r in rep.claims.rows}
    sp = rows["m2_speed"]
    assert sp.n_trials == 15 and sp.rig_value == pytest.approx(speeds.mean(), rel=1e-12)
    ci = sps.t.interval(0.95, len(speeds) - 1, loc=speeds.mean(), scale=sps.sem(speeds))
    assert (sp.rig_ci_low, sp.rig_ci_high) == pytest.approx(ci, rel=1e-9)
    assert sp.p_value == pytest.approx(sps.ttest_1samp(speeds, speeds.mean()).pvalue)
    low, high = 0.9 * speeds.mean(), 1.1 * speeds.mean()
    tost = max(sps.ttest_1samp(speeds, low, alternative="greater").pvalue,
               sps.ttest_1samp(speeds, high, alternative="less").pvalue)  # fmt: skip
    assert sp.equivalence_p == pytest.approx(tost, rel=1e-9)
    assert sp.verdict.startswith("equivalent within ±")  # met
    en = rows["m1_energy"]  # the fixture's pumping legs do nowhere near 100 J a step
    assert en.n_trials == 17 and en.verdict == "differs"  # not met
    assert not np.isfinite(sp.model_nominal)  # --no-model: no model column


def test_claims_the_session_cannot_speak_to_are_listed_apart(paper_session, tmp_path):
    rep = _report(paper_session, str(_claims_file(tmp_path, 0.6)), tmp_path)
    shown = {r.id for r in rep.claims.rows}
    absent = dict(rep.claims.absent)
    assert shown == {"m1_5", "m2_8", "m2_speed", "m1_energy"}
    assert "for A = 0.1 m" in absent["m2_speed_a10"]
    assert "differ in l_6 alone" in absent["l6_trend"]
    # Model 1 a condition without a trial yet; then a protocol without Model 1 or 2
    other = make_session(tmp_path / "mixed", {1: ["s", "f"], 2: ["s", "s"]},
                         protocol=mixed_protocol())  # fmt: skip
    rep = _report(other, str(_claims_file(tmp_path, 0.6)), tmp_path)
    assert "Model 1 has no finished trial" in dict(rep.claims.absent)["m1_5"]
    text = MIXED.replace("    - {m_c: 0.0}\n", "").replace(
        "    - {m_c: 0.05, l_6: 0.17, theta_c: 1.18}\n", ""
    )
    proto = parse_protocol(text, file="no_models.yaml")
    other = make_session(tmp_path / "none", {1: ["s", "s"], 2: ["s"]}, protocol=proto)
    rep = _report(other, str(_claims_file(tmp_path, 0.6)), tmp_path)
    absent = dict(rep.claims.absent)
    assert "no Model 1 condition" in absent["m1_5"] and "no Model 2" in absent["m2_speed"]
    assert [r.id for r in rep.claims.rows] == ["l6_trend"]  # l_6 varies at 0.1 kg


def test_a_trend_is_the_least_squares_slope_of_the_successful_trials(tmp_path):
    # conditions 1 and 2: m_c 0.1 kg at l_6 0.17 and 0.10 m (theta_c 1.18): one group
    s = make_session(tmp_path / "s", {1: ["s", "s", "s", "f"], 2: ["s", "s", "s"], 3: ["s"]},
                     protocol=mixed_protocol())  # fmt: skip
    rep = _report(s, "paper", tmp_path)
    row = {r.id: r for r in rep.claims.rows}["fig13_speed_rises_with_l6"]
    y1, y2 = _steady_speeds(s, 1), _steady_speeds(s, 2)
    fit = sps.linregress([0.17] * len(y1) + [0.10] * len(y2), np.concatenate([y1, y2]))
    assert row.rig_value == pytest.approx(fit.slope, rel=1e-9)
    assert row.p_value == pytest.approx(fit.pvalue, rel=1e-9)
    half = sps.t.ppf(0.975, len(y1) + len(y2) - 2) * fit.stderr
    assert row.rig_ci_high - row.rig_value == pytest.approx(half, rel=1e-9)
    want = "inconclusive" if fit.pvalue >= 0.05 else ("same sign" if fit.slope > 0 else "differs")
    assert row.verdict == want
    # the mass trend: m_c 0.1 against 0.05 kg at l_6 0.17 m
    assert "fig13_speed_rises_with_m_c" in {r.id for r in rep.claims.rows}


def test_the_model_counts_past_the_success_criterion_where_a_claim_does(tmp_path):
    s = make_session(tmp_path / "s", {1: MODEL1[:6], 2: MODEL2[:6]}, protocol=paper_protocol(20))
    cache = tmp_path / "cache"
    opts = ReportOptions(out=tmp_path / "r", model_trials=20, cache_dir=cache,
                         show_progress=False)  # fmt: skip
    rep = build_report(s, opts)
    rows = {r.id: r for r in rep.claims.rows}
    proto = paper_protocol(20)
    m2 = next(c for c in proto.conditions if c.m_c_kg > 0)
    # the model's launches walked to 9 heel strikes, independently of the report
    p9 = predict(proto.params_for(m2), 9, proto.launch, 20, proto.seed, workers=1,
                 cache_dir=tmp_path / "other")  # fmt: skip
    want = np.mean(np.asarray(p9.steps_reached) > 8)
    assert rows["model2_beyond_8_steps_a_quarter"].model_nominal == pytest.approx(want)
    one = next(c for c in rep.conditions if c.m_c_kg == 0)
    assert rows["model1_at_most_5_steps"].model_nominal == pytest.approx(
        np.mean(np.asarray(one.prediction.steps_reached) > 5)
    )
    two = next(c for c in rep.conditions if c.m_c_kg > 0)
    assert rows["table2_model2_speed"].model_nominal == two.prediction.speed_m_s
    assert rows["table2_model2_sr"].model_nominal == two.prediction.specific_resistance


@pytest.fixture
def no_figures(monkeypatch):
    """The pages without their PNGs: the claims table is what these tests read."""
    monkeypatch.setattr("rig.report.write_plots", lambda report, out: ([], []))


def test_the_page_shows_what_claims_csv_holds(paper_session, tmp_path, no_figures):
    files = make_report(paper_session, ReportOptions(out=tmp_path / "r", model=False,
                                                     show_progress=False))  # fmt: skip
    rows = list(csv.DictReader((files.out / "claims.csv").open(encoding="utf-8")))
    assert {r["claim_id"] for r in rows} >= {"model1_at_most_5_steps", "table2_model2_speed"}
    page = files.index_html.read_text(encoding="utf-8")
    table = page[page.index('<table id="claims">') :]
    table = table[: table.index("</table>")]
    trs = re.findall(r"<tr>(.*?)</tr>|<tr class=\"disagree\">(.*?)</tr>", table)
    body = [a or b for a, b in trs if "<td" in (a or b)]
    assert len(body) == len(rows)
    for tr, rec in zip(body, rows, strict=True):
        for col, value, text in re.findall(
            r'data-col="([^"]+)" data-value="([^"]*)">([^<]*)</td>', tr
        ):
            assert htmllib.unescape(value) == rec[col], col
            if (col, rec["claim_kind"]) not in (("rig_value", "steps"), ("paper_value", "trend")):
                assert htmllib.unescape(text) == display_csv(col, rec[col]), col
    assert "The paper's claims" in (files.out / "report.md").read_text(encoding="utf-8")
    assert "more than K heel strikes" in page  # the caption says how steps are counted


def test_rig_report_claims_none_and_a_bad_file(paper_session, tmp_path, capsys, no_figures):
    out = tmp_path / "none"
    assert main(["report", str(paper_session), "--no-model", "--claims", "none",
                 "--out", str(out)]) == 0  # fmt: skip
    assert (out / "claims.csv").read_text().count("\n") == 1  # the header alone
    assert 'id="claims"' not in (out / "index.html").read_text(encoding="utf-8")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nvalue_claims:\n  - {id: x, model: 3, quantity: speed_m_s, "
                   "paper: 1, met_if: {at_most: 2}}\n")  # fmt: skip
    capsys.readouterr()
    assert main(["report", str(paper_session), "--no-model", "--claims", str(bad),
                 "--out", str(tmp_path / "bad")]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "model 1 or 2" in err and err.count("\n") == 1, err
