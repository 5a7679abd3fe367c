"""The steady gait's figures (``rig.report.steady``'s steps), registered in
``rig.report.plots.write_plots`` beside ``rig.report.gait_plots``':

(j) box plots of the step period, stride, speed and net energy per step by condition: the
    successful trials' steady steps as a box with each step drawn over it in the colour of
    the leg that struck, the falls' steps apart as grey crosses below (never in the box),
    the model's limit cycle as a black bar; one axis row, a panel per quantity (a
    quantity no trial measured, e.g. the energy without state data, is left out and named);
(k) the net energy per step against the step number, one panel per condition (small
    multiples past four): the successes' mean with a band of ± 1 sd over the trials, the
    launch's transient shaded, each fall apart in grey, the model's energy dashed.

Why these two: the gait table's means hide the spread and the transient, and a mean can be
dragged by a few wild steps; the boxes show the steady steps' spread and where the falls'
steps lie against them, and the energy per step shows where the transient ends. Leg 1
orange, leg 2 blue, as on the dashboard; the model black.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import matplotlib.transforms as mtransforms
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from rig.report.build import ConditionResult, Report, TrialEntry
from rig.report.figstyle import LEG, Figure
from rig.report.gait_plots import MODEL_COLOUR, _new, _save, _stale
from rig.report.steady import (
    QUANTITIES,
    TRANSIENT_STEPS,
    chosen_indices,
    step_values,
)

FALL_COLOUR = "0.45"
TRANSIENT_COLOUR = "#efe6cf"
"""The transient's shading: beige, apart from the grey of the band over the trials."""
BOX_QUANTITIES = ("period_s", "stride_m", "speed_m_s", "energy_per_step_j")
_AXIS = {
    "period_s": "step period [s]",
    "stride_m": "stride [m]",
    "speed_m_s": "speed [m/s] (stride / period)",
    "energy_per_step_j": "net energy per step [J]",
}


def _wrap(label: str, width: int = 22) -> str:
    return "\n".join(textwrap.wrap(label, width)) or label


def _params_g(report: Report, index: int) -> float:
    cond = next((c for c in report.protocol.conditions if c.index == index), None)
    return report.protocol.params_for(cond).g_m_s2 if cond is not None else 9.81


def condition_steps(report: Report, c: ConditionResult) -> dict[str, dict[str, list]]:
    """``steady`` and ``falls`` -> quantity -> [(value, leg, step position, trial)] of
    condition ``c``'s chosen steps (``rig.report.steady.chosen_indices``), finite only."""
    g = _params_g(report, c.index)
    out: dict[str, dict[str, list]] = {
        grp: {q: [] for q in QUANTITIES} for grp in ("steady", "falls")
    }
    for t in report.trials:
        if t.row.condition != c.index or t.row.outcome not in ("success", "fall"):
            continue
        idx = chosen_indices(t)
        values = step_values(t.desc, idx, c.total_mass_kg, g)
        grp = "steady" if t.row.outcome == "success" else "falls"
        for q in QUANTITIES:
            for k, v in zip(idx, values[q], strict=True):
                if math.isfinite(v):
                    leg = t.desc.legs[k] if k < len(t.desc.legs) else 0
                    out[grp][q].append((float(v), leg, k, t.row.trial))
    return out


# --- (j) box plots -----------------------------------------------------------------------


