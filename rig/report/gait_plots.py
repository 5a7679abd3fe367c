"""The steady-gait figures a paper shows, beside ``rig.report.plots``' success
figures (registered there, in ``write_plots``):

(e) phase portrait (theta, dtheta) of each leg of the chosen trial against the model's
    limit cycle of its condition;
(f) return map of the post-impact state: each heel strike's measured rates just after the
    impact (``rig.strikes``) against the previous strike's, with the model's fixed point;
(g) walking speed against the arm length l_6, one line per mass, with 95 % intervals and
    the model's limit-cycle speed (the paper's Fig. 13); only where l_6 varies;
(h) histogram of the heel-strike periods per condition, by the leg that struck (small
    multiples, three to a row, one panel per condition with steady steps);
(i) a stick-figure strobe of one step of the chosen trial (``rig.live.drawing``'s geometry).

Which trial and condition: (e), (f) and (i) show the report's chosen trial
(``rig.report.build._choose_trial``: the longest success, or ``--trial``) and its
condition, so a session of 18 conditions still gives one readable portrait; (g) and (h)
show every condition. Leg 1 orange, leg 2 blue, as on the dashboard; the model is black.

Steady steps: a step whose index is at least ``TRANSIENT_STEPS``, of a successful trial
(``rig.report.steady``, which says why four). A fall's steps are its way down, not a gait.
The limit cycle is computed only for the chosen condition, once per process
(``_limit_cycle``), and only if the model's prediction says it has one; speeds come from
the cached predictions.

Each figure has a builder that returns the matplotlib figure (what the tests inspect) and a
writer that saves it and returns its ``Figure`` record, or a note saying why it is left out.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator
from scipy import stats

from rig.contact import ContactTracker
from rig.live.drawing import Pose, draw_walker
from rig.records import TrialLog
from rig.report.build import ConditionResult, Report, TrialEntry
from rig.report.figstyle import (
    COLOURS,
    DPI,
    LEG,
    STYLE,
    Figure,
    groups_by_mass,
    legend_outside,
    varies_l6,
)
from rig.report.steady import TRANSIENT_STEPS, steady_indices, trial_steady_values
from rig.strikes import StrikeSample, strike_samples
from rig.trialfile import TrialFileError, read_trial
from sim_model.gait import (
    CycleTrajectory,
    LimitCycle,
    NoGaitError,
    cycle_trajectory,
    reach_limit_cycle,
)
from sim_model.params import WalkerParams

MODEL_COLOUR = "k"
STROBE_FRAMES = 6
"""Poses drawn over the strobe's step, evenly spaced in time, from just after its first
heel strike to just before its last (more overlap into a tangle at print size)."""
CONFIDENCE = 0.95


# --- shared --------------------------------------------------------------------------


def _new(nrows: int = 1, ncols: int = 1, **kw):
    with plt.rc_context(STYLE):
        return plt.subplots(nrows, ncols, constrained_layout=True, squeeze=False, **kw)


def _save(fig, path: Path) -> None:
    try:
        with plt.rc_context(STYLE):
            fig.savefig(path, dpi=DPI, metadata={"Software": None})
    finally:
        plt.close(fig)


def _condition(report: Report, index: int) -> ConditionResult | None:
    return next((c for c in report.conditions if c.index == index), None)


def _params(report: Report, index: int) -> WalkerParams | None:
    """The condition's walker as the protocol defines it (None if the protocol lacks it)."""
    cond = next((c for c in report.protocol.conditions if c.index == index), None)
    return None if cond is None else report.protocol.params_for(cond)


@lru_cache(maxsize=32)
def _limit_cycle(params: WalkerParams) -> tuple[LimitCycle, CycleTrajectory] | None:
    """The limit cycle and its path (about 1 s): once per walker, whatever asks for it."""
    try:
        lc = reach_limit_cycle(params)
        return lc, cycle_trajectory(lc)
    except NoGaitError:
        return None


def model_cycle(report: Report, index: int) -> tuple[LimitCycle, CycleTrajectory] | None:
    """The condition's limit cycle, if the report runs the model and it says there is one."""
    cond, params = _condition(report, index), _params(report, index)
    if not report.options.model or cond is None or params is None:
        return None
    if cond.prediction is None or not cond.prediction.walks:
        return None
    return _limit_cycle(params)


