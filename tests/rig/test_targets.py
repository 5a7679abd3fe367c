"""``rig calibrate --targets``: one launch and disturbance model shared by Model 1 and
Model 2, fitted to a publication's outcome claims; each reading's gait ratios."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
import yaml

from rig.cli import main
from rig.cli.calibrate import _print_targets
from rig.targets import (
    TARGETS_DIR,
    TrendSweep,
    branch_trend,
    evaluate_trend_signs,
    load_targets,
)
from sim_model.executor import Executor, local_executor
from sim_model.gait import reach_limit_cycle
from sim_model.params import PRESETS
from sim_model.sweep import SweepPoint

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


SIGNS = "trend_sign_claims:\n  - {id: t, quantity: speed_m_s, vary: l_6, theta_c_rad: 0.79, "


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
    # Figs. 5-8: speed and restored energy fall with l_6 at -0.52 and 0, rise at 0.79, 1.18
    signs = {(c.theta_c_rad, c.quantity): c.sign for c in t.trend_sign_claims}
    assert signs == {
        (th, q): s
        for th, s in ((-0.52, -1), (0.0, -1), (0.79, 1), (1.18, 1))
        for q in ("speed_m_s", "restored_energy_j")
    }
    assert all(c.vary == "l_6" and c.m_c_kg is None for c in t.trend_sign_claims)
    assert t.trend_sweep.l_6_values_m[0] == 0.0 and t.trend_sweep.l_6_values_m[-1] == 0.22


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
        (("search:", f"{SIGNS}sign: up}}\nsearch:"), "needs id, quantity, vary, theta_c_rad"),
        (("search:", f"{SIGNS}sign: 0}}\nsearch:"), "sign +1 or -1"),
        (("search:", f"{SIGNS}sign: 1, m_c_kg: heavy}}\nsearch:"), "m_c_kg (kg or model2)"),
        (
            ("search:", f"{SIGNS.replace('speed_m_s', 'grace')}sign: 1}}\nsearch:"),
            "quantity one of speed_m_s",
        ),
        (("search:", f"{SIGNS.replace('l_6', 'm_c')}sign: 1}}\nsearch:"), "vary l_6"),
        (("search:", "trend_sweep: {l_6_points: 2}\nsearch:"), "l_6_points 3..100"),
        (("search:", "trend_sweep: {l6_to: 0.2}\nsearch:"), "trend_sweep: a mapping of"),
        (("search:", "trend_sweep: {step_m: fine}\nsearch:"), "trend_sweep: numbers"),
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


# --- Figs. 5-8: the trend signs on each reading's gait branch ---------------------------------

#: The test's sweep: l_6 0, 0.05, 0.10, 0.15 m, one Newton solve per point (the shipped
#: file's 12 points to 0.22 m at 0.01 m steps take about 7 minutes on 2 workers; the
#: signs are the same).
QUICK = TrendSweep(l_6_from_m=0.0, l_6_to_m=0.15, l_6_points=4, step_m=0.05)
#: MODEL-NOTES: reading B meets all 8; Table I's (m_c 0.05 kg) the speed at -0.52, 0, 1.18
#: and the energy at -0.52, 0: 5 of 8.
TABLE_I_MET = {
    "fig5_speed_falls_with_l6": True,
    "fig5_energy_falls_with_l6": True,
    "fig6_speed_falls_with_l6": True,
    "fig6_energy_falls_with_l6": True,
    "fig7_speed_rises_with_l6": False,
    "fig7_energy_rises_with_l6": False,
    "fig8_speed_rises_with_l6": True,
    "fig8_energy_rises_with_l6": False,
}


class _Refuses(Executor):
    """An executor that must not be asked to compute anything."""

    def map(self, fn, tasks, progress=None, sizes=None):
        assert not tasks, f"{len(tasks)} branches computed, none expected"
        return []


@pytest.fixture(scope="module")
def paper_trends(tmp_path_factory):
    """The shipped file's 8 trend sign claims on both readings, the quick sweep; the
    branches cached under a fresh $WALKER_RIG_CACHE/sweeps."""
    root = tmp_path_factory.mktemp("cache")
    t = dataclasses.replace(load_targets("paper"), trend_sweep=QUICK)
    ticks = []
    with local_executor(workers=2) as ex:
        got = evaluate_trend_signs(t, ex, lambda d, n: ticks.append((d, n)), root / "sweeps")
    return t, got, root, ticks


def test_reading_b_has_all_8_trend_signs_and_table_i_5(paper_trends) -> None:
    t, got, _, ticks = paper_trends
    assert ticks[0] == (0, 8) and ticks[-1] == (8, 8)  # one branch per (reading, angle)
    b = {row["id"]: row for row in got["b"]}
    table_i = {row["id"]: row for row in got["table_i"]}
    assert {i: r["met"] for i, r in b.items()} == dict.fromkeys(TABLE_I_MET, True)
    assert {i: r["met"] for i, r in table_i.items()} == TABLE_I_MET
    for rows, m_c in ((b, 0.2), (table_i, 0.05)):  # each reading's Model 2 mass
        for c in t.trend_sign_claims:
            r = rows[c.id]
            assert r["m_c_kg"] == m_c and r["paper"] == c.sign
            # met is the sign of the slope, and no sign is flat here
            assert r["model_sign"] == math.copysign(1, r["model"])
            assert r["met"] == (r["model_sign"] == c.sign)
            assert abs(r["change_percent"]) > t.trend_sweep.flat_within_percent
            assert r["l_6_walked_m"] == [0.0, 0.15] and r["branch_lost"] == ""


def test_the_branches_are_cached_and_the_cli_reports_them(paper_trends, tmp_path, capsys,
                                                          monkeypatch) -> None:  # fmt: skip
    t, got, root, _ = paper_trends
    assert len(list((root / "sweeps").glob("*.json"))) == 8
    # a second evaluation computes nothing: every branch comes from the cache
    again = evaluate_trend_signs(t, _Refuses(), cache_dir=root / "sweeps")
    assert again == got
    doc = yaml.safe_load((TARGETS_DIR / "paper.yaml").read_text())
    doc["trend_sweep"] = dataclasses.asdict(QUICK)
    doc["search"] = {"launch_scale": [1.0], "launch_bias_dtheta_1_rad_s": [0.0],
                     "kick_sigma_rad_s": [0.0]}  # fmt: skip
    p = tmp_path / "quick.yaml"
    p.write_text(yaml.safe_dump(doc))
    monkeypatch.setenv("WALKER_RIG_CACHE", str(root))
    out = _run(capsys, "--targets", str(p), "--trials", "10", "--workers", "1")
    for reading in ("table_i", "b"):
        r = out["readings"][reading]
        assert r["trend_claims"] == got[reading]
        assert r["trend_claims_met"] == {"table_i": 5, "b": 8}[reading]
    assert out["favoured_reading"] == "b"
    _print_targets(out)  # the table --json leaves out, from the same result
    text = capsys.readouterr().err
    assert "Figs. 5-8's trend signs: 5 of 8" in text and "Figs. 5-8's trend signs: 8 of 8" in text


def _pt(l6: float, v: float, walks: bool = True) -> SweepPoint:
    return SweepPoint(0.2, l6, 1.18, walks, "" if walks else "newton", speed_m_s=v)


def test_a_branch_counts_up_to_where_it_is_lost_and_a_flat_one_is_0() -> None:
    lost = [_pt(0.0, 0.60), _pt(0.1, 0.62), _pt(0.2, 0.64), _pt(0.3, math.nan, False)]
    t = branch_trend(lost, "speed_m_s", 0.1)
    assert t.sign == 1 and t.slope_per_m == pytest.approx(0.2)
    assert t.l_6_walked_m == (0.0, 0.2) and t.lost == "newton"
    assert t.change_percent == pytest.approx(100 * 0.04 / 0.64)
    flat = [_pt(0.0, 0.6), _pt(0.1, 0.6002), _pt(0.2, 0.6004)]  # 0.07 % over the branch
    assert branch_trend(flat, "speed_m_s", 0.1).sign == 0
    assert branch_trend(flat, "speed_m_s", 0.0).sign == 1  # no tolerance: any slope counts
    one = [_pt(0.0, 0.6), _pt(0.1, math.nan, False), _pt(0.2, 0.7)]  # not past the loss
    assert branch_trend(one, "speed_m_s", 0.1).sign == 0
