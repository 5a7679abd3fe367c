"""The report's figures as PNG files (matplotlib, Agg backend: no display needed).

(a) success rate against the counterweight arm l_6, one line per mass, the model dashed
    (the experimental counterpart of the paper's Figs. 5-8 and 13), a condition without a
    counterweight a horizontal line (its l_6 means nothing); per condition label when the
    session does not vary l_6;
(b) mean stride length per condition (Fig. 14 style; error bars: sample sd over trials);
(c) Kaplan-Meier curves of the steps reached with their 95 % bands, censored trials marked
    (one panel per condition past four conditions);
(d) one trial's heel-strike periods, step by step (and its leg lengths, if logged).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rig.report import gait_plots as g  # noqa: E402
from rig.report import steady_plots as sp  # noqa: E402
from rig.report.build import ConditionResult, Report, TrialEntry  # noqa: E402
from rig.report.figstyle import COLOURS, DPI, LEG, STYLE, Figure, varies_l6  # noqa: E402
from rig.report.figstyle import groups_by_mass as _groups  # noqa: E402
from rig.report.figstyle import legend_outside as _legend_outside  # noqa: E402
from rig.stats import CENSORING_REASONS, model_step_survival  # noqa: E402
from rig.trialfile import TrialFileError


@contextmanager
def _figure(path: Path, **kw) -> Iterator[tuple]:
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(constrained_layout=True, **kw)
        try:
            yield fig, ax
            fig.savefig(path, dpi=DPI, metadata={"Software": None})
        finally:
            plt.close(fig)


def _legend_above(ax, ncols: int) -> None:
    """Above the axes, right of a left-aligned title, so it never sits on a trace."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(
            loc="lower right",
            bbox_to_anchor=(1.0, 1.0),
            ncols=ncols,
            frameon=False,
            borderaxespad=0.2,
        )


def _wrap(label: str) -> str:
    return "\n".join(textwrap.wrap(label, 18)) or label


def _yerr(centre: float, lo: float, hi: float) -> list[list[float]]:
    return [[max(0.0, centre - lo)], [max(0.0, hi - centre)]]


def plot_success(report: Report, path: Path) -> None:
    """(a) success rate with its interval, observed and model."""
    conds = report.conditions
    ci = "Jeffreys" if report.options.jeffreys else "Wilson"
    with _figure(path, figsize=(9.5, 4.5)) as (fig, ax):
        order = None
        if varies_l6(conds):
            order = _success_by_l6(ax, conds, ci)
            ax.set_xlabel("counterweight arm length l_6 [m]")
        else:
            _success_by_label(ax, conds, ci)
            ax.set_xlabel("condition")
        ax.set_ylim(-0.03, 1.05)
        ax.set_ylabel(f"success rate (≥ {report.protocol.success.min_steps} steps)")
        ax.set_title("Success rate: rig (solid, 95 % CI) and model (dashed)")
        _legend_outside(ax, order)


def _success_by_l6(ax, conds: list[ConditionResult], ci: str) -> list[str]:
    """One line per mass (and angle) against l_6; a condition without a counterweight is a
    horizontal line (and band: its interval) at every l_6. Returns the legend's labels in
    condition order (a mass line at its first condition)."""
    arms = [c for c in conds if c.has_counterweight]
    groups = _groups(arms)
    thetas = {th for _, th in groups}
    lo_l6, hi_l6 = min(c.l_6_m for c in arms), max(c.l_6_m for c in arms)
    span = hi_l6 - lo_l6
    dx = 0.008 * span
    ax.set_xlim(lo_l6 - 0.06 * span, hi_l6 + 0.06 * span)  # every planned arm, walked or not

    def first(entry: tuple[float, float] | ConditionResult) -> int:
        if isinstance(entry, ConditionResult):
            return entry.index
        return min(c.index for c in groups[entry])

    levels = [c for c in conds if not c.has_counterweight]
    order: list[str] = []
    for i, entry in enumerate(sorted([*groups, *levels], key=first)):
        colour = COLOURS[i % len(COLOURS)]
        if isinstance(entry, ConditionResult):
            order += _success_level(ax, entry, colour, ci)
            continue
        m, th = entry
        cs = groups[entry]
        name = f"m_c {m:g} kg" + (f", θ_c {th:g} rad" if len(thetas) > 1 else "")
        x = np.array([c.l_6_m for c in cs])
        obs = [c for c in cs if c.summary.trials > 0]
        if obs:
            r = np.array([c.summary.success_rate for c in obs])
            lo = np.array([c.ci[0] for c in obs])
            hi = np.array([c.ci[1] for c in obs])
            order.append(f"{name} (rig, {ci})")
            ax.errorbar(
                [c.l_6_m for c in obs],
                r,
                yerr=[np.maximum(0, r - lo), np.maximum(0, hi - r)],
                fmt="o-",
                color=colour,
                capsize=3,
                label=order[-1],
            )
        mod = [c.prediction for c in cs]
        if all(p is not None for p in mod):
            p = np.array([q.p_success for q in mod])
            lo = np.array([q.ci_low for q in mod])
            hi = np.array([q.ci_high for q in mod])
            order.append(f"{name} (model)")
            ax.errorbar(
                x + dx,
                p,
                yerr=[np.maximum(0, p - lo), np.maximum(0, hi - p)],
                fmt="s--",
                ms=4,
                color=colour,
                alpha=0.7,
                capsize=2,
                mfc="none",
                label=order[-1],
            )
    return order