def _read(report: Report, trial: TrialEntry) -> TrialLog | None:
    """The trial's log, or None if its file is missing or unreadable. Read once for all
    the figures that show it (an MCAP takes about a second)."""
    if trial.desc.data != "ok":
        return None
    path = report.session.mcap_path(trial.row)
    try:
        st = path.stat()
        return _read_file(path, st.st_mtime_ns, st.st_size)
    except (OSError, TrialFileError):
        return None


@lru_cache(maxsize=4)
def _read_file(path: Path, mtime_ns: int, size: int) -> TrialLog:
    """``read_trial``, cached by the file's identity (a rewritten file is read again)."""
    return read_trial(path)


def _trial_name(report: Report, trial: TrialEntry) -> str:
    cond = _condition(report, trial.row.condition)
    label = cond.shown_label if cond else f"condition {trial.row.condition}"
    return f"trial {trial.row.trial} ({label})"


def _stale(path: Path, note: str) -> str:
    """A figure left out: remove an earlier report's copy, say why."""
    path.unlink(missing_ok=True)
    return note


def _figure_legend(fig, axes) -> None:
    """One legend for all panels, right of them (off the data), each label once."""
    seen: dict[str, object] = {}
    for ax in np.ravel(axes):
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, h)
    labels = sorted(seen, key=lambda label: not label.startswith("leg"))  # the legs first
    if labels:
        fig.legend([seen[k] for k in labels], labels, loc="outside right center", frameon=False)


def add(figs: list[Figure], notes: list[str], made: Figure | str) -> None:
    """Register a writer's result: a figure, or the note why it is left out."""
    (figs if isinstance(made, Figure) else notes).append(made)


# --- (e) phase portrait --------------------------------------------------------------


@dataclass(frozen=True)
class Window:
    """The part of a trial a figure shows: trial times (s) and which steps."""

    t0_s: float
    t1_s: float
    first_step: int
    last_step: int
    steady: bool


def steady_window(log: TrialLog) -> Window | None:
    """From the strike that starts the first steady step to the last strike; a trial
    too short for steady steps: from its first strike to its last (``steady`` False)."""
    steps = sorted(log.steps, key=lambda s: s.index)
    if len(steps) < 2:
        return None
    k = TRANSIENT_STEPS if len(steps) > TRANSIENT_STEPS else 1
    return Window(steps[k - 1].t_trial_s, steps[-1].t_trial_s, k, len(steps) - 1, k > 1)


def phase_portrait_figure(report: Report, trial: TrialEntry, log: TrialLog, cycle):
    """Both legs' (theta, dtheta) over the trial's steady steps, each against the limit
    cycle a physical leg runs through in two steps: stance, impact, swing, impact."""
    win = steady_window(log)
    fig, axes = _new(1, 2, figsize=(10, 4.4), sharey=True)
    states = [s for s in log.states if win and win.t0_s <= s.t_trial_s <= win.t1_s]
    for ax, leg in zip(axes[0], (1, 2), strict=True):
        th = np.array([s.theta1_rad if leg == 1 else s.theta2_rad for s in states])
        w = np.array([s.theta1_dot_rad_s if leg == 1 else s.theta2_dot_rad_s for s in states])
        ax.plot(th, w, color=LEG[leg], lw=0.9, label=f"leg {leg} measured", gid=f"leg{leg}")
        if cycle is not None:
            _, tr = cycle
            x = np.r_[tr.theta(1), tr.theta(2), tr.theta(1)[:1]]
            y = np.r_[tr.dtheta(1), tr.dtheta(2), tr.dtheta(1)[:1]]
            ax.plot(
                x, y, color=MODEL_COLOUR, lw=1.4, ls="--", label="model limit cycle", gid="model"
            )
            ax.plot(
                x[:1],
                y[:1],
                "*",
                color=MODEL_COLOUR,
                ms=11,
                label="model post-impact state",
                gid="fixed_point",
            )
        ax.set_xlabel(f"leg {leg} angle θ{leg} [rad] (from vertical)")
        ax.set_title(f"Leg {leg}", loc="left")
        if not states:
            ax.text(0.5, 0.5, "no state samples", ha="center", transform=ax.transAxes)
    axes[0, 0].set_ylabel("angular rate dθ/dt [rad/s]")
    _figure_legend(fig, axes)
    steps = f"steps {win.first_step + 1}-{win.last_step + 1}" if win else "no steps"
    fig.suptitle(f"Phase portrait: {_trial_name(report, trial)}, {steps}", fontsize=11)
    return fig