def steady_box_figure(
    report: Report, data: dict[int, dict[str, dict[str, list]]], quantities: list[str]
):
    """One panel per quantity, one row per condition (top to bottom in condition order)."""
    conds = [c for c in report.conditions if c.index in data]
    n = len(conds)
    fig, axes = _new(
        1,
        len(quantities),
        figsize=(2.3 * len(quantities) + 1.6, max(3.0, 1.6 + 0.7 * n)),
        sharey=True,
    )
    rng = np.random.default_rng(0)  # jitter only: the same picture every time
    for ax, q in zip(axes[0], quantities, strict=True):
        side = mtransforms.blended_transform_factory(ax.transAxes, ax.transData)
        for i, c in enumerate(conds):
            y = n - 1 - i
            steady, falls = data[c.index]["steady"][q], data[c.index]["falls"][q]
            if steady:
                ax.boxplot(
                    [[v for v, *_ in steady]],
                    positions=[y + 0.12],
                    widths=0.42,
                    orientation="horizontal",
                    showfliers=False,
                    patch_artist=True,
                    boxprops={"facecolor": "white", "edgecolor": "0.2", "gid": f"box_{c.index}"},
                    medianprops={"color": "0.1", "lw": 1.4},
                    whiskerprops={"color": "0.2"},
                    capprops={"color": "0.2"},
                )
                for leg in (1, 2):
                    v = [v for v, lg, *_ in steady if lg == leg]
                    if v:
                        # leg 1 in the box's upper half, leg 2 in its lower: neither hides
                        side_sign = 1 if leg == 1 else -1
                        jit = y + 0.12 + side_sign * rng.uniform(0.01, 0.15, len(v))
                        ax.scatter(
                            v,
                            jit,
                            s=9,
                            color=LEG[leg],
                            alpha=0.7,
                            lw=0,
                            zorder=3,
                            gid=f"steady_leg{leg}_{c.index}",
                        )
            else:
                ax.text(
                    0.02,
                    y + 0.12,
                    "no success with steady steps",
                    transform=side,
                    va="center",
                    fontsize=8,
                    color="0.3",
                )
            if falls:
                v = [v for v, *_ in falls]
                jit = y - 0.3 + rng.uniform(-0.06, 0.06, len(v))
                ax.scatter(
                    v,
                    jit,
                    s=22,
                    marker="x",
                    color=FALL_COLOUR,
                    lw=1.0,
                    zorder=3,
                    gid=f"falls_{c.index}",
                )
            p = c.prediction
            mv = float(getattr(p, q)) if p is not None else math.nan
            if math.isfinite(mv):
                ax.plot(
                    [mv],
                    [y + 0.12],
                    marker="|",
                    ms=18,
                    mew=2.0,
                    color=MODEL_COLOUR,
                    ls="none",
                    zorder=4,
                    gid=f"model_{c.index}",
                )
        ax.set_xlabel(_AXIS[q])
        ax.set_title(QUANTITIES[q][0].capitalize(), loc="left")
        ax.set_ylim(-0.7, n - 0.4)
        ax.xaxis.set_major_locator(MaxNLocator(5))
    axes[0, 0].set_yticks(range(n))
    axes[0, 0].set_yticklabels([_wrap(c.shown_label or c.label) for c in reversed(conds)])
    for ax in axes[0]:
        ax.grid(False, axis="y")
    handles = [
        Patch(
            facecolor="white",
            edgecolor="0.2",
            label="successes' steady steps (box: quartiles, whiskers 1.5 IQR)",
        ),
        Line2D([], [], marker="o", ls="none", color=LEG[1], ms=4, label="a step, leg 1 struck"),
        Line2D([], [], marker="o", ls="none", color=LEG[2], ms=4, label="a step, leg 2 struck"),
        Line2D(
            [],
            [],
            marker="x",
            ls="none",
            color=FALL_COLOUR,
            ms=6,
            label="falls' steps (all), apart",
        ),
        Line2D(
            [],
            [],
            marker="|",
            ls="none",
            color=MODEL_COLOUR,
            ms=12,
            mew=2,
            label="model limit cycle",
        ),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, frameon=False)
    fig.suptitle(
        f"Gait per condition: the successes' steady steps (from step {TRANSIENT_STEPS + 1}), "
        "the falls' steps apart",
        fontsize=11,
    )
    return fig


