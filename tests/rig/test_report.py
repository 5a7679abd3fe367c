"""``rig report`` on synthetic sessions: outputs, statistics against independent
computations, edge cases, determinism, the prediction cache and the energy per step."""

from __future__ import annotations

import csv
import io
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.figure
import matplotlib.text
import numpy as np
import pytest
from scipy import stats as sps

import rig.predict as rp
import rig.report.model as rm
from rig.cli import main
from rig.protocol import load_protocol
from rig.records import StateSample, Step, TrialInfo, TrialLog
from rig.report import CONDITION_COLUMNS, ReportError, ReportOptions, make_report
from rig.report.descriptors import describe, step_work
from rig.report.fmt import DASH, display, display_csv
from rig.report.model import predictions, requests
from rig.report.plots import varies_l6
from rig.session import COLUMNS, load_session
from tests.rig.report_fixtures import (
    ROOT,
    TrialSpec,
    linear,
    make_session,
    mixed_protocol,
    periods,
)

N_MODEL = 20
EXACT_COLUMNS = [
    "condition",
    "m_c_kg",
    "l_6_m",
    "theta_c_rad",
    "trials",
    "successes",
    "success_rate",
    "ci_low",
    "ci_high",
    "model_p",
    "model_ci_low",
    "model_ci_high",
    "p_value",
    "verdict",
    "mean_steps",
    "mean_speed_m_s",
    "mean_stride_m",
]
OUTCOMES = {1: ["s", "s", "f", "a", "s"], 2: ["f", "f", "s", "f"]}


def report(session: Path, cache: Path, *args: str) -> int:
    return main(
        ["report", str(session), "--model-trials", str(N_MODEL), "--cache-dir", str(cache), *args]
    )


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """A two-condition session and its report (shared: the model runs once)."""
    base = tmp_path_factory.mktemp("demo")
    session = make_session(base / "20261213-142501-demo", OUTCOMES)
    assert report(session, base / "cache") == 0
    return session, base / "cache"


def test_outputs_exist_with_exact_columns(demo, capsys):
    session, _ = demo
    out = session / "report"
    for name in (
        "index.html",
        "report.md",
        "conditions.csv",
        "trials.csv",
        "success_rate.png",
        "stride.png",
        "survival.png",
        "periods.png",
    ):
        assert (out / name).is_file(), name
    with (out / "conditions.csv").open() as f:
        header = next(csv.reader(f))
    assert header[: len(EXACT_COLUMNS)] == EXACT_COLUMNS
    assert tuple(header[: len(CONDITION_COLUMNS)]) == CONDITION_COLUMNS
    with (out / "trials.csv").open() as f:
        theader = next(csv.reader(f))
    assert tuple(theader[: len(COLUMNS)]) == COLUMNS
    for extra in ("mean_period_s", "period_std_s", "energy_per_step_j", "n_heel_strikes"):
        assert extra in theader
    assert len(read_csv(out / "trials.csv")) == sum(len(v) for v in OUTCOMES.values())


def test_html_is_self_contained(demo):
    html = (demo[0] / "report" / "index.html").read_text()
    srcs = re.findall(r'<img[^>]* src="([^"]*)"', html)
    figures = sorted((demo[0] / "report").glob("*.png"))
    assert len(srcs) == len(figures) == len(set(srcs)) >= 8  # every figure, each once
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "<script" not in html and "<link" not in html
    assert not re.search(r'(src|href)="(https?:)?//', html)
    assert 'id="conditions"' in html


def test_markdown_references_the_pngs(demo):
    out = demo[0] / "report"
    md = (out / "report.md").read_text()
    names = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    # the four figures of every report, and the steady gait's (the demo's synthetic trials
    # record no commands, so no return map)
    assert sorted(names) == [
        "energy_steps.png", "period_histogram.png", "periods.png", "phase_portrait.png",
        "speed_l6.png", "steady_box.png", "stride.png", "strobe.png", "success_rate.png",
        "survival.png",
    ]  # fmt: skip
    assert sorted(names) == sorted(p.name for p in out.glob("*.png"))
    assert all((out / n).is_file() for n in names)
    assert "| m_c [kg] |" in md


def test_cli_prints_the_index_path(tmp_path, capsys):
    session = make_session(tmp_path / "s", {1: ["s"], 2: ["f"]})
    assert report(session, tmp_path / "cache", "--out", str(tmp_path / "r")) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == str(tmp_path / "r" / "index.html")


def _holm_reject(p: list[float], alpha: float = 0.05) -> list[bool]:
    order = sorted(range(len(p)), key=lambda i: p[i])
    reject = [False] * len(p)
    for rank, i in enumerate(order):
        if p[i] > alpha / (len(p) - rank):
            break
        reject[i] = True
    return reject