def _success_level(ax, c: ConditionResult, colour, ci: str) -> list[str]:
    """A condition without a counterweight on the l_6 axis: its rate as a horizontal line
    over its interval's band, the model's dashed. Returns the legend labels it drew."""
    s, p = c.summary, c.prediction
    labels = []
    if s.trials > 0:
        lo, hi = c.ci
        labels.append(f"{c.shown_label} (rig, {ci})")
        ax.axhspan(lo, hi, color=colour, alpha=0.12, lw=0)
        ax.axhline(s.success_rate, color=colour, lw=1.5, label=labels[-1])
    if p is not None:
        labels.append(f"{c.shown_label} (model)")
        ax.axhline(p.p_success, color=colour, ls="--", lw=1.2, alpha=0.7, label=labels[-1])
    return labels


def _success_by_label(ax, conds: list[ConditionResult], ci: str) -> None:
    xs = np.arange(len(conds))
    first_obs = first_mod = True
    for x, c in zip(xs, conds, strict=True):
        s = c.summary
        if s.trials > 0:
            lo, hi = c.ci
            ax.errorbar(
                [x - 0.08],
                [s.success_rate],
                yerr=_yerr(s.success_rate, lo, hi),
                fmt="o",
                color=COLOURS[0],
                capsize=4,
                label=f"rig ({ci} 95 %)" if first_obs else None,
            )
            first_obs = False
        p = c.prediction
        if p is not None:
            ax.errorbar(
                [x + 0.08],
                [p.p_success],
                yerr=_yerr(p.p_success, p.ci_low, p.ci_high),
                fmt="s",
                mfc="none",
                ls="--",
                color=COLOURS[1],
                capsize=4,
                label="model (Wilson 95 %)" if first_mod else None,
            )
            first_mod = False
    ps = [c.prediction.p_success if c.prediction else math.nan for c in conds]
    if len(conds) > 1 and any(math.isfinite(v) for v in ps):
        ax.plot(xs + 0.08, ps, "--", color=COLOURS[1], alpha=0.5)
    ax.set_xticks(xs, [_wrap(c.shown_label) for c in conds])
    ax.set_xlim(-0.6, len(conds) - 0.4)


def plot_stride(report: Report, path: Path) -> None:
    """(b) mean stride length per condition, with every trial's mean."""
    conds = report.conditions
    xs = np.arange(len(conds))
    width = max(6.0, 1.2 * len(conds) + 2)
    with _figure(path, figsize=(min(width, 14), 4.2)) as (fig, ax):
        rng = np.random.default_rng(0)  # fixed jitter: the same PNG every time
        shown_trials = shown_model = False
        for x, c in zip(xs, conds, strict=True):
            strides = [
                t.row.mean_stride_m
                for t in report.trials
                if t.row.condition == c.index and t.finished and math.isfinite(t.row.mean_stride_m)
            ]
            if strides:
                ax.scatter(
                    x + rng.uniform(-0.12, 0.12, len(strides)),
                    strides,
                    s=12,
                    color="0.6",
                    zorder=1,
                    label=None if shown_trials else "one trial",
                )
                shown_trials = True
            s = c.summary
            if math.isfinite(s.stride_mean_m):
                sd = s.stride_std_m if math.isfinite(s.stride_std_m) else 0.0
                ax.bar(x, s.stride_mean_m, width=0.55, color=COLOURS[0], alpha=0.35, zorder=0)
                ax.errorbar(x, s.stride_mean_m, yerr=sd, fmt="none", color="k", capsize=5)
            p = c.prediction
            if p is not None and math.isfinite(p.stride_m):
                ax.hlines(
                    p.stride_m,
                    x - 0.3,
                    x + 0.3,
                    colors=COLOURS[1],
                    linestyles="--",
                    label=None if shown_model else "model (steady gait)",
                )
                shown_model = True
        ax.set_xticks(xs, [_wrap(c.shown_label) for c in conds])
        ax.set_xlim(-0.6, len(conds) - 0.4)
        ax.set_xlabel("condition")
        ax.set_ylabel("mean stride length [m]")
        ax.set_ylim(0, ax.get_ylim()[1] * 1.2)  # room for the legend above the bars
        ax.set_title("Average stride length per condition (bar: mean ± sd over trials)")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best")


