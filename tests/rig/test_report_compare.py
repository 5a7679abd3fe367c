"""The report's comparisons: each condition against the model reads differs, equivalent or
inconclusive (with its power), never "agree"; the pairs and trends of a protocol's
``compare:`` and, by default, Model 2 against Model 1 appear with their numbers, in
comparisons.csv and on both pages.

The model's predictions are fixed here (``rig.report.build.predictions`` replaced), so that
each condition's model rate is known and no Monte Carlo runs."""

from __future__ import annotations

import csv
import math
from html.parser import HTMLParser
from pathlib import Path

import pytest
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.proportion import confint_proportions_2indep

import rig.report.build as rb
from rig.predict import Prediction
from rig.protocol import load_protocol, parse_protocol
from rig.report import COMPARISON_COLUMNS, ReportOptions, make_report
from rig.report.fmt import display_csv
from rig.stats import power_at_margin, tost_equivalence, wilson_interval
from tests.rig.report_fixtures import MIXED, ROOT, TrialSpec, make_session

PAPER = ROOT / "protocols" / "paper_model1_vs_model2.yaml"
N_MODEL = 2000


def fixed_model(rates: dict[int, float], n: int = N_MODEL):
    """A ``predictions`` replacement: condition index -> the model's success rate."""

    def predictions(protocol, n_trials, *args, **kwargs):
        out = {}
        for c in protocol.conditions:
            k = round(rates[c.index] * n)
            lo, hi = wilson_interval(k, n)
            out[c.index] = Prediction(
                p_success=k / n, ci_low=lo, ci_high=hi, n_trials=n, successes=k,
                failures={"fall_forward": n - k}, min_steps=protocol.success.min_steps,
                seed=0, steps_reached=(protocol.success.min_steps,) * k + (1,) * (n - k),
                walks=True, no_gait_reason="", speed_m_s=0.9, stride_m=0.3, period_s=0.4,
                energy_per_step_j=0.9, specific_resistance=0.015, max_abs_eigenvalue=0.78,
                stable=True,
            )  # fmt: skip
        return out

    return predictions


def quick(outcome: str) -> TrialSpec:
    """A trial without state samples (fast to write; the comparisons need outcomes only)."""
    full = {"s": "success", "f": "fall", "a": "abort"}.get(outcome, outcome)
    return TrialSpec(outcome=full, states=False)


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