def test_statistics_match_independent_computations(demo):
    session, _ = demo
    rows = read_csv(session / "report" / "conditions.csv")
    trials = load_session(session).trials
    pvals = []
    for row in rows:
        c = int(row["condition"])
        done = [t for t in trials if t.condition == c and t.outcome != "abort"]
        n, k = len(done), sum(t.outcome == "success" for t in done)
        assert (int(row["trials"]), int(row["successes"])) == (n, k)
        assert int(row["aborted"]) == sum(t.condition == c and t.outcome == "abort" for t in trials)
        assert float(row["success_rate"]) == pytest.approx(k / n)
        ci = sps.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert float(row["ci_low"]) == pytest.approx(ci.low, abs=1e-12)
        assert float(row["ci_high"]) == pytest.approx(ci.high, abs=1e-12)
        km, nm = int(row["model_successes"]), int(row["model_trials"])
        assert nm == N_MODEL
        assert float(row["model_p"]) == pytest.approx(km / nm)
        mci = sps.binomtest(km, nm).proportion_ci(method="wilson")
        assert float(row["model_ci_low"]) == pytest.approx(mci.low, abs=1e-12)
        assert float(row["model_ci_high"]) == pytest.approx(mci.high, abs=1e-12)
        p = sps.fisher_exact([[k, n - k], [km, nm - km]]).pvalue
        assert float(row["p_value"]) == pytest.approx(p, rel=1e-12)
        assert row["test"] == "fisher"
        pvals.append(p)
        assert float(row["mean_steps"]) == pytest.approx(np.mean([t.steps for t in done]))
        assert float(row["mean_speed_m_s"]) == pytest.approx(
            np.mean([t.mean_speed_m_s for t in done])
        )
        assert float(row["mean_stride_m"]) == pytest.approx(
            np.mean([t.mean_stride_m for t in done])
        )
    reject = _holm_reject(pvals)
    # "agree" is kept in the CSV ("not rejected"); the verdict says what the test showed
    assert [r["agree"] for r in rows] == [str(not x) for x in reject]
    assert [r["verdict"].startswith("differs") for r in rows] == list(reject)


def test_survival_censors_track_end_and_max_steps(demo):
    rows = read_csv(demo[0] / "report" / "conditions.csv")
    # condition 1: successes at max_steps (12 strikes, censored) x3, one fall after 3 strikes
    r1 = rows[0]
    assert float(r1["hazard"]) == pytest.approx(1 / (3 * 12 + 3 + 1))
    assert float(r1["mfpt_steps"]) == pytest.approx(40 - 1)
    # the launch (2 steps) apart: no launch fall in 4; then 1 fall in 3 x 10 + 2 steps after
    assert (r1["launch_falls"], r1["launch_trials"], r1["launch_fail_p"]) == ("0", "4", "0.0")
    ci = sps.binomtest(0, 4).proportion_ci(0.95, method="wilson")
    assert float(r1["launch_fail_ci_high"]) == pytest.approx(ci.high)
    assert (r1["walking_falls"], r1["walking_steps_at_risk"]) == ("1", "32")
    assert float(r1["step_hazard"]) == pytest.approx(1 / 32)
    exact = sps.binomtest(1, 32).proportion_ci(0.95, method="exact")
    assert float(r1["step_hazard_ci_low"]) == pytest.approx(exact.low)
    assert float(r1["step_hazard_ci_high"]) == pytest.approx(exact.high)
    assert float(r1["walking_mfpt_steps"]) == pytest.approx(31)


def _table_cells(html: str, id_: str) -> list[list[str]]:
    parser = _Tables()
    parser.feed(html)
    return parser.tables[id_]


def test_survival_table_shows_what_the_csv_holds(shuffled):
    """Page and file agree: every survival cell is the CSV's number as the page formats it."""
    from rig.report.tables import survival_table

    files = shuffled
    table = survival_table(files.report)
    rows = read_csv(files.conditions_csv)
    head, *body = _table_cells(files.index_html.read_text(encoding="utf-8"), "survival")
    assert head == [c.header for c in table.columns]
    assert len(body) == len(rows) == 4
    for cells, row in zip(body, rows, strict=True):
        for col, cell in zip(table.columns, cells, strict=True):
            if col.key == "launch_falls":
                assert cell == f"{row['launch_falls']} / {row['launch_trials']}"
            elif col.key == "walking_falls":
                assert cell == f"{row['walking_falls']} / {row['walking_steps_at_risk']}"
            elif col.key != "label":
                assert cell == display_csv(col.kind_of or col.key, row[col.key]), col.key


def test_logistic_trend_is_reported(demo):
    html = (demo[0] / "report" / "index.html").read_text()
    assert 'id="trend"' in html
    assert "success ~ 1 + l_6" in html and "pooled" in html


def test_no_trend_table_where_nothing_varies(tmp_path):
    """The paper's design: Model 1 without a counterweight, Model 2 at one arm: no slope
    can be fitted, so no trend table (it was three rows of single_value)."""
    from rig.protocol import parse_protocol
    from tests.rig.report_fixtures import MIXED

    text = MIXED.replace(
        """    - {m_c: 0.1, l_6: 0.17, theta_c: 1.18}
    - {m_c: 0.1, l_6: 0.10, theta_c: 1.18}
    - {m_c: 0.05, l_6: 0.17, theta_c: 1.18}
""",
        "    - {m_c: 0.05, l_6: 0.17, theta_c: 1.18}\n",
    )
    session = make_session(
        tmp_path / "s", {1: ["s", "f", "s"], 2: ["f", "s"]}, protocol=parse_protocol(text)
    )
    files = make_report(session, ReportOptions(model=False, show_progress=False))
    assert files.report.trend.pooled.status == "single_value"
    html = files.index_html.read_text(encoding="utf-8")
    assert 'id="trend"' not in html and 'id="survival"' in html
    assert "Success against counterweight length" not in files.report_md.read_text()


