"""The steady gait (``rig.report.steady``, ``rig.report.steady_plots``): the successes' steps
after the transient, the falls' apart, on synthetic sessions whose steps are known. Each
value is checked against one computed here from the MCAPs' step records; the t interval
against scipy's over the trial means; the claims, the gait table, steady.csv and the two
figures against the same steps."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy import stats

from rig.report import ReportOptions, build_report, make_report
from rig.report import steady as st
from rig.report import steady_plots as sp
from rig.report.claims import trial_value
from rig.report.fmt import DASH
from rig.report.tables import gait_table
from tests.rig.report_fixtures import TrialSpec, linear, make_session

T = st.TRANSIENT_STEPS
#: Condition 1: three successes (12 steps each) and two falls; condition 2: only falls.
OUTCOMES = {
    1: ["s", "s", "s", TrialSpec("fall", steps=3), TrialSpec("fall", steps=2)],
    2: [TrialSpec("fall", steps=3), TrialSpec("fall", steps=1)],
}


def _build(session: Path, **kw):
    return build_report(
        session, ReportOptions(model=False, show_progress=False, claims="none", **kw)
    )


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    return make_session(tmp_path_factory.mktemp("steady") / "s", OUTCOMES)


@pytest.fixture
def report(session):
    return _build(session)


def _steps(report, condition: int, outcome: str) -> list[list]:
    """Each trial's /trial/step records, in step order, read here from its MCAP."""
    out = []
    for t in report.trials:
        if t.row.condition == condition and t.row.outcome == outcome:
            log = report.session.read(t.row)
            out.append(sorted(log.steps, key=lambda s: s.index))
    return out


def _speeds(trials: list[list], first: int) -> tuple[np.ndarray, np.ndarray]:
    """(each trial's distance over time of its steps from ``first``, every such step's
    stride over period)."""
    per_trial = [
        sum(s.stride_m for s in steps[first:]) / sum(s.period_s for s in steps[first:])
        for steps in trials
        if steps[first:]
    ]
    per_step = [s.stride_m / s.period_s for steps in trials for s in steps[first:]]
    return np.array(per_trial), np.array(per_step)


def _condition(report, index: int):
    return next(c for c in report.conditions if c.index == index)


def test_steady_values_are_the_successes_steps_after_the_transient(report):
    gait = st.condition_gait(report, _condition(report, 1))
    succ = _steps(report, 1, "success")
    trial_speeds, step_speeds = _speeds(succ, T)
    s = gait.steady.speed_m_s
    assert s.mean == pytest.approx(trial_speeds.mean(), rel=1e-12)
    assert s.sd_over_steps == pytest.approx(step_speeds.std(ddof=1), rel=1e-12)
    assert (s.n_trials, s.n_steps) == (3, 3 * (12 - T))
    periods = [np.mean([x.period_s for x in steps[T:]]) for steps in succ]
    strides = [np.mean([x.stride_m for x in steps[T:]]) for steps in succ]
    assert gait.steady.period_s.mean == pytest.approx(np.mean(periods), rel=1e-12)
    assert gait.steady.stride_m.mean == pytest.approx(np.mean(strides), rel=1e-12)
    # the whole-trial mean (trials.csv's, conditions.csv's) is another number: falls, transient
    whole = np.mean(
        [t.row.mean_speed_m_s for t in report.trials if t.row.condition == 1 and t.finished]
    )
    assert not math.isclose(whole, s.mean, rel_tol=1e-6)


def test_falls_and_transient_steps_do_not_move_the_steady_values(report):
    before = st.condition_gait(report, _condition(report, 1))
    for t in report.trials:
        d = t.desc
        if t.row.outcome == "fall":  # falls ten times as fast, a hundred times the energy
            t.desc = dataclasses.replace(
                d,
                strides_m=tuple(10 * x for x in d.strides_m),
                step_energies_j=tuple(100 * e for e in d.step_energies_j),
            )
        elif t.row.outcome == "success":  # a wild launch
            t.desc = dataclasses.replace(
                d, strides_m=tuple(5 * x if k < T else x for k, x in enumerate(d.strides_m))
            )
    after = st.condition_gait(report, _condition(report, 1))
    assert after.steady == before.steady
    falls = _steps(report, 1, "fall")
    per_trial, _ = _speeds(falls, 0)
    assert after.falls.speed_m_s.mean == pytest.approx(10 * per_trial.mean(), rel=1e-12)
    assert after.falls.speed_m_s.mean > 5 * after.steady.speed_m_s.mean
    assert (after.falls.n_trials, after.falls.period_s.n_steps) == (2, 3 + 2)


def test_the_falls_are_reported_apart_over_all_their_steps(report):
    gait = st.condition_gait(report, _condition(report, 1))
    falls = _steps(report, 1, "fall")
    per_trial, per_step = _speeds(falls, 0)
    f = gait.falls.speed_m_s
    assert f.mean == pytest.approx(per_trial.mean(), rel=1e-12)
    assert f.sd_over_steps == pytest.approx(per_step.std(ddof=1), rel=1e-12)
    assert (f.n_trials, f.n_steps) == (2, 5)
    energies = [
        np.mean(t.desc.step_energies_j)
        for t in report.trials
        if t.row.condition == 1 and t.row.outcome == "fall"
    ]
    assert gait.falls.energy_per_step_j.mean == pytest.approx(np.mean(energies), rel=1e-12)