def phase_portrait(report: Report, out: Path) -> Figure | str:
    """(e) the chosen trial's phase portrait."""
    path = out / "phase_portrait.png"
    trial = report.chosen
    log = _read(report, trial) if trial else None
    if trial is None or log is None or not log.states:
        return _stale(path, "no trial has state samples: the phase portrait is left out")
    cycle = model_cycle(report, trial.row.condition)
    _save(phase_portrait_figure(report, trial, log, cycle), path)
    win = steady_window(log)
    which = (
        f"its steady steps (from step {TRANSIENT_STEPS + 1})"
        if win and win.steady
        else "all its steps (none is steady)"
    )
    model = (
        "dashed: the model's limit cycle of the condition as one leg runs it in two steps "
        "(stance, heel strike, swing, heel strike), the star its post-impact state."
        if cycle
        else "The model's limit cycle is not shown (no model, or the model has no gait)."
    )
    return Figure(
        path.name,
        f"Trial {trial.row.trial}: phase portrait",
        f"Each leg's angle against its rate over {which}; {model}",
    )


# --- (f) return map ------------------------------------------------------------------


@dataclass(frozen=True)
class ReturnPoint:
    """Strike k's post-impact rates and strike k+1's, in one trial."""

    trial: int
    step_index: int
    """Strike k's step index."""
    leg: int
    """The physical leg that landed at strike k (the new stance leg)."""
    before: tuple[float, float]
    """(new stance, new swing) rates after strike k (rad/s)."""
    after: tuple[float, float]
    """The same after strike k+1."""


def return_points(samples: Iterable[StrikeSample], feet: dict[int, int]) -> list[ReturnPoint]:
    """Consecutive strikes of one trial (``feet``: step index -> the leg that landed)."""
    by_index = {s.step_index: s for s in samples}
    return [
        ReturnPoint(
            s.trial, k, feet.get(k, 0), s.rate_after_rad_s, by_index[k + 1].rate_after_rad_s
        )
        for k, s in sorted(by_index.items())
        if k + 1 in by_index
    ]


def condition_return_points(report: Report, index: int) -> list[ReturnPoint]:
    """Every finished trial's consecutive strikes in condition ``index``."""
    out = []
    for t in report.trials:
        if t.row.condition != index or not t.finished:
            continue
        log = _read(report, t)
        if log is None:
            continue
        feet = {h.step_index: h.foot for h in log.heel_strikes}
        out += return_points(strike_samples(log, index), feet)
    return out


RATE_NAMES = ("new stance leg", "new swing leg")


def return_map_figure(report: Report, index: int, points: list[ReturnPoint], cycle):
    """Two panels, one per rate: after strike k+1 against after strike k; on the diagonal
    a fixed point. Filled: steady strikes; open: the transient."""
    fig, axes = _new(1, 2, figsize=(10, 4.6))
    fixed = None
    if cycle is not None:
        s = cycle[0].state
        fixed = (s.dtheta_1_rad_s, s.dtheta_2_rad_s)
    for j, ax in enumerate(axes[0]):
        vals = [v for p in points for v in (p.before[j], p.after[j])] + (
            [fixed[j]] if fixed else []
        )
        for leg in (1, 2):
            for steady in (True, False):
                sel = [
                    p
                    for p in points
                    if p.leg == leg and (p.step_index >= TRANSIENT_STEPS) == steady
                ]
                if not sel:
                    continue
                ax.scatter(
                    [p.before[j] for p in sel],
                    [p.after[j] for p in sel],
                    s=22,
                    color=LEG[leg] if steady else "none",
                    edgecolors=LEG[leg],
                    linewidths=1.0,
                    label=f"leg {leg} landed at strike k"
                    + ("" if steady else f" ≤ {TRANSIENT_STEPS} (transient)"),
                    gid=f"leg{leg}_{'steady' if steady else 'transient'}",
                )
        if vals:
            lo, hi = min(vals), max(vals)
            pad = 0.08 * (hi - lo) or 0.1
            lim = (lo - pad, hi + pad)
            ax.plot(lim, lim, color="0.55", lw=0.8, ls=":", label="identity (fixed points)")
            ax.set_xlim(lim)
            ax.set_ylim(lim)
        if fixed:
            ax.plot(
                [fixed[j]],
                [fixed[j]],
                "*",
                color=MODEL_COLOUR,
                ms=12,
                label="model fixed point",
                gid="fixed_point",
            )
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(f"{RATE_NAMES[j]}'s rate", loc="left")
        ax.set_xlabel("after heel strike k: dθ/dt [rad/s]")
        ax.set_ylabel("after heel strike k+1: dθ/dt [rad/s]")
        if not points:
            ax.text(0.5, 0.5, "no measured strikes", ha="center", transform=ax.transAxes)
    _figure_legend(fig, axes)
    cond = _condition(report, index)
    label = cond.shown_label if cond else f"condition {index}"
    fig.suptitle(f"Return map of the post-impact rates: {label}", fontsize=11)
    return fig