#: Marker per condition in the survival plot, so coinciding curves stay apart in print.
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")
#: Up to this many conditions share one survival axis; past it, one panel each.
SURVIVAL_ONE_AXIS_MAX = 4


def _censored_steps(report: Report, c: ConditionResult) -> np.ndarray:
    """Heel strikes reached by the condition's censored trials (track end, max_steps)."""
    ks = [
        t.row.steps
        for t in report.trials
        if t.row.condition == c.index and t.finished and t.row.reason in CENSORING_REASONS
    ]
    return np.asarray(ks, dtype=int)


def _draw_km(ax, report: Report, c: ConditionResult, colour, marker, lw: float, z: int,
             label: str | None, band_label: str | None, band: float = 0.15) -> bool:  # fmt: skip
    """The rig's Kaplan-Meier step function at integer steps, its log-log band shaded and
    its censored trials marked |; False if the condition has no finished trial."""
    sv = c.summary.survival
    if not sv.n_trials:
        return False
    ks = np.asarray(sv.km_steps, dtype=float)
    ax.step(ks, sv.km_survival, where="post", color=colour, lw=lw, zorder=z, marker=marker,
            ms=4, markevery=_drops(sv.km_survival), label=label)  # fmt: skip
    ax.fill_between(ks, sv.km_ci_low, sv.km_ci_high, step="post", color=colour, alpha=band,
                    lw=0, zorder=z - 1, label=band_label)  # fmt: skip
    if band < 0.15:  # bands overlap on a shared axis: their edges keep them apart
        for edge in (sv.km_ci_low, sv.km_ci_high):
            ax.step(ks, edge, where="post", color=colour, lw=0.7, alpha=0.7, zorder=z - 1)
    cens = _censored_steps(report, c)
    if cens.size:
        surv = np.asarray(sv.km_survival)[np.minimum(cens, len(sv.km_survival) - 1)]
        ax.plot(cens, surv, "|", color=colour, ms=10, mew=1.5, zorder=z + 1)
    return True


def _draw_model(ax, c: ConditionResult, colour, z: int, label: str | None) -> bool:
    p = c.prediction
    if p is None or not p.steps_reached:
        return False
    m = model_step_survival(p.steps_reached, p.min_steps)
    ax.step(np.asarray(m.km_steps, dtype=float), m.km_survival, where="post", ls="--",
            color=colour, lw=1.3, zorder=z, label=label)  # fmt: skip
    return True


def _survival_axes(ax, min_steps: int, fontsize: float = 8) -> None:
    ax.axvline(min_steps, color="0.4", ls=":", lw=1)
    ax.text(min_steps, 1.02, f" success: {min_steps}", fontsize=fontsize, color="0.3")
    ax.set_ylim(-0.03, 1.1)
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))


