"""``rig calibrate --targets``: one launch and disturbance model shared by Model 1 and
Model 2, fitted to a publication's outcome claims; each reading's gait ratios."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rig.cli import main
from rig.targets import TARGETS_DIR, load_targets
from sim_model.gait import reach_limit_cycle
from sim_model.params import PRESETS

TINY = """
name: tiny
readings: [table_i, b]
claims:
  - {id: m1, model: 1, more_than_steps: 5, paper: 0.0, trials: 20, met_if: {at_most: 0.05}}
  - {id: m2, model: 2, more_than_steps: 8, paper: 0.25, trials: 20,
     met_if: {between: [0.15, 0.35]}}
gait_claims:
  - {id: speed, ratio: speed_m_s, paper: 1.104, met_if: {between: [1.05, 1.16]}}
search:
  launch_scale: [1.0, 3.0]
  launch_bias_dtheta_1_rad_s: [0.0]
  kick_sigma_rad_s: [0.0, 0.3]
"""


def _run(capsys, *argv) -> dict:
    assert main(["calibrate", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("targets") / "tiny.yaml"
    p.write_text(TINY)
    return p


def test_the_fit_is_the_grid_point_of_largest_likelihood_and_says_what_it_meets(tiny, capsys):
    doc = _run(capsys, "--targets", str(tiny), "--trials", "40", "--workers", "2")
    assert doc["grid_points"] == 4 and set(doc["readings"]) == {"table_i", "b"}
    for r in doc["readings"].values():
        for c in r["claims"]:
            lo, _, hi = c["tolerance"].partition("..")
            x = c["model"]
            assert x * 40 == pytest.approx(round(x * 40))  # a fraction of the 40 launches
            if c["tolerance"].startswith("<="):
                assert c["met"] == (x <= float(c["tolerance"][3:]))
            else:
                assert c["met"] == (float(lo) <= x <= float(hi))
        assert 0 <= r["points_meeting_every_claim"] <= 4
        sep = r["max_separation"]  # the grid's largest Model 2 - Model 1 difference
        assert sep["model2_minus_model1"] == pytest.approx(sep["model2"] - sep["model1"])
        assert sep["paper"] == 0.25
        assert sep["model2_minus_model1"] >= r["claims"][1]["model"] - r["claims"][0]["model"]
    # the gait ratio is the two limit cycles', whatever the launch
    for reading, (m1, m2) in (("table_i", ("model1", "model2")), ("b", ("model1_b", "model2_b"))):
        want = (
            reach_limit_cycle(PRESETS[m2]).gait.speed_m_s
            / reach_limit_cycle(PRESETS[m1]).gait.speed_m_s
        )
        got = doc["readings"][reading]["gait_claims"][0]
        assert got["model"] == pytest.approx(want, rel=1e-9)
        assert got["met"] == (1.05 <= want <= 1.16)
    # reading B meets Table II's speed ratio, Table I's does not: B is favoured
    assert doc["favoured_reading"] == "b"
    # the same result on one worker: every launch seeded from the point and its index
    again = _run(capsys, "--targets", str(tiny), "--trials", "40", "--workers", "1")
    assert again["readings"] == doc["readings"]


def test_the_shipped_paper_targets_load() -> None:
    t = load_targets("paper")
    assert {c.id for c in t.claims} == {"model1_at_most_5_steps", "model2_beyond_8_steps_a_quarter"}
    assert t.min_steps == 9 and len(t.grid) == 80 and t.readings == ("table_i", "b")
    assert (TARGETS_DIR / "paper.yaml").exists()
    # the report's claims: Tables II and III value by value, and Fig. 13's trends
    ids = {v.id for v in t.value_claims}
    assert len(ids) == 12 and {"table2_model2_speed", "table3_model2_energy"} <= ids
    v = next(v for v in t.value_claims if v.id == "table2_model2_speed")
    assert (v.model, v.A_m, v.quantity, v.paper) == (2, 0.08, "speed_m_s", 0.61)
    assert (v.met_if.low, v.met_if.high) == pytest.approx((0.549, 0.671))  # within 10 %
    assert {(c.vary, c.sign, c.theta_c_rad) for c in t.trend_claims} == {
        ("l_6", 1, 1.18),
        ("m_c", 1, 1.18),
    }


def test_a_claims_file_for_the_report_needs_no_search_but_calibrate_does(tmp_path, capsys):
    p = tmp_path / "lab.yaml"
    p.write_text("name: lab\nvalue_claims:\n  - {id: v, model: 2, quantity: speed_m_s, "
                 "paper: 0.7, met_if: {between: [0.6, 0.8]}}\n")  # fmt: skip
    t = load_targets(str(p), for_fit=False)
    assert t.claims == () and t.value_claims[0].met_if.text() == "0.6..0.8"
    assert main(["calibrate", "--targets", str(p)]) == 2
    assert "readings: choose from" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (("readings: [table_i, b]", "readings: [c]"), "readings: choose from table_i, b"),
        (("{at_most: 0.05}", "{at_most: x}"), "met_if: at_most: 'x' is not a tolerance"),
        (("model: 1,", "model: 3,"), "model 1 or 2"),
        (("kick_sigma_rad_s: [0.0, 0.3]", "kick_sigma_rad_s: [5]"), "search.kick_sigma_rad_s"),
        (
            (
                "search:",
                "value_claims:\n  - {id: v, model: 2, quantity: grace, paper: 1, "
                "met_if: {at_most: 2}}\nsearch:",
            ),
            "quantity one of speed_m_s",
        ),
        (
            (
                "search:",
                "trend_claims:\n  - {id: t, quantity: speed_m_s, vary: l_6, sign: 2}\nsearch:",
            ),
            "sign +1 or -1",
        ),
        (("id: speed,", "id: m1,"), "claim ids must be unique: m1"),
    ],
)
def test_a_bad_targets_file_is_one_line(tmp_path, capsys, change, needle) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(TINY.replace(*change))
    assert main(["calibrate", "--targets", str(p)]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--targets", "paper", "some-session"], "give one or the other"),
        ([], "no SESSION: give session directories, or --targets paper"),
        (["--targets", "nope"], "--targets nope: cannot read it"),
        (["--targets", "paper", "--trials", "100000"], "over 2,000,000; use fewer --trials"),
    ],
)
def test_bad_requests_are_refused_before_anything_runs(capsys, argv, needle) -> None:
    assert main(["calibrate", *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
