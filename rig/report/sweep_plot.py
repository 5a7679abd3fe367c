"""The model's sweep figure of ``rig sweep`` (the paper's Figs. 5-8) as a PNG file
(matplotlib, Agg backend: no display needed). The report's own figures are in plots.py."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_sweep(points: Sequence, path: Path, title: str = "") -> None:
    """Figs. 5-8 layout: speed, restored energy and specific resistance against l_6, per m_c."""
    fields = [
        ("speed_m_s", "walking speed [m/s]"),
        ("restored_energy_j", "restored energy [J/step]"),
        ("specific_resistance", "specific resistance [-]"),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    masses = sorted({p.m_c_kg for p in points})
    for ax, (field, label) in zip(axes, fields, strict=True):
        for m in masses:
            br = [p for p in points if p.m_c_kg == m and p.walks]
            if br:
                ax.plot(
                    [p.l_6_m for p in br],
                    [getattr(p, field) for p in br],
                    "o-",
                    ms=3,
                    label=f"m_c {m:g} kg",
                )
        ax.set_xlabel("counterweight arm l_6 [m]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