def plot_survival(report: Report, path: Path) -> None:
    """(c) Kaplan-Meier curves of the steps reached, at integer steps with their 95 % band,
    censored trials marked, the model's dashed. Up to ``SURVIVAL_ONE_AXIS_MAX`` conditions
    on one axis (markers and widths keep coinciding curves apart); past it one panel per
    condition with shared axes, since many curves on one axis cannot be told apart."""
    if len(report.conditions) > SURVIVAL_ONE_AXIS_MAX:
        _plot_survival_panels(report, path)
        return
    min_steps = report.protocol.success.min_steps
    n = len(report.conditions)
    with _figure(path, figsize=(9.5, 4.5)) as (fig, ax):
        drawn = False
        for i, c in enumerate(report.conditions):
            colour = COLOURS[i % len(COLOURS)]
            lw = 2.6 - 1.2 * i / max(1, n - 1)
            z = 3 + 2 * (n - i)
            drawn |= _draw_km(ax, report, c, colour, MARKERS[i % len(MARKERS)], lw, z,
                              c.shown_label, None, 0.15 if n == 1 else 0.07)  # fmt: skip
            drawn |= _draw_model(ax, c, colour, z, f"{c.shown_label} (model, to {min_steps} "
                                 "steps)")  # fmt: skip
        _survival_axes(ax, min_steps)
        if not drawn:
            ax.text(0.5, 0.5, "no finished trials", ha="center", transform=ax.transAxes)
        ax.set_xlabel("heel strikes (steps) reached")
        ax.set_ylabel("fraction still walking")
        ax.set_title("Steps reached (Kaplan-Meier, shaded: 95 % band; | censored; dashed: model)")
        _legend_outside(ax)


def _plot_survival_panels(report: Report, path: Path) -> None:
    """Small multiples: one panel per condition, shared axes, one legend."""
    min_steps = report.protocol.success.min_steps
    conds = report.conditions
    ncols = 3 if len(conds) <= 9 else 4
    nrows = math.ceil(len(conds) / ncols)
    size = (2.6 * ncols + 0.6, 2.1 * nrows + 0.9)
    kw = {"nrows": nrows, "ncols": ncols, "sharex": True, "sharey": True, "squeeze": False}
    with _figure(path, figsize=size, **kw) as (fig, axes):
        for ax, c in zip(axes.flat, conds, strict=False):
            first = ax is axes.flat[0]
            rig = _draw_km(ax, report, c, COLOURS[0], None, 1.8, 4,
                           "rig (Kaplan-Meier)" if first else None,
                           "rig 95 % band (log-log)" if first else None)  # fmt: skip
            _draw_model(ax, c, COLOURS[1], 5, f"model, to {min_steps} steps" if first else None)
            _survival_axes(ax, min_steps, fontsize=7)
            if not rig:
                ax.text(0.5, 0.5, "no finished trials", ha="center", fontsize=8,
                        transform=ax.transAxes)  # fmt: skip
            ax.set_title(_wrap_panel(c.shown_label), fontsize=9)
        for i, ax in enumerate(axes.flat):
            if i >= len(conds):
                ax.set_visible(False)
            elif i + ncols >= len(conds):  # nothing below it: its own step labels
                ax.xaxis.set_tick_params(labelbottom=True)
        top = max((c.summary.survival.km_steps or (0,))[-1] for c in conds)
        axes.flat[0].set_xlim(-0.4, max(top, min_steps) + 0.6)
        fig.supxlabel("heel strikes (steps) reached", fontsize=10)
        fig.supylabel("fraction still walking", fontsize=10)
        title = "Steps reached per condition (| censored)"
        handles, labels = axes.flat[0].get_legend_handles_labels()
        if handles:  # the title on top of the legend: both above the panels, apart
            leg = fig.legend(handles, labels, loc="outside upper center", ncols=3,
                             frameon=False, title=title, fontsize=9)  # fmt: skip
            leg.get_title().set_fontsize(11)
        else:
            fig.suptitle(title, fontsize=11)


def _wrap_panel(label: str) -> str:
    return "\n".join(textwrap.wrap(label, 34)[:2]) or label


def survival_caption(report: Report) -> str:
    """The survival figure's caption, for one axis or for small multiples."""
    many = len(report.conditions) > SURVIVAL_ONE_AXIS_MAX
    return (
        "Kaplan-Meier survival of the steps reached"
        + (", one panel per condition (shared axes)" if many else " per condition")
        + ", at integer steps, shaded: its pointwise 95 % log-log (Greenwood) band; | marks "
        "trials censored at the track end or max_steps; dashed: the model's launches, "
        "censored at the success cap."
    )


def _drops(survival) -> list[int]:
    """Indices where S(k) changes (and the first point): the markers' places."""
    s = np.asarray(survival, dtype=float)
    if s.size == 0:
        return []
    return [0, *(np.flatnonzero(np.diff(s) != 0) + 1).tolist()]