def return_map(report: Report, out: Path) -> Figure | str:
    """(f) the chosen trial's condition's return map."""
    path = out / "return_map.png"
    if report.chosen is None:
        return _stale(path, "no trial has per-step data: the return map is left out")
    index = report.chosen.row.condition
    points = condition_return_points(report, index)
    if not points:
        return _stale(
            path,
            "no two consecutive heel strikes could be measured (rig.strikes needs state samples "
            "and commands around each): the return map is left out",
        )
    cycle = model_cycle(report, index)
    _save(return_map_figure(report, index, points, cycle), path)
    cond = _condition(report, index)
    return Figure(
        path.name,
        "Return map of the post-impact state",
        f"{cond.shown_label if cond else index}: each heel strike's measured angular rates "
        "just after the impact (rig.strikes) against the previous strike's, over the "
        f"condition's {len({p.trial for p in points})} finished trials; filled: from step "
        f"{TRANSIENT_STEPS + 1} on, open: the launch's transient; star: the model's fixed point "
        "(the limit cycle's post-impact state).",
    )


# --- (g) speed against l_6 -----------------------------------------------------------


@dataclass(frozen=True)
class SpeedEstimate:
    """One condition's walking speed over its successful trials' steady steps."""

    n_trials: int
    mean_m_s: float
    ci_low: float
    ci_high: float
    """Student's t 95 % interval over the trials (nan with one trial)."""


def trial_steady_speed(trial: TrialEntry) -> float:
    """Distance over time of the trial's steady steps (nan without one)."""
    return trial_steady_values(trial)["speed_m_s"]


def speed_estimate(report: Report, index: int) -> SpeedEstimate:
    """Mean of the successful trials' steady speeds with a t interval: the trial is the
    unit, as steps within a trial are not independent of each other."""
    v = np.array(
        [
            trial_steady_speed(t)
            for t in report.trials
            if t.row.condition == index and t.row.outcome == "success"
        ],
        dtype=float,
    )
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return SpeedEstimate(0, math.nan, math.nan, math.nan)
    m = float(v.mean())
    if n < 2:
        return SpeedEstimate(1, m, math.nan, math.nan)
    h = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1) * v.std(ddof=1) / math.sqrt(n))
    return SpeedEstimate(n, m, m - h, m + h)