def steady_boxes(report: Report, out: Path) -> Figure | str:
    """(j) box plots of the steady steps by condition, the falls' apart."""
    path = out / "steady_box.png"
    data = {c.index: condition_steps(report, c) for c in report.conditions}
    data = {i: d for i, d in data.items() if any(d[grp][q] for grp in d for q in BOX_QUANTITIES)}
    quantities = [q for q in BOX_QUANTITIES if any(d[grp][q] for d in data.values() for grp in d)]
    if not data or not quantities:
        return _stale(path, "no finished trial has a logged step: the gait box plots are left out")
    _save(steady_box_figure(report, data, quantities), path)
    missing = [c.shown_label or c.label for c in report.conditions if c.index not in data]
    unmeasured = [QUANTITIES[q][0] for q in BOX_QUANTITIES if q not in quantities]
    rest = ""
    if unmeasured:
        rest += f" Not shown: {', '.join(unmeasured)} (no trial measured it: no state data)."
    if missing:
        rest += f" Conditions without a logged step: {', '.join(missing)}."
    return Figure(
        path.name,
        "Gait per condition: steady steps and falls",
        "Each step's period, stride, speed (stride over period) and net actuator energy, "
        f"per condition. Box: the successful trials' steady steps (from step "
        f"{TRANSIENT_STEPS + 1}; the first {TRANSIENT_STEPS} are the launch's transient), "
        "median, quartiles, whiskers to 1.5 times the interquartile range, each step a dot "
        "in the colour of the leg that struck (leg 1 above the middle, leg 2 below). Grey "
        "crosses below the box: every step of the "
        "trials that fell, apart (not in the box, the gait table or the claims). Black bar: "
        f"the model's limit cycle.{rest}",
    )


# --- (k) energy against step number ----------------------------------------------------------

NCOLS = 3


def _trial_energies(report: Report, c: ConditionResult, outcome: str) -> list[TrialEntry]:
    return [
        t
        for t in report.trials
        if t.row.condition == c.index
        and t.row.outcome == outcome
        and any(math.isfinite(e) for e in t.desc.step_energies_j)
    ]


