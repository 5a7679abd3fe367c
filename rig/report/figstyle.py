"""What every report figure shares: the ``Figure`` record, the style, the colours (a mass's,
a leg's), the legend beside the axes, and how conditions group into lines over l_6.

A module of its own so that ``rig.report.plots`` (which registers every figure) and
``rig.report.gait_plots`` both build on it without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rig.live.drawing import LEG_COLOURS  # noqa: E402
from rig.report.results import ConditionResult  # noqa: E402

DPI = 110
STYLE = {
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 8,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.facecolor": "white",
    "svg.hashsalt": "walker-rig",
}
COLOURS = plt.get_cmap("tab10").colors
#: Each leg's colour, as on the live dashboard (leg 1 orange, leg 2 blue).
LEG = {leg: "#{:02x}{:02x}{:02x}".format(*rgb) for leg, rgb in LEG_COLOURS.items()}


@dataclass(frozen=True)
class Figure:
    """One PNG of the report."""

    name: str
    """File name in the report folder."""
    title: str
    caption: str


def legend_outside(ax, order: list[str] | None = None) -> None:
    """Right of the axes, so it never hides a point (constrained layout makes room).
    ``order``: the labels in the order to list them (matplotlib's own order is by kind of
    artist: lines before error bars)."""
    handles, labels = ax.get_legend_handles_labels()
    if order is not None:
        rank = {label: i for i, label in enumerate(order)}
        pairs = sorted(zip(handles, labels, strict=True), key=lambda hl: rank.get(hl[1], 1e9))
        handles, labels = [h for h, _ in pairs], [lab for _, lab in pairs]
    if handles:
        ax.legend(handles, labels, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)


def varies_l6(conds: list[ConditionResult]) -> bool:
    """More than one arm length among the conditions with a counterweight."""
    return len({round(c.l_6_m, 9) for c in conds if c.has_counterweight}) > 1


def groups_by_mass(
    conds: list[ConditionResult],
) -> dict[tuple[float, float], list[ConditionResult]]:
    """(m_c, theta_c) -> its conditions by l_6 (a line's points left to right); the groups in
    condition order (the first condition of each), so the legend lists them that way."""
    out: dict[tuple[float, float], list[ConditionResult]] = {}
    for c in sorted(conds, key=lambda c: c.index):
        out.setdefault((c.m_c_kg, c.theta_c_rad), []).append(c)
    return {k: sorted(cs, key=lambda c: c.l_6_m) for k, cs in out.items()}