class Tables(HTMLParser):
    """Every table of a page by id: rows of cell texts (header row first)."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self._id, self._row, self._cell = None, None, None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self._id = dict(attrs).get("id")
            self.tables[self._id] = []
        elif tag == "tr" and self._id:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = ""

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[self._id].append(self._row)
            self._row = None
        elif tag == "table":
            self._id = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data


def page_tables(html: str) -> dict[str, list[dict[str, str]]]:
    p = Tables()
    p.feed(html)
    out = {}
    for tid, rows in p.tables.items():
        head = rows[0]
        out[tid] = [dict(zip(head, r, strict=True)) for r in rows[1:]]
    return out


def run(tmp_path, monkeypatch, protocol, outcomes, rates, **options):
    monkeypatch.setattr(rb, "predictions", fixed_model(rates))
    session = make_session(tmp_path / "s", outcomes, protocol=protocol)
    return make_report(session, ReportOptions(model_trials=N_MODEL, show_progress=False,
                                              cache_dir=tmp_path / "cache", **options))  # fmt: skip


def test_zero_of_four_against_060_is_inconclusive_not_agreement(tmp_path, monkeypatch):
    """The issue's case: 0/4 against the model's 0.60 (Fisher p = 0.026) is not rejected
    after Holm over four conditions, and once read "agree"; now it reads inconclusive, with
    the low power the four trials had."""
    protocol = parse_protocol(MIXED.replace("repetitions: 2", "repetitions: 4"), "mixed.yaml")
    outcomes = {1: ["f"] * 4, 2: ["s", "f", "s", "f"], 3: ["s", "s", "f", "s"], 4: ["f"] * 4}
    outcomes = {i: [quick(o) for o in v] for i, v in outcomes.items()}
    files = run(tmp_path, monkeypatch, protocol, outcomes, {1: 0.6, 2: 0.5, 3: 0.6, 4: 0.01})
    rows = read_csv(files.conditions_csv)
    r1 = rows[0]
    assert float(r1["p_value"]) == pytest.approx(
        sps.fisher_exact([[0, 4], [1200, 800]]).pvalue, rel=1e-12
    )
    assert float(r1["p_value"]) < 0.05 < float(r1["p_holm"])
    assert r1["agree"] == "True"  # the old column, kept: "not rejected"
    assert r1["verdict"] == "inconclusive"
    assert float(r1["power"]) == pytest.approx(power_at_margin(4, 2000, 0.6, 0.15), rel=1e-12)
    assert float(r1["power"]) < 0.2
    assert float(r1["difference"]) == pytest.approx(-0.6)
    lo, hi = confint_proportions_2indep(0, 4, 1200, 2000, method="newcomb")
    assert float(r1["diff_ci_low"]) == pytest.approx(lo, abs=1e-12)
    assert float(r1["diff_ci_high"]) == pytest.approx(hi, abs=1e-12)
    assert float(r1["tost_p"]) == pytest.approx(tost_equivalence(0, 4, 1200, 2000, 0.15).p_value)
    assert float(r1["equivalence_margin"]) == 0.15
    html = files.index_html.read_text(encoding="utf-8")
    tables = page_tables(html)
    assert "agree" not in tables["conditions"][0]
    assert tables["conditions"][0]["verdict"] == "inconclusive"
    shown = tables["vs_model"][0]
    assert shown["verdict"] == "inconclusive"
    assert shown["power at ±0.15"] == display_csv("power", r1["power"])
    assert shown["rig − model"] == "-0.600"
    assert "±0.15" in html and "not rejecting is not agreeing" in html
    md = files.report_md.read_text(encoding="utf-8")
    assert "Rig against model: difference, equivalence, power" in md and "| agree |" not in md


def test_many_trials_at_the_model_rate_read_equivalent(tmp_path, monkeypatch):
    """36/60 against 0.60 within the protocol's margin 0.2: TOST rejects (equivalent); 0/60
    against 0.9 differs; the margin comes from report: in the protocol."""
    text = (
        MIXED.replace("repetitions: 2", "repetitions: 60") + "report: {equivalence_margin: 0.2}\n"
    )
    protocol = parse_protocol(
        text.replace("model: {trials: 20}", "model: {trials: 2000}"), "m.yaml"
    )
    outcomes = {1: ["s"] * 36 + ["f"] * 24, 2: ["f"] * 60, 3: [], 4: []}
    outcomes = {i: [quick(o) for o in v] for i, v in outcomes.items() if v}
    files = run(tmp_path, monkeypatch, protocol, outcomes, {1: 0.6, 2: 0.9, 3: 0.5, 4: 0.0})
    rows = read_csv(files.conditions_csv)
    assert rows[0]["verdict"] == "equivalent within ±0.2"
    assert float(rows[0]["tost_p_holm"]) < 0.05
    assert float(rows[0]["equivalence_margin"]) == 0.2
    assert rows[1]["verdict"] == "differs"
    assert rows[2]["verdict"] == "" and rows[3]["verdict"] == ""  # no trials: no verdict
    assert float(rows[0]["power"]) == pytest.approx(power_at_margin(60, 2000, 0.6, 0.2))
    assert float(rows[0]["power"]) > 0.8


def test_protocol_compare_pairs_and_trends_appear_with_their_numbers(tmp_path, monkeypatch):
    text = MIXED.replace("repetitions: 2", "repetitions: 6") + (
        "compare:\n"
        "  pairs: [{a: 1, b: 3, alternative: greater}]\n"
        "  trends: [{vary: l_6, reference: lowest}]\n"
    )
    protocol = parse_protocol(text, "mixed.yaml")
    outcomes = {1: list("ssssfs"), 2: list("fffsff"), 3: list("sfffff"), 4: list("ffffff")}
    outcomes = {i: [quick(o) for o in v] for i, v in outcomes.items()}
    files = run(tmp_path, monkeypatch, protocol, outcomes, {1: 0.6, 2: 0.5, 3: 0.6, 4: 0.0})
    assert files.comparisons_csv.name == "comparisons.csv"
    rows = read_csv(files.comparisons_csv)
    with files.comparisons_csv.open() as f:
        assert tuple(next(csv.reader(f))) == COMPARISON_COLUMNS
    # the pair (one-sided, Boschloo's) and the trend within m_c = 0.1 (l_6 0.17 against 0.10)
    assert [(r["a"], r["b"], r["alternative"]) for r in rows] == [
        ("1", "3", "greater"),
        ("1", "2", "two-sided"),
    ]
    pair, trend = rows
    assert (pair["successes_a"], pair["trials_a"], pair["successes_b"]) == ("5", "6", "1")
    assert pair["test"] == "boschloo"
    assert float(pair["p_value"]) == pytest.approx(
        sps.boschloo_exact([[5, 1], [1, 5]], alternative="greater").pvalue, rel=1e-9
    )
    assert trend["test"] == "fisher" and trend["source"] == "each l_6 against the lowest (0.1)"
    assert float(trend["p_value"]) == pytest.approx(
        sps.fisher_exact([[5, 1], [1, 5]]).pvalue, rel=1e-12
    )
    lo, hi = confint_proportions_2indep(5, 6, 1, 6, method="newcomb")
    assert float(trend["diff_ci_low"]) == pytest.approx(lo, abs=1e-12)
    assert float(trend["diff_ci_high"]) == pytest.approx(hi, abs=1e-12)
    odds = sps.contingency.odds_ratio([[5, 1], [1, 5]], kind="conditional")
    assert float(trend["odds_ratio"]) == pytest.approx(odds.statistic, rel=1e-9)
    # Holm over the two comparisons
    _, holm_p, _, _ = multipletests([float(r["p_value"]) for r in rows], method="holm")
    assert [float(r["p_holm"]) for r in rows] == pytest.approx(list(holm_p), rel=1e-12)
    shown = page_tables(files.index_html.read_text(encoding="utf-8"))["comparisons"]
    assert [r["hypothesis"] for r in shown] == ["a > b", "a ≠ b"]
    assert shown[1]["p"] == display_csv("p_value", trend["p_value"])
    assert shown[1]["a − b"] == display_csv("difference", trend["difference"]) == "0.667"
    assert "Conditions compared" in files.report_md.read_text(encoding="utf-8")


def paper_without_compare():
    text = PAPER.read_text(encoding="utf-8")
    return parse_protocol(text[: text.index("\ncompare:")], "paper.yaml")


def test_model2_against_model1_by_default(tmp_path, monkeypatch):
    """A protocol that names no comparison: Model 2 against Model 1 is made anyway,
    two-sided (Fisher's)."""
    protocol = paper_without_compare()
    assert protocol.compare is None
    outcomes = {1: ["f"] * 5, 2: ["s", "s", "s", "f", "s"]}
    outcomes = {i: [quick(o) for o in v] for i, v in outcomes.items()}
    files = run(tmp_path, monkeypatch, protocol, outcomes, {1: 0.0, 2: 0.6})
    (row,) = read_csv(files.comparisons_csv)
    assert (row["a"], row["b"], row["source"]) == ("2", "1", "Model 2 against Model 1 (default)")
    assert row["label_a"].startswith("Model 2") and row["label_b"].startswith("Model 1")
    assert float(row["difference"]) == pytest.approx(0.8)
    assert row["alternative"] == "two-sided" and row["test"] == "fisher"
    assert float(row["p_value"]) == pytest.approx(sps.fisher_exact([[4, 1], [0, 5]]).pvalue)
    assert math.isinf(float(row["odds_ratio"])) and float(row["or_ci_low"]) > 1
    shown = page_tables(files.index_html.read_text(encoding="utf-8"))["comparisons"]
    assert shown[0]["odds ratio"] == "∞"


def test_the_paper_protocol_tests_its_one_sided_hypothesis(tmp_path, monkeypatch):
    """protocols/paper_model1_vs_model2.yaml declares Model 2 > Model 1: Boschloo's
    one-sided test, whose p is below Fisher's one-sided."""
    protocol = load_protocol(PAPER)
    outcomes = {1: ["f"] * 4 + ["s"], 2: ["s", "s", "s", "f", "s"]}
    outcomes = {i: [quick(o) for o in v] for i, v in outcomes.items()}
    files = run(tmp_path, monkeypatch, protocol, outcomes, {1: 0.0, 2: 0.6})
    (row,) = read_csv(files.comparisons_csv)
    assert (row["a"], row["b"], row["alternative"], row["test"]) == ("2", "1", "greater",
                                                                     "boschloo")  # fmt: skip
    p = float(row["p_value"])
    assert p == pytest.approx(
        sps.boschloo_exact([[4, 1], [1, 4]], alternative="greater").pvalue, rel=1e-9
    )
    assert p < sps.fisher_exact([[4, 1], [1, 4]], alternative="greater").pvalue


def test_no_comparison_without_the_paper_pair(tmp_path, monkeypatch):
    """MIXED holds Model 2 (condition 3) and Model 1 (4, m_c = 0); without Model 1 nothing
    is compared."""
    protocol = parse_protocol(MIXED.replace("    - {m_c: 0.0}\n", ""), "mixed.yaml")
    assert len(protocol.conditions) == 3
    outcomes = {1: [quick("s"), quick("f")], 2: [quick("f")]}
    files = run(tmp_path, monkeypatch, protocol, outcomes, {1: 0.5, 2: 0.5, 3: 0.5})
    assert read_csv(files.comparisons_csv) == []
    assert 'id="comparisons"' not in files.index_html.read_text(encoding="utf-8")