def energy_profile(
    trials: list[TrialEntry],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Step numbers (from 1), the mean energy at each over ``trials``, the sd over the
    trials (nan under two) and how many trials measured it."""
    n = max((len(t.desc.step_energies_j) for t in trials), default=0)
    e = np.full((len(trials), n), np.nan)
    for i, t in enumerate(trials):
        e[i, : len(t.desc.step_energies_j)] = t.desc.step_energies_j
    count = np.isfinite(e).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, np.nansum(e, axis=0) / np.maximum(count, 1), np.nan)
        dev = np.where(np.isfinite(e), e - mean, 0.0)
        sd = np.where(count > 1, np.sqrt((dev**2).sum(axis=0) / np.maximum(count - 1, 1)), np.nan)
    return np.arange(1, n + 1), mean, sd, count


def _step_leg(trials: list[TrialEntry], k: int) -> int:
    """The leg that struck at step position k in every trial that has it, else 0."""
    legs = {t.desc.legs[k] for t in trials if k < len(t.desc.legs)}
    return legs.pop() if len(legs) == 1 else 0


def energy_figure(report: Report, conds: list[ConditionResult]):
    """One panel per condition: the successes' mean and band, the falls apart, the transient
    shaded, the model's energy dashed."""
    n = len(conds)
    ncols = n if n <= 4 else NCOLS
    nrows = math.ceil(n / ncols)
    fig, axes = _new(
        nrows, ncols, figsize=(3.9 * ncols + 2.4, 2.9 * nrows + 0.8), sharex=True, sharey=True
    )
    for j, c in enumerate(conds):
        ax = axes[j // ncols, j % ncols]
        ax.axvspan(
            0.5,
            TRANSIENT_STEPS + 0.5,
            color=TRANSIENT_COLOUR,
            lw=0,
            zorder=0,
            label=f"launch's transient (steps 1-{TRANSIENT_STEPS})",
            gid="transient",
        )
        succ = _trial_energies(report, c, "success")
        if succ:
            x, mean, sd, _ = energy_profile(succ)
            ok = np.isfinite(sd)
            ax.fill_between(
                x[ok],
                (mean - sd)[ok],
                (mean + sd)[ok],
                color="0.55",
                alpha=0.3,
                lw=0,
                label="successes: ± 1 sd over the trials",
                gid=f"success_band_{c.index}",
            )
            ax.plot(
                x,
                mean,
                color="0.15",
                lw=1.3,
                label="successes: mean over the trials",
                gid=f"success_mean_{c.index}",
            )
            for leg in (1, 2):
                sel = [k for k in range(len(x)) if _step_leg(succ, k) == leg]
                if sel:
                    ax.plot(
                        x[sel],
                        mean[sel],
                        "o",
                        color=LEG[leg],
                        ms=4.5,
                        ls="none",
                        label=f"step where leg {leg} struck",
                        zorder=4,
                        gid=f"success_leg{leg}_{c.index}",
                    )
        for t in _trial_energies(report, c, "fall"):
            idx = list(chosen_indices(t))
            e = np.array([t.desc.step_energies_j[k] for k in idx])
            ax.plot(
                np.array(idx) + 1,
                e,
                "x-",
                color=FALL_COLOUR,
                lw=0.8,
                ms=5,
                label="a fall (all its steps)",
                gid=f"falls_{c.index}",
            )
        p = c.prediction
        if p is not None and math.isfinite(p.energy_per_step_j):
            ax.axhline(
                p.energy_per_step_j, color=MODEL_COLOUR, ls="--", lw=1.1, label="model limit cycle"
            )
        n_f = sum(t.row.outcome == "fall" for t in report.trials if t.row.condition == c.index)
        ax.set_title(
            _wrap(f"{c.shown_label or c.label}: {len(succ)} successes, {n_f} falls", 40),
            loc="left",
            fontsize=9,
        )
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if j % ncols == 0:
            ax.set_ylabel("net energy per step [J]")
    for k in range(n, nrows * ncols):
        axes[k // ncols, k % ncols].set_visible(False)
    for k in range(n):
        if k + ncols >= n:
            ax = axes[k // ncols, k % ncols]
            ax.set_xlabel("step (heel strike number)")
            ax.xaxis.set_tick_params(labelbottom=True)
    seen: dict[str, object] = {}
    for ax in np.ravel(axes):
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, h)
    fig.legend(
        list(seen.values()), [_wrap(s, 30) for s in seen], loc="outside right center", frameon=False
    )
    fig.suptitle("Net actuator energy per step against step number", fontsize=11)
    return fig


def energy_by_step(report: Report, out: Path) -> Figure | str:
    """(k) energy per step against the step number, per condition."""
    path = out / "energy_steps.png"
    conds = [
        c
        for c in report.conditions
        if _trial_energies(report, c, "success") or _trial_energies(report, c, "fall")
    ]
    if not conds:
        return _stale(
            path, "no trial has state data covering a step: the energy per step figure is left out"
        )
    _save(energy_figure(report, conds), path)
    missing = [c.shown_label or c.label for c in report.conditions if c not in conds]
    rest = f" Not shown (no step with energy data): {', '.join(missing)}." if missing else ""
    return Figure(
        path.name,
        "Energy per step against step number",
        "The net actuator work of each step (∫ u1 dl1 + u2 dl2), per condition: the "
        "successful trials' mean at each step (over the successes that reached it and "
        "measured it), its markers in the colour of the leg that struck, with a band of ± 1 "
        "sd over those trials; shaded: the launch's transient (steps "
        f"1-{TRANSIENT_STEPS}), left out of the steady values; grey crosses: each fall, "
        f"step by step, apart; dashed: the model's limit cycle.{rest}",
    )
