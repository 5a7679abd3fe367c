"""The steady-gait figures (``rig.report.gait_plots``) on a short session of the virtual
robot: each one written, titled, its axes in units, the legs in the dashboard's colours, and
drawing what it says it draws: the phase portrait's model curve is the limit cycle, the
return map's points are the strikes' measured post-impact states, the speed figure's points
are the successful trials' steady speeds with their t intervals, the histogram counts every
steady step once, the strobe draws the chosen trial's step. A session where l_6 does not
vary has no speed figure."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.colors as mcolors
import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy import stats

from rig.live.drawing import LEG_COLOURS
from rig.protocol import parse_protocol
from rig.report import ReportOptions, build_report
from rig.report import gait_plots as g
from rig.strikes import strike_samples
from sim_model.gait import reach_limit_cycle
from tests.rig.report_fixtures import make_session, record_virtual_session

PROTOCOL = """
name: figures
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5, max_steps: 10}
conditions:
  grid: {l_6: [0.17, 0.10]}
repetitions: 2
order: randomized-blocks
seed: 7
launch: {spread: nominal}
model: {trials: 10}
"""

#: Two masses on one arm length: l_6 does not vary.
ONE_ARM = PROTOCOL.replace("grid: {l_6: [0.17, 0.10]}", "grid: {m_c: [0.05, 0.1]}")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    base = tmp_path_factory.mktemp("figures")
    d = record_virtual_session(PROTOCOL, base / "session", "figures.yaml")
    r = build_report(d, ReportOptions(cache_dir=base / "cache", show_progress=False))
    assert r.chosen is not None and r.chosen.row.outcome == "success"
    return r


@pytest.fixture(scope="module")
def written(report, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    made = {
        f.__name__: f(report, out)
        for f in (g.phase_portrait, g.return_map, g.speed_by_l6, g.period_histogram, g.strobe)
    }
    return out, made


@pytest.fixture
def close():
    figs = []
    yield figs.append
    for f in figs:
        plt.close(f)


def _log(report, trial):
    return report.session.read(trial.row)


def _hex(colour) -> str:
    return mcolors.to_hex(colour)


DASHBOARD = {leg: "#{:02x}{:02x}{:02x}".format(*rgb) for leg, rgb in LEG_COLOURS.items()}


def _has_unit(label: str) -> bool:
    return "[" in label and label.rstrip().endswith("]") or "] (" in label


def test_every_figure_is_written_with_its_record(written):
    out, made = written
    names = {
        "phase_portrait": "phase_portrait.png",
        "return_map": "return_map.png",
        "speed_by_l6": "speed_l6.png",
        "period_histogram": "period_histogram.png",
        "strobe": "strobe.png",
    }
    for fn, name in names.items():
        fig = made[fn]
        assert isinstance(fig, g.Figure), (fn, fig)
        assert fig.name == name and fig.title and fig.caption
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_phase_portrait_model_curve_is_the_limit_cycle(report, close):
    trial = report.chosen
    log = _log(report, trial)
    cycle = g.model_cycle(report, trial.row.condition)
    assert cycle is not None
    lc, _ = cycle
    # the limit cycle of the chosen trial's condition, found independently
    params = report.protocol.params_for(report.protocol.conditions[trial.row.condition - 1])
    again = reach_limit_cycle(params)
    fig = g.phase_portrait_figure(report, trial, log, cycle)
    close(fig)
    win = g.steady_window(log)
    assert win is not None and win.steady and win.first_step == g.TRANSIENT_STEPS
    states = [s for s in log.states if win.t0_s <= s.t_trial_s <= win.t1_s]
    for ax, leg in zip(fig.axes, (1, 2), strict=True):
        lines = {ln.get_gid(): ln for ln in ax.get_lines()}
        model = lines["model"]
        x, y = model.get_xdata(), model.get_ydata()
        assert x[0] == pytest.approx(again.state.theta_1_rad, abs=1e-7)
        assert y[0] == pytest.approx(again.state.dtheta_1_rad_s, abs=1e-7)
        assert (x[0], y[0]) == (x[-1], y[-1])  # a closed cycle
        star = lines["fixed_point"]
        assert star.get_xdata()[0] == lc.state.theta_1_rad
        assert star.get_ydata()[0] == lc.state.dtheta_1_rad_s
        measured = lines[f"leg{leg}"]
        assert _hex(measured.get_color()) == DASHBOARD[leg]
        want_th = [s.theta1_rad if leg == 1 else s.theta2_rad for s in states]
        want_w = [s.theta1_dot_rad_s if leg == 1 else s.theta2_dot_rad_s for s in states]
        np.testing.assert_array_equal(measured.get_xdata(), want_th)
        np.testing.assert_array_equal(measured.get_ydata(), want_w)
        assert _has_unit(ax.get_xlabel()), ax.get_xlabel()
        # the model runs where the measured steady gait runs
        assert abs(np.median(want_th) - np.median(x)) < 0.1
    assert _has_unit(fig.axes[0].get_ylabel())
    assert f"trial {trial.row.trial}" in fig._suptitle.get_text()
    # the legend is the figure's, beside the axes, not on them
    assert fig.legends and not any(ax.get_legend() for ax in fig.axes)


def test_return_map_points_are_the_strikes_post_impact_states(report, close):
    index = report.chosen.row.condition
    want = []
    for t in report.trials:
        if t.row.condition != index or t.row.outcome == "abort":
            continue
        by_k = {s.step_index: s.rate_after_rad_s for s in strike_samples(_log(report, t), index)}
        want += [(by_k[k], by_k[k + 1]) for k in sorted(by_k) if k + 1 in by_k]
    assert len(want) >= 5
    points = g.condition_return_points(report, index)
    cycle = g.model_cycle(report, index)
    fig = g.return_map_figure(report, index, points, cycle)
    close(fig)
    for j, ax in enumerate(fig.axes[:2]):
        drawn = np.vstack([c.get_offsets() for c in ax.collections if c.get_gid()])
        expect = np.array([(a[j], b[j]) for a, b in want])
        assert sorted(map(tuple, drawn)) == sorted(map(tuple, expect))
        star = next(ln for ln in ax.get_lines() if ln.get_gid() == "fixed_point")
        fp = cycle[0].state.dtheta_1_rad_s if j == 0 else cycle[0].state.dtheta_2_rad_s
        assert (star.get_xdata()[0], star.get_ydata()[0]) == (fp, fp)
        assert _has_unit(ax.get_xlabel()) and _has_unit(ax.get_ylabel())
        for c in ax.collections:
            leg = int(c.get_gid()[3])
            assert _hex(c.get_edgecolor()[0]) == DASHBOARD[leg]


def _steady_speed(log) -> float:
    steps = [s for s in sorted(log.steps, key=lambda s: s.index) if s.index >= g.TRANSIENT_STEPS]
    return sum(s.stride_m for s in steps) / sum(s.period_s for s in steps)


def test_speed_points_are_the_steady_speeds_with_t_intervals(report, close):
    estimates = {c.index: g.speed_estimate(report, c.index) for c in report.conditions}
    fig = g.speed_figure(report, estimates)
    close(fig)
    ax = fig.axes[0]
    by_l6 = {}
    for c in report.conditions:
        mine = [t for t in report.trials if t.row.condition == c.index]
        v = [_steady_speed(_log(report, t)) for t in mine if t.row.outcome == "success"]
        e = estimates[c.index]
        assert e.n_trials == len(v)
        if v:
            assert e.mean_m_s == pytest.approx(np.mean(v), rel=1e-12)
        if len(v) > 1:
            h = stats.t.ppf(0.975, len(v) - 1) * np.std(v, ddof=1) / math.sqrt(len(v))
            assert (e.ci_low, e.ci_high) == pytest.approx((np.mean(v) - h, np.mean(v) + h))
        by_l6[c.l_6_m] = (e.mean_m_s, c.prediction.speed_m_s)
    model = next(ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("model_"))
    # each model point sits at its l_6 (plus the one mass's zero dodge) at the model's speed
    for x, y in zip(model.get_xdata(), model.get_ydata(), strict=True):
        assert y == by_l6[round(x, 9)][1]
    rig = next(c for c in ax.containers if (c.get_label() or "").endswith("(rig)"))
    xs, ys = rig.lines[0].get_xdata(), rig.lines[0].get_ydata()
    for x, y in zip(xs, ys, strict=True):
        assert y == by_l6[round(x, 9)][0]
    assert ax.get_xlabel() == "counterweight arm length l_6 [m]"
    assert ax.get_ylabel() == "walking speed [m/s]"
    assert ax.get_title()
    legend = ax.get_legend()
    assert legend is not None and legend.get_bbox_to_anchor().x0 > ax.bbox.x1 - 1


def test_no_speed_figure_where_l6_does_not_vary(tmp_path):
    protocol = parse_protocol(ONE_ARM, file="one_arm.yaml")
    d = make_session(tmp_path / "s", {1: ["s"], 2: ["s"]}, protocol=protocol)
    r = build_report(d, ReportOptions(model=False, show_progress=False))
    stale = tmp_path / "speed_l6.png"
    stale.write_bytes(b"old")
    made = g.speed_by_l6(r, tmp_path)
    assert isinstance(made, str) and "l_6 does not vary" in made
    assert not stale.exists()


def test_histogram_counts_every_steady_step_once_by_leg(report, close):
    data = {c.index: g.steady_periods(report, c.index) for c in report.conditions}
    data = {i: d for i, d in data.items() if any(d.values())}
    fig = g.period_histogram_figure(report, data)
    close(fig)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == len(data)
    for ax, index in zip(shown, data, strict=True):
        want = {1: 0, 2: 0}
        for t in report.trials:
            if t.row.condition == index and t.row.outcome == "success":
                for s in _log(report, t).steps:
                    if s.index >= g.TRANSIENT_STEPS:
                        want[s.leg] += 1
        for leg in (1, 2):
            bars = [p for p in ax.patches if p.get_gid() == f"leg{leg}"]
            assert sum(p.get_height() for p in bars) == want[leg]
            assert _hex(bars[0].get_facecolor()) == DASHBOARD[leg]
        assert ax.get_xlabel() == "heel-strike period [s]"
    assert shown[0].get_ylabel() == "steps [count]"
    assert fig.legends


def test_strobe_draws_the_chosen_trials_step(report, close):
    trial = report.chosen
    log = _log(report, trial)
    params = report.protocol.params_for(report.protocol.conditions[trial.row.condition - 1])
    step = g.strobe_step(log)
    assert step == g.TRANSIENT_STEPS
    fig = g.strobe_figure(report, trial, log, params, step)
    close(fig)
    ax = fig.axes[0]
    s = sorted(log.steps, key=lambda x: x.index)[step]
    frames = g.strobe_frames(log, step)
    assert len(frames) == g.STROBE_FRAMES
    states = [log.states[i] for i in frames]
    assert all(s.t_trial_s - s.period_s < x.t_trial_s < s.t_trial_s for x in states)
    hip = next(ln for ln in ax.get_lines() if ln.get_gid() == "hip")
    # the hip's height from the stance leg alone: R + (l_3 + l) cos(theta)
    for z, x in zip(hip.get_ydata(), states, strict=True):
        th, ell = (x.theta1_rad, x.l1_m) if x.stance_leg == 1 else (x.theta2_rad, x.l2_m)
        assert z == pytest.approx(params.R_m + (params.l_3_m + ell) * math.cos(th), abs=1e-12)
    # the walker advances over the step
    assert np.all(np.diff(hip.get_xdata()) > 0)
    assert ax.get_xlabel().endswith("(from the launch point)") and "[m]" in ax.get_xlabel()
    assert ax.get_ylabel() == "height z [m]"
    assert f"Step {step + 1} of trial {trial.row.trial}" in ax.get_title(loc="left")
    colours = {_hex(ln.get_color()) for ln in ax.get_lines() if ln.get_gid() != "hip"}
    assert set(DASHBOARD.values()) <= colours


def test_model_cycle_only_where_the_model_has_a_gait(report):
    assert g.model_cycle(report, 99) is None  # no such condition
    idx = report.chosen.row.condition
    off = build_report(Path(report.session.dir), ReportOptions(model=False, show_progress=False))
    assert g.model_cycle(off, idx) is None