def speed_figure(report: Report, estimates: dict[int, SpeedEstimate]):
    """One line per mass (and angle) against l_6, the model's limit-cycle speed dashed
    in the same colour; a condition without a counterweight a horizontal line and band.
    Colours in the success figure's order."""
    fig, axes = _new(figsize=(9.5, 4.5))
    ax = axes[0, 0]
    conds = report.conditions
    arms = [c for c in conds if c.has_counterweight]
    groups = groups_by_mass(arms)
    thetas = {th for _, th in groups}
    levels = [c for c in conds if not c.has_counterweight]
    span = max(c.l_6_m for c in arms) - min(c.l_6_m for c in arms)
    # each mass's points shifted a little sideways, so the intervals do not overlap
    dodge = {g: (k - (len(groups) - 1) / 2) * 0.025 * span for k, g in enumerate(groups)}

    def first(entry) -> int:
        return (
            entry.index
            if isinstance(entry, ConditionResult)
            else min(c.index for c in groups[entry])
        )

    order: list[str] = []
    for i, entry in enumerate(sorted([*groups, *levels], key=first)):
        colour = COLOURS[i % len(COLOURS)]
        if isinstance(entry, ConditionResult):
            e, p = estimates[entry.index], entry.prediction
            if e.n_trials:
                order.append(f"{entry.shown_label} (rig)")
                if math.isfinite(e.ci_low):
                    ax.axhspan(e.ci_low, e.ci_high, color=colour, alpha=0.12, lw=0)
                ax.axhline(e.mean_m_s, color=colour, lw=1.5, label=order[-1])
            if p is not None and math.isfinite(p.speed_m_s):
                order.append(f"{entry.shown_label} (model)")
                ax.axhline(p.speed_m_s, color=colour, ls="--", lw=1.2, label=order[-1])
            continue
        m, th = entry
        cs = groups[entry]
        name = f"m_c {m:g} kg" + (f", θ_c {th:g} rad" if len(thetas) > 1 else "")
        obs = [(c, estimates[c.index]) for c in cs if estimates[c.index].n_trials]
        if obs:
            x = np.array([c.l_6_m for c, _ in obs]) + dodge[entry]
            y = np.array([e.mean_m_s for _, e in obs])
            lo = np.array([e.ci_low for _, e in obs])
            hi = np.array([e.ci_high for _, e in obs])
            err = np.nan_to_num([np.maximum(0, y - lo), np.maximum(0, hi - y)])
            order.append(f"{name} (rig)")
            ax.errorbar(
                x,
                y,
                yerr=err,
                fmt="o-",
                color=colour,
                capsize=3,
                label=order[-1],
                gid=f"rig_{m:g}_{th:g}",
            )
        mod = [(c.l_6_m, c.prediction.speed_m_s) for c in cs if c.prediction is not None]
        if any(math.isfinite(v) for _, v in mod):
            order.append(f"{name} (model)")
            ax.plot(
                [x + dodge[entry] for x, _ in mod],
                [v for _, v in mod],
                "s--",
                ms=4,
                mfc="none",
                color=colour,
                alpha=0.8,
                label=order[-1],
                gid=f"model_{m:g}_{th:g}",
            )
    lo_l6, hi_l6 = min(c.l_6_m for c in arms), max(c.l_6_m for c in arms)
    ax.set_xlim(lo_l6 - 0.06 * span, hi_l6 + 0.06 * span)
    if not order:
        ax.text(0.5, 0.5, "no steady steps", ha="center", transform=ax.transAxes)
    ax.set_xlabel("counterweight arm length l_6 [m]")
    ax.set_ylabel("walking speed [m/s]")
    ax.set_title("Walking speed against arm length: rig (mean, 95 % t CI) and model (dashed)")
    legend_outside(ax, order)
    return fig


def speed_by_l6(report: Report, out: Path) -> Figure | str:
    """(g) speed against l_6 per mass (Fig. 13 style), where l_6 varies."""
    path = out / "speed_l6.png"
    if not varies_l6(report.conditions):
        return _stale(path, "l_6 does not vary: the speed against l_6 figure is left out")
    estimates = {c.index: speed_estimate(report, c.index) for c in report.conditions}
    _save(speed_figure(report, estimates), path)
    return Figure(
        path.name,
        "Walking speed against arm length",
        "Walking speed per condition: each successful trial's steady steps (from step "
        f"{TRANSIENT_STEPS + 1}; distance over time), averaged over the trials, with a "
        "Student's t 95 % interval over the trials (no bar with one trial); dashed: the "
        "model's limit-cycle speed (none where the model has no gait). The paper's Fig. 13.",
    )


# --- (h) heel-strike period histogram ------------------------------------------------


def steady_periods(report: Report, index: int) -> dict[int, list[float]]:
    """Leg that struck -> the steady steps' periods of condition ``index``'s successes."""
    out: dict[int, list[float]] = {1: [], 2: []}
    for t in report.trials:
        if t.row.condition != index or t.row.outcome != "success":
            continue
        d = t.desc
        for k in steady_indices(len(d.periods_s)):
            if k < len(d.legs) and d.legs[k] in out and math.isfinite(d.periods_s[k]):
                out[d.legs[k]].append(d.periods_s[k])
    return out


NCOLS = 3


