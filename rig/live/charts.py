"""The success tally as a chart drawn in a 2D view: pure numpy, no Rerun.

Rerun's bar chart puts no labels under its bars and draws no intervals, so the tally is
drawn as geometry instead: per condition a bar of its success rate centred on its label,
the Wilson interval of that rate as a whisker, and the label (bar number and successes /
finished) under it; grid lines at 0, 50 and 100 %. Coordinates are the chart's own, in the
ground-frame convention (y up); ``rig.live.drawing.to_view`` turns them into the view's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

BAR_WIDTH = 0.6
CAP_HALF_WIDTH = 0.12
LABEL_GAP = 0.12
GRID_FRACTIONS = (0.0, 0.5, 1.0)

Interval = Callable[[int, int], tuple[float, float]]


@dataclass(frozen=True)
class TallyBar:
    """One condition: where its bar stands and what it says."""

    x: float
    """Centre of the bar and of its label (condition k at x = k)."""
    successes: int
    finished: int
    rate: float | None
    """successes / finished (None before the first finished trial)."""
    interval: tuple[float, float] | None
    """The rate's Wilson interval (None before the first finished trial)."""

    @property
    def label(self) -> str:
        return f"{int(self.x)}: {self.successes}/{self.finished}"


@dataclass(frozen=True)
class TallyChart:
    height: float
    """The length of 100 % on the y axis (the chart is as wide as it has conditions, so
    the height follows the width to keep the view's panel filled)."""
    bars: list[TallyBar]

    def bar_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(mins, sizes) of the bars with a rate above zero, each (n, 2), y up."""
        drawn = [b for b in self.bars if b.rate]
        mins = np.array([[b.x - BAR_WIDTH / 2, 0.0] for b in drawn]).reshape(-1, 2)
        sizes = np.array([[BAR_WIDTH, b.rate * self.height] for b in drawn]).reshape(-1, 2)
        return mins, sizes

    def whiskers(self) -> list[np.ndarray]:
        """Each interval as an I: cap, stem, cap (one strip per condition with trials)."""
        out = []
        for b in self.bars:
            if b.interval is None:
                continue
            lo, hi = (v * self.height for v in b.interval)
            c = CAP_HALF_WIDTH
            out.append(
                np.array(
                    [
                        [b.x - c, lo], [b.x + c, lo], [b.x, lo],
                        [b.x, hi], [b.x - c, hi], [b.x + c, hi],
                    ]
                )
            )  # fmt: skip
        return out

    def label_points(self) -> np.ndarray:
        """Where each bar's label goes: under the bar's foot."""
        return np.array([[b.x, -LABEL_GAP * self.height] for b in self.bars]).reshape(-1, 2)

    def grid(self) -> tuple[list[np.ndarray], np.ndarray, list[str]]:
        """Horizontal lines at GRID_FRACTIONS, and their labels left of the first bar."""
        x0, x1 = 0.4, len(self.bars) + 0.6
        lines = [np.array([[x0, f * self.height], [x1, f * self.height]]) for f in GRID_FRACTIONS]
        points = np.array([[0.15, f * self.height] for f in GRID_FRACTIONS])
        return lines, points, [f"{100 * f:.0f} %" for f in GRID_FRACTIONS]

    def frame(self) -> np.ndarray:
        """A rectangle around the chart and its labels: a view fitted to the data keeps
        the labels inside it."""
        x0, x1 = -0.3, len(self.bars) + 0.7
        y0, y1 = -2.5 * LABEL_GAP * self.height, 1.12 * self.height
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])


def tally_chart(
    labels: list[str], tally: dict[str, tuple[int, int]], interval: Interval
) -> TallyChart:
    """The chart of ``tally`` ({label: (successes, finished)}) for conditions ``labels``,
    in session order at x = 1..N; ``interval(k, n)`` is the rate's interval."""
    bars = []
    for x, label in enumerate(labels, 1):
        s, n = tally.get(label, (0, 0))
        bars.append(
            TallyBar(float(x), s, n, s / n if n else None, tuple(interval(s, n)) if n else None)
        )
    return TallyChart(height=max(1.0, (len(labels) + 1) / 3.0), bars=bars)
