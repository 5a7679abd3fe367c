"""``rig compare``: sessions side by side, conditions matched by their walker (not their
label or number), each later session against the first with numbers a user can check
against scipy, and every bad input one line with exit 2."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from scipy.stats import fisher_exact

from rig.cli import main
from rig.protocol import parse_protocol
from tests.rig.report_fixtures import DEMO, make_session


#: Session B's protocol: the demo's arm lengths in the other order, plus one more, each
#: labelled differently; its success criterion is the demo's unless ``min_steps`` changes.
def _protocol_b(min_steps: int = 8):
    text = (
        DEMO.read_text()
        .replace(
            "grid: {l_6: [0.17, 0.10]}",
            "list: [{l_6: 0.10, label: short}, {l_6: 0.17, label: long}, {l_6: 0.05, label: tiny}]",
        )
        .replace("min_steps: 8", f"min_steps: {min_steps}")
    )
    return parse_protocol(text, file="b.yaml")


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("across")
    a = make_session(root / "a", {1: list("ssfs"), 2: list("ffsa")})  # 0.17: 3/4, 0.10: 1/3
    b = make_session(root / "b", {1: list("ssss"), 2: list("fffs"), 3: ["s"]}, _protocol_b())
    return a, b


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_conditions_are_matched_by_walker_and_compared_with_the_first(sessions, tmp_path, capsys):
    a, b = sessions
    assert main(["compare", str(a), str(b), "-o", str(tmp_path / "out")]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "out" / "index.html")
    rows = _rows(tmp_path / "out" / "across.csv")
    got = {(r["label"], r["session"]): (int(r["successes"]), int(r["trials"])) for r in rows}
    # labels are the first session's that has the condition; aborts are not walks
    assert got == {
        ("m_c=0.05 l_6=0.17 theta_c=1.18", "a"): (3, 4),
        ("m_c=0.05 l_6=0.17 theta_c=1.18", "b"): (1, 4),
        ("m_c=0.05 l_6=0.1 theta_c=1.18", "a"): (1, 3),
        ("m_c=0.05 l_6=0.1 theta_c=1.18", "b"): (4, 4),
        ("tiny", "b"): (1, 1),
    }
    pairs = _rows(tmp_path / "out" / "pairs.csv")
    assert [(p["label"], p["session"], p["reference"]) for p in pairs] == [
        ("m_c=0.05 l_6=0.17 theta_c=1.18", "b", "a"),
        ("m_c=0.05 l_6=0.1 theta_c=1.18", "b", "a"),
    ]
    p_long = fisher_exact([[1, 3], [3, 1]]).pvalue
    p_short = fisher_exact([[4, 0], [1, 2]]).pvalue
    assert float(pairs[0]["p_value"]) == pytest.approx(p_long, rel=1e-9)
    assert float(pairs[1]["p_value"]) == pytest.approx(p_short, rel=1e-9)
    assert float(pairs[0]["difference"]) == pytest.approx(1 / 4 - 3 / 4)
    assert float(pairs[1]["difference"]) == pytest.approx(4 / 4 - 1 / 3)
    lo, hi = min(p_long, p_short), max(p_long, p_short)  # Holm over the two pairs
    holm = sorted(float(p["p_holm"]) for p in pairs)
    assert holm == pytest.approx([min(1.0, 2 * lo), min(1.0, max(2 * lo, hi))], rel=1e-9)
    for p in pairs:
        assert float(p["diff_ci_low"]) <= float(p["difference"]) <= float(p["diff_ci_high"])
    html = (tmp_path / "out" / "index.html").read_text()
    assert "not run" in html and "3/4" in html and "data:image/png;base64," in html
    assert (tmp_path / "out" / "success.png").stat().st_size > 0
    assert "tiny" in (tmp_path / "out" / "report.md").read_text()


def test_sessions_with_different_success_criteria_are_compared_with_a_warning(
    sessions, tmp_path, capsys
):
    a, _ = sessions
    c = make_session(tmp_path / "c", {1: list("ss")}, _protocol_b(min_steps=5))
    assert main(["compare", str(a), str(c), "-o", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "success criteria differ" in err and "at least 5 steps" in err


@pytest.mark.parametrize(
    "which, message",
    [
        ("one", "takes 2 to 10 sessions, got 1"),
        ("twice", "the same session is given twice"),
        ("missing", "no such session directory"),
    ],
)
def test_bad_sessions_are_one_line_and_exit_2(sessions, tmp_path, capsys, which, message):
    a, b = sessions
    argv = {"one": [a], "twice": [a, a], "missing": [a, tmp_path / "nope"]}[which]
    assert main(["compare", *map(str, argv), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert err.startswith("rig compare: error: "), err
    assert not (tmp_path / "o").exists()  # nothing written


def test_a_condition_without_finished_trials_is_not_compared(tmp_path):
    from rig.report.across import compare_sessions

    a = make_session(tmp_path / "a", {1: ["a", "a"], 2: ["s"]})
    b = make_session(tmp_path / "b", {1: ["s"], 2: ["f"]})
    across = compare_sessions([a, b])
    assert [p.condition.number for p in across.pairs] == [2]
    assert math.isnan(across.conditions[0].counts[0].rate)