def test_the_interval_is_students_t_over_the_trial_means(report):
    gait = st.condition_gait(report, _condition(report, 1))
    trial_speeds, _ = _speeds(_steps(report, 1, "success"), T)
    lo, hi = stats.t.interval(
        0.95, len(trial_speeds) - 1, loc=trial_speeds.mean(), scale=stats.sem(trial_speeds)
    )
    s = gait.steady.speed_m_s
    assert (s.ci_low, s.ci_high) == pytest.approx((lo, hi), rel=1e-10)
    # not the steps as the unit: that interval is narrower by about sqrt(steps per trial)
    _, step_speeds = _speeds(_steps(report, 1, "success"), T)
    naive = stats.t.interval(
        0.95, step_speeds.size - 1, loc=step_speeds.mean(), scale=stats.sem(step_speeds)
    )
    assert (s.ci_high - s.ci_low) != pytest.approx(naive[1] - naive[0], rel=0.05)


def test_a_condition_without_a_success_has_no_steady_value_and_a_dash(report):
    gait = st.condition_gait(report, _condition(report, 2))
    for q in st.QUANTITIES:
        assert math.isnan(gait.steady.stat(q).mean), q
        assert gait.steady.stat(q).n_trials == 0
    assert math.isfinite(gait.falls.speed_m_s.mean) and gait.falls.n_trials == 2
    table = gait_table(report)
    row = next(r for r in table.rows if r["condition"] == 2)
    for header in (
        "speed [m/s]",
        "stride [m]",
        "period [s]",
        "energy [J/step]",
        "SR",
        "speed 95 % CI",
    ):
        col = next(c for c in table.columns if c.header == header)
        assert table.text(row, col) == DASH, header
    col = next(c for c in table.columns if c.header == "speed [m/s]")
    assert "no successful trial" in table.cell_title(row, col)
    falls = next(c for c in table.columns if c.header == "falls' speed [m/s]")
    assert table.text(row, falls) == f"{gait.falls.speed_m_s.mean:.3f}"
    assert (
        table.text(row, next(c for c in table.columns if c.header == "falls / their steps"))
        == "2 / 4"
    )
    assert "from step 5 on" in table.note and "never in the steady values" in table.note


def test_the_claims_take_each_success_over_its_steady_steps(report):
    """Fails with the old whole-trial means (trials.csv's speed and stride, every step's
    period and energy)."""
    c = _condition(report, 1)
    g = report.protocol.params_for(report.protocol.conditions[0]).g_m_s2
    m = c.total_mass_kg
    for t in report.trials:
        if t.row.condition != 1 or t.row.outcome != "success":
            continue
        steps = sorted(report.session.read(t.row).steps, key=lambda s: s.index)[T:]
        e = np.array(t.desc.step_energies_j[T:])
        dist = sum(s.stride_m for s in steps)
        want = {
            "speed_m_s": dist / sum(s.period_s for s in steps),
            "step_length_m": dist / len(steps),
            "step_period_s": np.mean([s.period_s for s in steps]),
            "restored_energy_j": e.mean(),
            "specific_resistance": e.sum() / (m * g * dist),
        }
        old = {
            "speed_m_s": t.row.mean_speed_m_s,
            "step_length_m": t.row.mean_stride_m,
            "step_period_s": t.desc.mean_period_s,
            "restored_energy_j": t.desc.energy_per_step_j,
        }
        for q, v in want.items():
            assert trial_value(t, q, m, g) == pytest.approx(v, rel=1e-12), q
            if q in old:
                assert not math.isclose(old[q], v, rel_tol=1e-9), q


def test_steady_csv_has_its_columns_with_units_and_the_tables_values(session, tmp_path):
    files = make_report(
        session, ReportOptions(out=tmp_path / "r", model=False, show_progress=False, claims="none")
    )
    with (files.out / "steady.csv").open() as f:
        rows = list(csv.DictReader(f))
        header = rows[0].keys() if rows else []
    assert tuple(header) == st.STEADY_COLUMNS
    assert len(rows) == 2 and [r["condition"] for r in rows] == ["1", "2"]
    for col in st.STEADY_COLUMNS:
        if col.startswith(("steady_", "falls_")) and not col.endswith(("_steps", "_trials")):
            assert col.endswith(("_s", "_m", "_m_s", "_j")) or "specific_resistance" in col, col
    gait = st.condition_gait(files.report, _condition(files.report, 1))
    r1 = rows[0]
    assert float(r1["steady_speed_mean_m_s"]) == gait.steady.speed_m_s.mean
    assert float(r1["steady_speed_ci_low_m_s"]) == gait.steady.speed_m_s.ci_low
    assert float(r1["falls_energy_per_step_mean_j"]) == gait.falls.energy_per_step_j.mean
    assert int(r1["steady_period_steps"]) == 3 * (12 - T)
    assert int(r1["transient_steps"]) == T and r1["successes"] == "3" and r1["falls"] == "2"
    assert rows[1]["steady_speed_mean_m_s"] == "nan" and rows[1]["steady_speed_trials"] == "0"
    assert rows[1]["model_speed_m_s"] == "nan"  # --no-model
    md = files.report_md.read_text(encoding="utf-8")
    assert "successes / steady steps" in md and "speed, all trials [m/s]" in md
    assert any(f.name == "steady_box.png" for f in files.figures)
    assert any(f.name == "energy_steps.png" for f in files.figures)