def period_histogram_figure(report: Report, data: dict[int, dict[int, list[float]]]):
    """One panel per condition in ``data`` (three to a row, shared period axis), leg 1 and
    leg 2 overlaid on the same bins; the model's period and T_set as vertical lines."""
    n = len(data)
    ncols = min(NCOLS, n)
    nrows = math.ceil(n / ncols)
    fig, axes = _new(nrows, ncols, figsize=(3.6 * ncols + 1.6, 2.5 * nrows + 0.7), sharex=True)
    allv = [v for d in data.values() for vs in d.values() for v in vs]
    t_set = report.protocol.controller.T_set_s
    preds = [_condition(report, i).prediction for i in data]
    lines = [p.period_s for p in preds if p is not None and math.isfinite(p.period_s)]
    lo, hi = min(allv + lines), max(allv + lines)
    width = max(0.005, (hi - lo) / 30)
    bins = np.arange(lo - width, hi + 2 * width, width)
    for k, (index, by_leg) in enumerate(data.items()):
        ax = axes[k // ncols, k % ncols]
        # side by side in each bin: overlaid, the two colours would blend into a third
        _, _, bars = ax.hist(
            [by_leg[1], by_leg[2]],
            bins=bins,
            color=[LEG[1], LEG[2]],
            label=["leg 1 struck", "leg 2 struck"],
        )
        for leg, container in zip((1, 2), bars, strict=True):
            for bar in container:
                bar.set_gid(f"leg{leg}")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        cond = _condition(report, index)
        p = cond.prediction
        if p is not None and math.isfinite(p.period_s):
            ax.axvline(p.period_s, color=MODEL_COLOUR, ls="--", lw=1.2, label="model period")
        ax.axvline(t_set, color="0.45", ls=":", lw=1.2, label="T_set")
        steps = sum(len(v) for v in by_leg.values())
        ax.set_title(f"{cond.shown_label}: {steps} steps", loc="left", fontsize=9)
        if k % ncols == 0:
            ax.set_ylabel("steps [count]")
    for k in range(n, nrows * ncols):
        axes[k // ncols, k % ncols].set_visible(False)
    for k in range(n):
        if k + ncols >= n:  # the lowest panel of its column
            ax = axes[k // ncols, k % ncols]
            ax.set_xlabel("heel-strike period [s]")
            ax.xaxis.set_tick_params(labelbottom=True)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right upper", frameon=False)
    fig.suptitle(
        f"Heel-strike periods of the successful trials' steady steps (from step "
        f"{TRANSIENT_STEPS + 1})",
        fontsize=11,
    )
    return fig


def period_histogram(report: Report, out: Path) -> Figure | str:
    """(h) period histograms, one panel per condition with steady steps."""
    path = out / "period_histogram.png"
    data = {c.index: steady_periods(report, c.index) for c in report.conditions}
    data = {i: d for i, d in data.items() if any(d.values())}
    if not data:
        return _stale(
            path, "no successful trial has steady steps: the period histogram is left out"
        )
    _save(period_histogram_figure(report, data), path)
    missing = [c.shown_label for c in report.conditions if c.index not in data]
    rest = (
        f" Not shown (no successful trial with steady steps): {', '.join(missing)}."
        if missing
        else ""
    )
    return Figure(
        path.name,
        "Heel-strike period histogram",
        f"The period of every steady step (from step {TRANSIENT_STEPS + 1}) of the successful "
        "trials, per condition, by the leg that struck; dashed: the model's steady period; "
        f"dotted: the controller's T_set.{rest}",
    )


# --- (i) stick-figure strobe ---------------------------------------------------------


def contact_x(log: TrialLog, R_m: float) -> np.ndarray:
    """The stance foot's contact point at every state sample, rolled and advanced as the
    dashboard does it (``rig.contact.ContactTracker``, states and steps in time order)."""
    tracker = ContactTracker(R_m)
    steps = sorted(log.steps, key=lambda s: s.t_trial_s)
    out = np.empty(len(log.states))
    j = 0
    for i, s in enumerate(log.states):
        while j < len(steps) and steps[j].t_trial_s <= s.t_trial_s:
            tracker.strike(steps[j].leg, steps[j].stride_m)
            j += 1
        out[i] = tracker.state(s)
    return out


def strobe_step(log: TrialLog) -> int | None:
    """The step to strobe: the first steady one, else the trial's last."""
    n = len(log.steps)
    return None if n == 0 else (TRANSIENT_STEPS if n > TRANSIENT_STEPS else n - 1)


def strobe_frames(log: TrialLog, step: int) -> list[int]:
    """State indices of ``STROBE_FRAMES`` poses evenly in time over step ``step``, from
    just after its first heel strike to its last."""
    s = sorted(log.steps, key=lambda x: x.index)[step]
    t = np.array([x.t_trial_s for x in log.states])
    stance = np.array([x.stance_leg for x in log.states])
    # before the strike: at it the host has not yet switched the stance leg
    inside = np.flatnonzero(
        (t > s.t_trial_s - s.period_s) & (t < s.t_trial_s) & (stance == 3 - s.leg)
    )
    if inside.size == 0:
        return []
    want = np.linspace(t[inside[0]], t[inside[-1]], STROBE_FRAMES)
    picks = inside[np.clip(np.searchsorted(t[inside], want), 0, inside.size - 1)]
    return sorted(set(picks.tolist()))


def strobe_figure(
    report: Report, trial: TrialEntry, log: TrialLog, params: WalkerParams, step: int
):
    """The walker at each frame of the step, earlier poses fainter; legs in their colours."""
    frames = strobe_frames(log, step)
    xs = contact_x(log, params.R_m)
    fig, axes = _new(figsize=(9.0, 5.2))
    ax = axes[0, 0]
    hips, drawn = [], []
    for n, i in enumerate(frames):
        alpha = 0.3 + 0.7 * n / max(1, len(frames) - 1)
        d = draw_walker(params, Pose.of(log.states[i]), float(xs[i]))
        hips.append(d.hip)
        for leg, ld in d.legs.items():
            c = LEG[leg]
            ax.plot(*ld.tube.T, color=c, lw=3.5, alpha=alpha, solid_capstyle="round")
            ax.plot(*ld.telescope.T, color=c, lw=1.8, alpha=alpha)
            ax.plot(*ld.foot.T, color=c, lw=1.4, alpha=alpha)
            drawn += [ld.tube, ld.telescope, ld.foot]
            if ld.arm is not None and ld.mass is not None:
                ax.plot(*ld.arm.T, color=c, lw=1.0, alpha=alpha)
                ax.add_patch(Circle(ld.mass, ld.mass_radius_m, color=c, alpha=0.5 * alpha, lw=0))
                drawn.append(ld.mass[None, :] + ld.mass_radius_m)
    if hips:
        h = np.array(hips)
        ax.plot(h[:, 0], h[:, 1], "o-", color="0.2", ms=3, lw=0.8, gid="hip")
    pts = np.vstack(drawn) if drawn else np.array([[0.0, 0.0], [1.0, 1.0]])
    ax.axhline(0.0, color="0.3", lw=1.2)
    ax.set_xlim(pts[:, 0].min() - 0.1, pts[:, 0].max() + 0.1)
    ax.set_ylim(-0.05, pts[:, 1].max() + 0.08)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("forward position x [m] (from the launch point)")
    ax.set_ylabel("height z [m]")
    t = [log.states[i].t_trial_s for i in frames]
    dt = (t[-1] - t[0]) / max(1, len(t) - 1) if t else math.nan
    ax.set_title(
        f"Step {step + 1} of {_trial_name(report, trial)}:\n"
        f"{len(frames)} poses {dt * 1000:.0f} ms apart (fainter: earlier)",
        loc="left",
    )
    proxies = [
        Line2D([], [], color=LEG[1], lw=4, label="leg 1"),
        Line2D([], [], color=LEG[2], lw=4, label="leg 2"),
        Line2D([], [], color="0.2", marker="o", ms=3, lw=0.8, label="hip path"),
    ]
    ax.legend(handles=proxies, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    return fig


def strobe(report: Report, out: Path) -> Figure | str:
    """(i) one step of the chosen trial as a strobe."""
    path = out / "strobe.png"
    trial = report.chosen
    log = _read(report, trial) if trial else None
    step = strobe_step(log) if log else None
    params = _params(report, trial.row.condition) if trial else None
    if (
        trial is None
        or log is None
        or step is None
        or params is None
        or not strobe_frames(log, step)
    ):
        return _stale(path, "no trial has state samples within a step: the strobe is left out")
    _save(strobe_figure(report, trial, log, params, step), path)
    return Figure(
        path.name,
        f"Trial {trial.row.trial}: one step",
        f"Step {step + 1} of trial {trial.row.trial} drawn from its measured state at "
        f"{STROBE_FRAMES} even times, heel strike to heel strike, with the dashboard's "
        "geometry (the stance foot rolling, the walked distance from the recorded strides); "
        "the hip's path in grey.",
    )