def plot_periods(report: Report, trial: TrialEntry, path: Path) -> None:
    """(d) one trial's heel-strike periods, step by step; its leg lengths above, with a
    line at every heel strike, when the trial logged its state."""
    d = trial.desc
    try:
        states = report.session.read(trial.row).states
    except TrialFileError:
        states = []
    cond = next((c for c in report.conditions if c.index == trial.row.condition), None)
    label = cond.shown_label if cond else f"condition {trial.row.condition}"
    rows = 2 if states else 1
    with _figure(path, figsize=(8, 3.2 * rows + 0.6), nrows=rows, squeeze=False) as (fig, axes):
        if states:
            ax = axes[0, 0]
            t = [s.t_trial_s for s in states]
            ax.plot(t, [s.l1_m for s in states], lw=1, color=LEG[1], label="leg 1 (l1)")
            ax.plot(t, [s.l2_m for s in states], lw=1, color=LEG[2], label="leg 2 (l2)")
            for k, ts in enumerate(d.step_times_s):
                ax.axvline(ts, color="0.5", lw=0.7, ls=":", label="heel strike" if k == 0 else None)
            ax.set_xlabel("trial time [s]")
            ax.set_ylabel("leg length [m]")
            ax.set_title("Leg lengths and heel strikes", loc="left")
            _legend_above(ax, ncols=3)
        ax = axes[-1, 0]
        idx = np.arange(1, len(d.periods_s) + 1)
        periods = np.asarray(d.periods_s)
        legs = np.asarray(d.legs)
        ax.plot(idx, periods, "-", color="0.6", lw=1)
        for leg, colour in LEG.items():
            sel = legs == leg
            if sel.any():
                ax.plot(idx[sel], periods[sel], "o", color=colour, label=f"leg {leg} struck")
        p = cond.prediction if cond else None
        if p is not None and math.isfinite(p.period_s):
            # not orange or blue: those are the legs'
            ax.axhline(p.period_s, color=COLOURS[2], ls="--", label="model steady period")
        ax.axhline(report.protocol.controller.T_set_s, color="0.3", ls=":", label="T_set")
        ax.set_xlabel("step")
        ax.set_ylabel("heel-strike period [s]")
        ax.set_xticks(idx if idx.size <= 30 else idx[:: max(1, idx.size // 15)])
        ax.set_title("Heel-strike period per step")
        ax.legend(loc="best")
        fig.suptitle(
            f"Trial {trial.row.trial} ({label}): {trial.row.outcome}, {trial.row.steps} steps",
            fontsize=11,
        )


def write_plots(report: Report, out: Path) -> tuple[list[Figure], list[str]]:
    """Every figure into ``out``; notes for figures left out."""
    figs = []
    notes = []
    plot_success(report, out / "success_rate.png")
    caption = (
        "Success rate per condition with its 95 % interval; model predictions dashed, "
        "with their Wilson intervals."
    )
    if varies_l6(report.conditions) and not all(c.has_counterweight for c in report.conditions):
        caption += (
            " A condition without a counterweight is a horizontal line, its interval a band: "
            "its arm length means nothing."
        )
    figs.append(Figure("success_rate.png", "Success rate", caption))
    plot_stride(report, out / "stride.png")
    figs.append(
        Figure(
            "stride.png",
            "Stride length",
            "Mean stride length per condition (whole-trial means over every finished trial, "
            "falls and the launch's transient included; the successes' steady strides are "
            "in the gait box plots; error bar: sample sd; grey dots: each trial's mean; "
            "dashed: the model's steady stride).",
        )
    )
    plot_survival(report, out / "survival.png")
    figs.append(
        Figure(
            "survival.png",
            "Steps reached",
            survival_caption(report),
        )
    )
    if report.chosen is not None:
        plot_periods(report, report.chosen, out / "periods.png")
        t = report.chosen.row
        figs.append(
            Figure(
                "periods.png",
                f"Trial {t.trial}: heel-strike periods",
                f"Trial {t.trial} ({t.outcome}, {t.steps} steps): the period of every step, "
                "coloured by the leg that struck; dashed: the model's steady period.",
            )
        )
    else:
        (out / "periods.png").unlink(missing_ok=True)  # a stale one from an earlier report
        notes.append("no trial has per-step data: the heel-strike period plot is left out")
    g.add(figs, notes, g.phase_portrait(report, out))
    g.add(figs, notes, g.return_map(report, out))
    g.add(figs, notes, g.speed_by_l6(report, out))
    g.add(figs, notes, g.period_histogram(report, out))
    g.add(figs, notes, sp.steady_boxes(report, out))
    g.add(figs, notes, sp.energy_by_step(report, out))
    g.add(figs, notes, g.strobe(report, out))
    return figs, notes