# --- figures -------------------------------------------------------------------------------


@pytest.fixture
def close():
    figs = []
    yield figs.append
    for f in figs:
        plt.close(f)


def _gids(fig) -> set[str]:
    return {a.get_gid() for a in fig.findobj() if a.get_gid()}


def test_box_plots_draw_the_steady_steps_and_the_falls_apart(report, close):
    data = {c.index: sp.condition_steps(report, c) for c in report.conditions}
    steady1 = data[1]["steady"]["speed_m_s"]
    _, step_speeds = _speeds(_steps(report, 1, "success"), T)
    assert sorted(v for v, *_ in steady1) == pytest.approx(sorted(step_speeds), rel=1e-12)
    assert len(data[1]["falls"]["speed_m_s"]) == 5 and not data[2]["steady"]["speed_m_s"]
    fig = sp.steady_box_figure(report, data, list(sp.BOX_QUANTITIES))
    close(fig)
    axes = fig.axes
    assert [ax.get_xlabel() for ax in axes] == [
        "step period [s]",
        "stride [m]",
        "speed [m/s] (stride / period)",
        "net energy per step [J]",
    ]
    assert {"box_1", "steady_leg1_1", "steady_leg2_1", "falls_1", "falls_2"} <= _gids(fig)
    assert "box_2" not in _gids(fig)  # no success: no box, a note instead
    assert "no success with steady steps" in [t.get_text() for t in axes[0].texts]
    # the steady dots of the speed panel are exactly the steady steps' speeds
    dots = [c for c in axes[2].collections if (c.get_gid() or "").startswith("steady_leg")]
    xs = np.concatenate([c.get_offsets()[:, 0] for c in dots])
    assert sorted(xs) == pytest.approx(sorted(step_speeds), rel=1e-12)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("falls' steps" in s for s in labels) and "model limit cycle" in labels
    assert f"from step {T + 1}" in fig.get_suptitle()


def test_energy_figure_draws_the_mean_per_step_the_transient_and_each_fall(report, close):
    conds = [c for c in report.conditions]
    fig = sp.energy_figure(report, conds)
    close(fig)
    ax = fig.axes[0]
    mean = next(ln for ln in ax.lines if ln.get_gid() == "success_mean_1")
    succ = [
        t.desc.step_energies_j
        for t in report.trials
        if t.row.condition == 1 and t.row.outcome == "success"
    ]
    assert list(mean.get_xdata()) == list(range(1, 13))
    assert mean.get_ydata() == pytest.approx(np.mean(succ, axis=0), rel=1e-12)
    falls = [ln for ln in ax.lines if ln.get_gid() == "falls_1"]
    assert sorted(len(ln.get_xdata()) for ln in falls) == [2, 3]
    assert {"transient", "success_band_1"} <= _gids(fig)
    assert "success_mean_2" not in _gids(fig) and "falls_2" in _gids(fig)
    assert ax.get_ylabel() == "net energy per step [J]"
    assert fig.axes[1].get_xlabel() == "step (heel strike number)"
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert f"launch's transient (steps 1-{T})" in labels


def test_figures_are_written_or_left_out_with_a_note(report, tmp_path):
    made = [sp.steady_boxes(report, tmp_path), sp.energy_by_step(report, tmp_path)]
    assert [f.name for f in made] == ["steady_box.png", "energy_steps.png"]
    assert all((tmp_path / f.name).stat().st_size > 1000 for f in made)
    assert f"from step {T + 1}" in made[0].caption and f"(steps 1-{T})" in made[1].caption
    assert all(f.title for f in made)
    # no state data: no energy figure (a note, the stale file gone), no energy panel
    quiet = make_session(tmp_path / "quiet", {1: [TrialSpec(states=False)] * 2})
    rep = _build(quiet)
    note = sp.energy_by_step(rep, tmp_path)
    assert isinstance(note, str) and "left out" in note
    assert not (tmp_path / "energy_steps.png").exists()
    box = sp.steady_boxes(rep, tmp_path)
    assert "Not shown: energy per step (no trial measured it" in box.caption


def test_energy_per_step_is_aligned_with_the_step_index(tmp_path):
    """Constant force and rate: every covered step does force x rate x period of work, and
    the per-step energies line up with the periods (nan only where no state covers it)."""
    s = make_session(tmp_path / "s", {1: [TrialSpec(motion=linear(10.0, 0.02))]})
    d = _build(s).trials[0].desc
    assert len(d.step_energies_j) == len(d.periods_s) == 12
    assert d.step_energies_j == pytest.approx([10.0 * 0.02 * p for p in d.periods_s], rel=1e-9)