def test_survival_past_four_conditions_is_small_multiples(tmp_path, monkeypatch):
    """One panel per condition, shared axes, each titled with its condition."""
    from rig.protocol import parse_protocol
    from rig.report.build import build_report
    from rig.report.plots import plot_survival
    from tests.rig.report_fixtures import MIXED

    grid = "conditions:\n  grid: {m_c: [0.05, 0.1], l_6: [0.1, 0.14, 0.17]}\nrepetitions"
    text = re.sub(r"conditions:.*?repetitions", lambda _: grid, MIXED, flags=re.S)
    session = make_session(
        tmp_path / "s",
        {i: ["s", TrialSpec("fall", steps=0)] for i in range(1, 7)},
        protocol=parse_protocol(text),
    )
    report = build_report(session, ReportOptions(model=False, show_progress=False))
    seen = {}
    real = matplotlib.figure.Figure.savefig

    def spy(self, fname, *args, **kwargs):
        seen["axes"] = [a for a in self.axes if a.get_visible()]
        real(self, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    plot_survival(report, tmp_path / "survival.png")
    axes = seen["axes"]
    assert [a.get_title() for a in axes] == [c.shown_label for c in report.conditions]
    assert len({a.get_ylim() for a in axes}) == 1 and len({a.get_xlim() for a in axes}) == 1
    # at integer steps, no sideways dodge: the curve's corners sit on whole steps
    xs = np.concatenate([line.get_xdata() for a in axes for line in a.get_lines()
                         if line.get_linestyle() == "-" and len(line.get_xdata()) > 1])  # fmt: skip
    assert np.all(xs[np.isfinite(xs)] == np.round(xs[np.isfinite(xs)]))


def test_second_report_uses_the_cache_and_is_identical(tmp_path, counted):
    session = make_session(tmp_path / "s", {1: ["s", "f"], 2: ["f", "s", "s"]})
    cache = tmp_path / "cache"
    assert report(session, cache, "--out", str(tmp_path / "r1")) == 0
    # one Monte Carlo per condition, and one for the paper's claims: the demo's condition 1
    # is the paper's Model 2, whose "more than 8 steps" walks the launches to 9
    assert len(counted) == 3
    files = make_report(
        session,
        ReportOptions(out=tmp_path / "r2", model_trials=N_MODEL, cache_dir=cache),
    )
    assert len(counted) == 3  # nothing new
    assert all(c.prediction.from_cache for c in files.report.conditions)
    for name in ("conditions.csv", "trials.csv"):
        a = (tmp_path / "r1" / name).read_bytes()
        assert a == (tmp_path / "r2" / name).read_bytes(), name


def test_no_model(tmp_path, counted):
    session = make_session(tmp_path / "s", {1: ["s", "f"], 2: ["f"]})
    assert main(["report", str(session), "--no-model"]) == 0
    assert counted == []
    rows = read_csv(session / "report" / "conditions.csv")
    assert all(r["model_p"] == "nan" and r["agree"] == "" and r["verdict"] == "" for r in rows)
    assert all(math.isnan(float(r["p_value"])) for r in rows)


def test_condition_without_finished_trials(tmp_path):
    session = make_session(tmp_path / "s", {1: ["s", "f", "s"], 2: ["a"]})
    assert report(session, tmp_path / "cache") == 0
    rows = read_csv(session / "report" / "conditions.csv")
    r2 = rows[1]
    assert (r2["trials"], r2["successes"], r2["aborted"]) == ("0", "0", "1")
    for col in ("success_rate", "ci_low", "ci_high", "p_value", "mean_steps"):
        assert r2[col] == "nan"
        assert display_csv(col, r2[col]) == DASH
    assert r2["agree"] == "" and r2["verdict"] == ""
    html = (session / "report" / "index.html").read_text()
    assert f'data-col="success_rate" data-value="nan">{DASH}</td>' in html


def test_all_aborted(tmp_path):
    session = make_session(tmp_path / "s", {1: ["a"], 2: ["a", "a"]})
    assert report(session, tmp_path / "cache") == 0
    rows = read_csv(session / "report" / "conditions.csv")
    assert [r["trials"] for r in rows] == ["0", "0"]
    assert "every trial was aborted" in (session / "report" / "index.html").read_text()


def test_a_session_with_one_trial(tmp_path):
    session = make_session(tmp_path / "s", {1: ["s"]})
    assert report(session, tmp_path / "cache") == 0
    rows = read_csv(session / "report" / "conditions.csv")
    assert (rows[0]["trials"], rows[0]["successes"]) == ("1", "1")
    assert rows[0]["steps_std"] == "nan"
    assert rows[1]["trials"] == "0"
    assert (session / "report" / "periods.png").is_file()


def test_missing_and_unfinished_mcaps_are_skipped_with_a_warning(tmp_path, capsys):
    session = make_session(
        tmp_path / "s",
        {1: [TrialSpec(mcap="missing"), "s"], 2: [TrialSpec("fall", mcap="unfinished"), "f"]},
    )
    assert report(session, tmp_path / "cache") == 0
    err = capsys.readouterr().err
    assert "trial 1: trials/0001.mcap is missing" in err
    assert "trial 3: trials/0003.mcap is unfinished" in err
    out = session / "report"
    for page in ("index.html", "report.md"):
        text = (out / page).read_text()
        assert "0001.mcap is missing" in text and "0003.mcap is unfinished" in text
    trials = read_csv(out / "trials.csv")
    assert [t["mcap_data"] for t in trials] == ["missing", "ok", "unfinished", "ok"]
    assert trials[0]["n_steps_logged"] == "0" and trials[0]["mean_period_s"] == "nan"
    rows = read_csv(out / "conditions.csv")
    assert [r["trials"] for r in rows] == ["2", "2"]  # the rows still count
    assert [r["n_periods"] for r in rows] == ["12", "3"]  # their steps do not


def test_empty_session_is_a_one_line_error(tmp_path, capsys):
    session = make_session(tmp_path / "x")
    assert main(["report", str(session), "--no-model"]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"rig report: error: {session}: no finished trials yet: run `rig run` first"


def test_missing_session_dir_is_a_one_line_error(tmp_path, capsys):
    nope = tmp_path / "nope"
    assert main(["report", str(nope)]) == 2  # bad input
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.endswith(
        f"{nope}: no such session directory: give the directory rig run printed (logs/<session>)"
    )


def test_a_directory_without_session_yaml_is_bad_input(tmp_path, capsys):
    (tmp_path / "logs").mkdir()
    assert main(["report", str(tmp_path / "logs")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "logs: not a session directory (no session.yaml): give the directory" in err


def test_bad_input_errors_carry_status_2(tmp_path):
    with pytest.raises(ReportError) as e:
        make_report(tmp_path / "nope")
    assert e.value.status == e.value.exit_status == 2
    assert "no such session directory" in str(e.value)
    with pytest.raises(ReportError) as e:
        make_report(tmp_path)
    assert e.value.status == e.value.exit_status == 2
    assert "not a session directory" in str(e.value)
    with pytest.raises(ReportError) as e:
        make_report(make_session(tmp_path / "x"), ReportOptions(model=False))
    assert e.value.status == e.value.exit_status == 1  # a session, but nothing to report yet


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_model_progress_is_plain_lines_when_not_a_terminal(tmp_path, monkeypatch):
    protocol = load_protocol(ROOT / "protocols" / "demo.yaml")
    stream = io.StringIO()
    preds = predictions(protocol, 5, tmp_path / "cache", show_progress=True, stream=stream)
    lines = stream.getvalue().splitlines()
    labels = [c.label for c in protocol.conditions]
    assert lines[:-1] == [
        f"model: condition {i}/2 ({lab}): 5 launches ..." for i, lab in enumerate(labels, start=1)
    ]
    assert re.fullmatch(r"model: done in \d+\.\d s", lines[-1])
    # the same predictions as predict_many's in one call (same seed per condition)
    together = rp.predict_many(
        requests(protocol), 5, protocol.seed, cache_dir=tmp_path / "cache", show_progress=False
    )
    assert [p.steps_reached for p in preds.values()] == [p.steps_reached for p in together]
    # on a terminal: the rich bar (predict_many's), no plain lines
    seen = []
    monkeypatch.setattr(
        rm, "predict_many", lambda reqs, **kw: seen.append(kw["show_progress"]) or [None] * 2
    )
    tty = _Tty()
    predictions(protocol, 5, tmp_path / "cache", show_progress=True, stream=tty)
    assert seen == [True] and tty.getvalue() == ""


def test_unknown_trial_is_a_one_line_error(tmp_path, capsys):
    session = make_session(tmp_path / "s", {1: ["s"], 2: ["f"]})
    assert main(["report", str(session), "--no-model", "--trial", "99"]) == 1
    assert "--trial 99: no such trial" in capsys.readouterr().err


def test_chosen_trial(tmp_path):
    session = make_session(tmp_path / "s", {1: ["f", TrialSpec(steps=10), "s"], 2: ["f"]})
    files = make_report(session, ReportOptions(model=False))
    assert files.report.chosen.row.trial == 3  # the longest success (12 > 10 steps)
    files = make_report(session, ReportOptions(model=False, trial=1))
    assert files.report.chosen.row.trial == 1
    assert "Trial 1: heel-strike periods" in files.index_html.read_text()


def test_jeffreys(tmp_path):
    session = make_session(tmp_path / "s", {1: ["s", "f", "f"], 2: ["s"]})
    assert main(["report", str(session), "--no-model", "--jeffreys"]) == 0
    rows = read_csv(session / "report" / "conditions.csv")
    r = rows[0]
    assert r["ci_method"] == "jeffreys"
    assert float(r["ci_low"]) == pytest.approx(sps.beta.ppf(0.025, 1.5, 2.5))
    assert float(r["ci_high"]) == pytest.approx(sps.beta.ppf(0.975, 1.5, 2.5))
    assert float(rows[1]["ci_high"]) == 1.0  # k = n: Brown-Cai-DasGupta boundary rule


def test_boschloo(tmp_path):
    session = make_session(tmp_path / "s", {1: ["s", "f", "f"], 2: ["f", "s"]})
    assert report(session, tmp_path / "cache", "--test", "boschloo") == 0
    for r in read_csv(session / "report" / "conditions.csv"):
        n, k = int(r["trials"]), int(r["successes"])
        km, nm = int(r["model_successes"]), int(r["model_trials"])
        table = [[k, km], [n - k, nm - km]]  # scipy: each sample a column
        expected = 1.0 if k + km in (0, n + nm) else sps.boschloo_exact(table).pvalue
        assert float(r["p_value"]) == pytest.approx(expected)
        assert r["test"] == "boschloo"


def test_session_without_l6_variation_plots_per_label(tmp_path):
    protocol = load_protocol(ROOT / "protocols" / "paper_model1_vs_model2.yaml")
    session = make_session(tmp_path / "s", {1: ["f", "f"], 2: ["s", "f"]}, protocol=protocol)
    files = make_report(session, ReportOptions(model=False))
    assert not varies_l6(files.report.conditions)
    assert (files.out / "success_rate.png").stat().st_size > 1000
    assert [r["label"] for r in read_csv(files.conditions_csv)] == [
        c.label for c in protocol.conditions
    ]


# --- energy per step ----------------------------------------------------------------------


def test_energy_per_step_from_constant_force(tmp_path):
    force, rate = 10.0, 0.02  # N, m/s: every step's net work is force * rate * period
    session = make_session(
        tmp_path / "s",
        {1: [TrialSpec(motion=linear(force, rate))], 2: [TrialSpec(motion=linear(-force, rate))]},
    )
    files = make_report(session, ReportOptions(model=False))
    t1, t2 = read_csv(files.trials_csv)
    expected = force * rate * np.mean(periods(1, 12))
    assert float(t1["energy_per_step_j"]) == pytest.approx(expected, rel=1e-9)
    assert float(t1["abs_work_per_step_j"]) == pytest.approx(expected, rel=1e-9)
    assert int(t1["n_energy_steps"]) == 12
    e2 = force * rate * np.mean(periods(2, 12))
    assert float(t2["energy_per_step_j"]) == pytest.approx(-e2, rel=1e-9)  # net: negative
    assert float(t2["abs_work_per_step_j"]) == pytest.approx(e2, rel=1e-9)
    c1 = read_csv(files.conditions_csv)[0]
    assert float(c1["energy_per_step_j"]) == pytest.approx(expected, rel=1e-9)


def test_step_work_of_each_step(tmp_path):
    session = make_session(tmp_path / "s", {1: [TrialSpec(motion=linear(4.0, 0.05), steps=5)]})
    s = load_session(session)
    log = s.read(s.trials[0])
    net, absolute = step_work(log)
    np.testing.assert_allclose(net, 4.0 * 0.05 * np.array(periods(1, 5)), rtol=1e-9)
    np.testing.assert_allclose(absolute, net, rtol=1e-9)
    d = describe(log)
    assert d.n_steps_logged == d.n_heel_strikes == 5
    assert d.mean_period_s == pytest.approx(np.mean(periods(1, 5)))


def test_no_state_data_gives_nan_energy(tmp_path):
    session = make_session(tmp_path / "s", {1: [TrialSpec(states=False), "f"]})
    files = make_report(session, ReportOptions(model=False))
    t = read_csv(files.trials_csv)
    assert t[0]["energy_per_step_j"] == "nan" and t[0]["n_energy_steps"] == "0"
    assert t[0]["mean_period_s"] != "nan"  # the steps are still there
    c = read_csv(files.conditions_csv)[0]
    assert c["energy_per_step_j"] == t[1]["energy_per_step_j"]  # the one trial that measured
    assert (files.out / "periods.png").is_file()  # a trial without states still plots


def _noisy_log(noise_m: float, seed: int = 7) -> tuple[TrialLog, float]:
    """Ten 0.5 s steps sampled at 1 kHz and the exact net (= absolute) work per step.

    Leg 1 pumps, l1 = l0 + a sin(w t), against u1 = U cos(w t) + c v1, where v1 is the
    backward difference of the MEASURED l1 (a controller's damping on the noisy sensor, so
    the force noise correlates with the length noise as on the robot). Leg 2 holds its length
    against a constant 100 N (no work, but every length-noise wiggle counts in |u dl|).
    Per step: W = (U + c a w) a w T / 2, and the power is never negative."""
    hz, period, n_steps, a, big_u, c = 1000.0, 0.5, 10, 0.02, 20.0, 20.0
    w = 2 * np.pi / period
    t = np.arange(int(round((n_steps * period + 0.2) * hz)) + 1) / hz
    rng = np.random.default_rng(seed)
    l1 = 0.30 + a * np.sin(w * t) + rng.normal(0.0, noise_m, t.size)
    l2 = 0.42 + rng.normal(0.0, noise_m, t.size)
    v1 = np.concatenate([[a * w], np.diff(l1) * hz])
    u1 = big_u * np.cos(w * t) + c * v1
    states = [
        StateSample(ti, ti, x1, x2, 0.0, f1, 100.0, 0.0, 0.0, 0.0, 0.0, 1)
        for ti, x1, x2, f1 in zip(t, l1, l2, u1, strict=True)
    ]
    steps = [Step(k, 1 + k % 2, 0.1 + (k + 1) * period, period, 0.3) for k in range(n_steps)]
    info = TrialInfo(1, 1, "c1", {}, 0.05, 0.17, 1.18, 1, 1)
    exact = (big_u + c * a * w) * a * w * period / 2
    return TrialLog(info=info, states=states, steps=steps), exact


def test_energy_per_step_is_robust_to_length_noise():
    clean, exact = _noisy_log(0.0)
    noisy, _ = _noisy_log(0.2e-3)  # the virtual robot's length noise
    d0, d1 = describe(clean), describe(noisy)
    assert d0.n_energy_steps == d1.n_energy_steps == 10
    assert d1.energy_per_step_j == pytest.approx(d0.energy_per_step_j, rel=0.05)
    assert d0.energy_per_step_j == pytest.approx(exact, rel=0.05)
    assert d1.energy_per_step_j == pytest.approx(exact, rel=0.05)
    # absolute work: leg 2's 100 N hold still rectifies some residual noise (+7.6 % here;
    # the raw sum gives 8.6 times the exact value)
    assert d0.abs_work_per_step_j == pytest.approx(exact, rel=0.05)
    assert d1.abs_work_per_step_j == pytest.approx(exact, rel=0.10)
    # the test can fail: the raw trapezoidal sum on the noisy samples is far off
    t = np.array([s.t_trial_s for s in noisy.states])
    u = np.array([[s.u1_n, s.u2_n] for s in noisy.states])
    ell = np.array([[s.l1_m, s.l2_m] for s in noisy.states])
    du = 0.5 * (u[1:] + u[:-1]) * np.diff(ell, axis=0)
    covered = (t[1:] > 0.1) & (t[1:] <= 0.1 + 10 * 0.5)
    raw_abs = np.abs(du[covered]).sum() / 10
    assert raw_abs > 2 * exact


# --- what the pages show ------------------------------------------------------------------


class _Text(HTMLParser):
    """The text a reader sees on a page: text content outside <style> and <script>, and the
    alt and title attributes (shown when an image fails, on hover)."""

    def __init__(self) -> None:
        super().__init__()
        self.parts: list[str] = []
        self._hidden = 0

    def handle_starttag(self, tag, attrs):
        if tag in ("style", "script"):
            self._hidden += 1
        self.parts += [v for k, v in attrs if k in ("alt", "title") and v]

    def handle_endtag(self, tag):
        if tag in ("style", "script"):
            self._hidden -= 1

    def handle_data(self, data):
        if not self._hidden:
            self.parts.append(data)


def shown_text(html: str) -> str:
    parser = _Text()
    parser.feed(html)
    return "\n".join(parser.parts)


#: Python's spellings of a missing or infinite number, as whole words ("nominal", "info" and
#: "none of" do not match; "None" only capitalised, as Python prints it).
PYTHON_VALUE = re.compile(r"\bNone\b|\b(?:nan|inf|infinity)\b", re.IGNORECASE)


def python_values(text: str) -> list[str]:
    """Every None/nan/inf token in ``text``, with some context."""
    found = []
    for m in PYTHON_VALUE.finditer(text):
        if m.group().lower() == "none" and m.group() != "None":
            continue  # the English word
        found.append(text[max(0, m.start() - 40) : m.end() + 20].replace("\n", " "))
    return found


def test_python_values_are_found_as_words_only():
    assert python_values("rate nan, max_steps None, MFPT inf, -inf, NaN") != []
    assert len(python_values("nan None inf -inf NaN Infinity")) == 6
    assert python_values("nominal launch; info; none of them; financial; Nonesuch; ∞; –") == []


@pytest.mark.parametrize(
    "column", ["label", "trials", "agree", "verdict", "p_value", "power", "mean_speed_m_s"]
)
def test_display_writes_no_python_value(column):
    for missing in (None, "", math.nan, np.float64("nan")):
        assert display(column, missing) == DASH, (column, missing)
    if column not in ("label", "agree", "verdict"):
        assert display(column, math.inf) == "∞" and display(column, -math.inf) == "-∞"


def test_steps_show_three_significant_digits_above_100():
    """A walking MFPT's interval end of 6595.6 steps is not known to 0.1 step."""
    shown = [display("walking_mfpt_ci_high", v) for v in (8.25, 56.5, 191.3, 6595.6, 12345.0)]
    assert shown == ["8.2", "56.5", "191", "6.60e+03", "1.23e+04"]
    assert display("mfpt_steps", -7543.6) == "-7.54e+03"


@pytest.fixture
def figure_texts(monkeypatch):
    """PNG file name -> every visible text drawn in it (titles, labels, ticks, legend)."""
    texts: dict[str, list[str]] = {}
    real = matplotlib.figure.Figure.savefig

    def spy(self, fname, *args, **kwargs):
        real(self, fname, *args, **kwargs)  # draws: tick labels are final
        texts[Path(fname).name] = [
            t.get_text()
            for t in self.findobj(matplotlib.text.Text)
            if t.get_visible() and t.get_text()
        ]

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    return texts


#: Every case that leaves a number missing: condition 1 has a fall before any step (no
#: speed, stride or period) and a trial whose MCAP is gone; condition 2 only aborts (no
#: finished trial: no rate, no test); condition 3 has no trial at all; condition 4 has no
#: counterweight, one finished trial (no sd) and no state data (no energy).
MISSING = {
    1: [TrialSpec("fall", steps=0), TrialSpec(mcap="missing"), "s"],
    2: ["a", "a"],
    4: [TrialSpec(states=False)],
}


@pytest.mark.parametrize("model", [False, True], ids=["no-model", "model"])
def test_pages_show_no_python_none_nan_or_inf(tmp_path, model, figure_texts):
    session = make_session(
        tmp_path / "s",
        MISSING,
        protocol=mixed_protocol(max_steps=None),
        meta={"backend": None, "software_version": None, "created": None},
    )
    files = make_report(
        session,
        ReportOptions(
            model=model, model_trials=N_MODEL, cache_dir=tmp_path / "cache", show_progress=False
        ),
    )
    rows = read_csv(files.conditions_csv)
    # the cases are there: the CSV holds the missing numbers the pages must not spell out
    assert rows[1]["trials"] == "0" and rows[1]["success_rate"] == "nan"
    assert rows[2]["trials"] == "0" and rows[2]["aborted"] == "0"
    assert rows[1]["max_steps_reached"] == ""  # nothing walked, not 0 steps
    assert all(r["p_value"] == "nan" for r in rows[1:3])
    assert rows[3]["energy_per_step_j"] == "nan" and rows[3]["steps_std"] == "nan"
    assert read_csv(files.trials_csv)[0]["mean_speed_m_s"] == "nan"
    if model:
        assert rows[0]["p_value"] != "nan" and rows[1]["model_p"] != "nan"
    html = shown_text(files.index_html.read_text(encoding="utf-8"))
    md = files.report_md.read_text(encoding="utf-8")
    for name, text in (("index.html", html), ("report.md", md)):
        assert python_values(text) == [], name
        # a protocol without max_steps walks to the cap (protocols/README.md), shown as such
        assert "max_steps 1000)" in text, name
        assert DASH in text
    assert "backend\nnot recorded" in html and "- **backend**: not recorded" in md
    assert sorted(figure_texts) == sorted(f.name for f in files.figures)
    for name, texts in figure_texts.items():
        assert python_values("\n".join(texts)) == [], name


class _Tables(HTMLParser):
    """Table id -> its header and body rows, as the cells' text."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self._rows: list[list[str]] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self._rows = self.tables.setdefault(dict(attrs).get("id", ""), [])
        elif tag == "tr" and self._rows is not None:
            self._rows.append([])
        elif tag in ("td", "th") and self._rows is not None:
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "table":
            self._rows = None
        elif tag in ("td", "th") and self._rows is not None and self._cell is not None:
            self._rows[-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def html_tables(html: str) -> dict[str, list[dict[str, str]]]:
    """Table id -> its rows as {header: shown text}."""
    parser = _Tables()
    parser.feed(html)
    out = {}
    for id_, (head, *body) in parser.tables.items():
        out[id_] = [dict(zip(head, row, strict=True)) for row in body]
    return out


def md_tables(md: str) -> dict[str, list[dict[str, str]]]:
    """Section title -> the rows of the table under it as {header: text}."""
    out: dict[str, list[dict[str, str]]] = {}
    title, lines = "", md.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("## "):
            title = line[3:]
        elif line.startswith("| ") and not lines[i - 1].startswith("|"):
            head = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            rows = []
            for row in lines[i + 2 :]:
                if not row.startswith("|"):
                    break
                cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]
                rows.append(dict(zip(head, cells, strict=True)))
            out[title] = rows
    return out


#: Randomized blocks: each block runs every condition once, in a shuffled order.
BLOCKS = [3, 1, 4, 2, 2, 4, 1, 3]


@pytest.fixture(scope="module")
def shuffled(tmp_path_factory):
    """The mixed protocol's four conditions, run in randomized blocks, and its report."""
    base = tmp_path_factory.mktemp("shuffled")
    session = make_session(
        base / "s",
        {1: ["s", "f"], 2: ["f", "s"], 3: ["s", "s"], 4: ["f", "f"]},
        protocol=mixed_protocol(),
        order=BLOCKS,
    )
    options = ReportOptions(model_trials=N_MODEL, cache_dir=base / "cache", show_progress=False)
    return make_report(session, options)


def test_conditions_are_listed_in_condition_order(shuffled, monkeypatch):
    files = shuffled
    trials = read_csv(files.trials_csv)
    assert [int(t["condition"]) for t in trials] == BLOCKS  # they ran shuffled
    assert [int(t["trial"]) for t in trials] == list(range(1, 9))  # trials.csv: as they ran
    labels = [c.label for c in files.report.conditions]
    assert sorted(labels) != labels  # neither label order ...
    masses = [c.m_c_kg for c in files.report.conditions]
    assert sorted(masses) != masses  # ... nor mass order is condition order
    assert [int(r["condition"]) for r in read_csv(files.conditions_csv)] == [1, 2, 3, 4]
    html = html_tables(files.index_html.read_text(encoding="utf-8"))
    md = md_tables(files.report_md.read_text(encoding="utf-8"))
    for id_, title in (
        ("conditions", "Success per condition"),
        ("outcomes", "Outcomes"),
        ("gait", "Gait: rig and model"),
        ("survival", "Step survival"),
    ):
        for page, rows in (("html", html[id_]), ("md", md[title])):
            assert [r["#"] for r in rows] == ["1", "2", "3", "4"], (page, id_)
    assert [r["#"] for r in html["trials"]] == [str(i) for i in BLOCKS]
    # the trend's masses in the order of their first condition (0.1 kg is condition 1)
    from rig.report.tables import _named_fits

    names = [name for name, _ in _named_fits(files.report)]
    assert names == ["m_c = 0.1 kg", "m_c = 0.05 kg", "pooled", "pooled + moment"]
    # shown: the fits the design supports, one row per slope (0.05 kg has one l_6 only)
    for rows in (html["trend"], md["Success against counterweight length"]):
        assert [(r["fit"], r["slope of"]) for r in rows] == [
            ("m_c = 0.1 kg", "l_6 [1/m]"),
            ("pooled", "l_6 [1/m]"),
            ("pooled", "m_c [1/kg]"),
        ]
    text = shown_text(files.index_html.read_text(encoding="utf-8"))
    assert "not shown: m_c = 0.05 kg (l_6 takes a single value (0.17)" in text


def test_plot_legends_and_axes_in_condition_order(shuffled, tmp_path, figure_texts):
    from rig.report.plots import write_plots

    report = shuffled.report
    write_plots(report, tmp_path)
    # one text per line, a wrapped tick label's lines rejoined with spaces
    texts = {
        name: "\n" + "\n".join(x.replace("\n", " ") for x in t) + "\n"
        for name, t in figure_texts.items()
    }

    def positions(name: str, needles: list[str]) -> list[int]:
        where = [texts[name].find(n) for n in needles]
        assert -1 not in where, (name, needles, texts[name])
        return where

    conds = report.conditions
    # survival: one curve per condition, the rig's then the model's, by condition
    survival = [c.shown_label for c in conds]
    assert positions("survival.png", survival) == sorted(positions("survival.png", survival))
    model_curves = [f"{c.shown_label} (model" for c in conds if c.prediction.steps_reached]
    assert model_curves
    where = positions("survival.png", model_curves)
    assert where == sorted(where)
    # success against l_6: the masses' lines in condition order
    mass_lines = [
        "m_c 0.1 kg (rig",
        "m_c 0.1 kg (model)",
        "m_c 0.05 kg (rig",
        "m_c 0.05 kg (model)",
        "m_c=0 (no counterweight) (rig",
        "m_c=0 (no counterweight) (model)",
    ]
    where = positions("success_rate.png", mass_lines)
    assert where == sorted(where)
    # stride: the x axis, condition by condition
    where = positions("stride.png", [f"\n{c.shown_label}\n" for c in conds])
    assert where == sorted(where)


# --- conditions without a counterweight ---------------------------------------------------


def test_shown_labels_drop_the_arm_without_a_counterweight():
    from rig.report.labels import shown_labels

    shown = shown_labels(
        [
            (1, "m_c=0.05 l_6=0.17 theta_c=1.18", 0.05),
            (2, "m_c=0.0 l_6=0.17 theta_c=1.18", 0.0),
            (3, "m_c=0 l_6=0.1 theta_c=pi A=0.09", 0.0),
            (4, "Model 1 (no counterweight)", 0.0),  # the experimenter's own: kept
            (5, "", 0.05),
        ]
    )
    assert shown == {
        1: "m_c=0.05 l_6=0.17 theta_c=1.18",
        2: "m_c=0 (no counterweight)",
        3: "m_c=0 (no counterweight) A=0.09",
        4: "Model 1 (no counterweight)",
        5: "condition 5",
    }
    # an m_c = 0 row of a grid over l_6: the same setup twice, told apart by number
    twice = shown_labels(
        [(1, "m_c=0 l_6=0.1 theta_c=1.18", 0.0), (2, "m_c=0 l_6=0.17 theta_c=1.18", 0.0)]
    )
    assert twice == {1: "m_c=0 (no counterweight) (#1)", 2: "m_c=0 (no counterweight) (#2)"}
    assert requests(mixed_protocol())[-1].label == "m_c=0 (no counterweight)"


def test_no_counterweight_shows_no_arm(shuffled, tmp_path, figure_texts):
    from rig.report.plots import write_plots

    files = shuffled
    report = files.report
    no_cw = report.conditions[3]
    assert no_cw.m_c_kg == 0 and no_cw.label.startswith("m_c=0.0 l_6=")
    # the CSV keeps the protocol's numbers and label (see rig.report.tables)
    rows = read_csv(files.conditions_csv)
    assert float(rows[3]["l_6_m"]) == no_cw.l_6_m > 0
    assert float(rows[3]["theta_c_rad"]) == no_cw.theta_c_rad
    assert rows[3]["label"] == no_cw.label
    html_text = files.index_html.read_text(encoding="utf-8")
    html = html_tables(html_text)
    md = md_tables(files.report_md.read_text(encoding="utf-8"))
    for rows_shown in (html["conditions"], md["Success per condition"]):
        assert [(r["l_6 [m]"], r["θ_c [rad]"]) for r in rows_shown] == [
            ("0.170", "1.18"),
            ("0.100", "1.18"),
            ("0.170", "1.18"),
            (DASH, DASH),
        ]
    # the HTML cell still carries the CSV's number, and says why it shows none
    cell = re.search(r'<td[^>]*data-col="l_6_m" data-value="([^"]*)">–</td>', html_text)
    assert cell and float(cell[1]) == no_cw.l_6_m
    assert 'title="no counterweight (m_c = 0), so the arm&#x27;s length' in cell[0]
    for table in ("conditions", "outcomes", "gait", "survival"):
        assert html[table][3].get("condition label") == "m_c=0 (no counterweight)", table
    assert "l_6 and θ_c read – where there is no counterweight" in html_text
    # neither page nor figure shows the protocol's label with its meaningless arm
    assert no_cw.label not in shown_text(html_text)
    assert no_cw.label not in files.report_md.read_text(encoding="utf-8")
    write_plots(report, tmp_path)
    for name, texts in figure_texts.items():
        assert no_cw.label not in "\n".join(t.replace("\n", " ") for t in texts), name
    # the trend leaves the no-counterweight trials out: 6 finished trials with a mass
    trend = {r["fit"]: r for r in html["trend"]}
    assert "m_c = 0 kg" not in trend
    assert trend["pooled"]["trials"] == "6"
    assert report.trend.pooled.n_trials == 6


# --- paths and commands -------------------------------------------------------------------


def test_paths_and_commands_are_printed_on_one_line(tmp_path, capsys):
    """A path longer than any terminal or editor width, in the warnings of both pages and
    of the terminal, and the commands the pages name: each on one line, whole."""
    deep = tmp_path / ("a-long-folder-name-" * 4) / "20261213-142501-counterweight-sweep-session"
    session = make_session(deep, {1: [TrialSpec(mcap="missing"), "s", "f"], 2: ["s"]})
    bad = session / "trials" / "0003.mcap"
    bad.write_bytes(b"not an mcap file")
    assert len(str(bad)) > 120
    assert main(["report", str(session), "--no-model"]) == 0
    out, err = capsys.readouterr()
    assert out.splitlines() == [str(session / "report" / "index.html")]
    warnings = err.splitlines()
    assert "warning: trial 1: trials/0001.mcap is missing; its per-step data are left out" in (
        warnings
    )
    assert any(w.startswith(f"warning: trial 3: {bad}: ") for w in warnings), warnings
    md = (session / "report" / "report.md").read_text(encoding="utf-8").splitlines()
    html = (session / "report" / "index.html").read_text(encoding="utf-8").splitlines()
    for lines in (md, html):
        for whole in (
            str(bad),
            "trials/0001.mcap is missing",
            "not run (--no-model)",
            f"walker-rig report: {session.name}",
        ):
            assert any(whole in line for line in lines), whole
    # nothing else in report.md is broken across lines: only table rows and list items
    # follow each other without a blank line, each kind its own
    for line, after in zip(md, md[1:], strict=False):
        if line and after:
            rows = line.startswith("|") and after.startswith("|")
            items = line.startswith("- ") and after.startswith("- ")
            assert rows or items, (line, after)
