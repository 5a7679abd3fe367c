"""The tally's chart geometry (rig.live.charts) and the filled boxes it is drawn with."""

from __future__ import annotations

import numpy as np
import pytest

from rig.live.charts import tally_chart
from rig.live.painter import filled_boxes, tally_table, wilson_95
from rig.stats import wilson_interval

LABELS = ["m_c=0", "m_c=0.05", "m_c=0.5"]
TALLY = {"m_c=0": (0, 3), "m_c=0.05": (3, 4)}  # m_c=0.5: no trial finished yet


@pytest.fixture(scope="module")
def chart():
    return tally_chart(LABELS, TALLY, wilson_95)


def test_each_bar_is_centred_on_its_label(chart):
    mins, sizes = chart.bar_boxes()
    # only 3/4 has a bar: 0/3 has none (rate 0), the third no trial yet
    assert mins.shape == (1, 2)
    centre_x = mins[:, 0] + sizes[:, 0] / 2
    label_x = chart.label_points()[:, 0]
    np.testing.assert_allclose(centre_x, [label_x[1]])
    np.testing.assert_allclose(label_x, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(sizes[0, 1], 0.75 * chart.height)
    assert [b.label for b in chart.bars] == ["1: 0/3", "2: 3/4", "3: 0/0"]
    assert np.all(chart.label_points()[:, 1] < 0.0)  # under the bars' feet


def test_whiskers_are_the_wilson_intervals_on_the_bars_axis(chart):
    w = chart.whiskers()
    assert len(w) == 2  # none for the condition without trials
    for strip, (s, n), x in zip(w, [(0, 3), (3, 4)], [1.0, 2.0], strict=True):
        lo, hi = wilson_interval(s, n, 0.95)
        np.testing.assert_allclose(strip[:, 1].min(), lo * chart.height)
        np.testing.assert_allclose(strip[:, 1].max(), hi * chart.height)
        np.testing.assert_allclose(strip[2:4, 0], [x, x])  # the stem, on the bar's centre
    assert chart.bars[0].interval == (0.0, pytest.approx(0.5615, abs=1e-4))


def test_the_frame_holds_every_label_and_the_grid(chart):
    frame = chart.frame()
    lines, points, texts = chart.grid()
    assert texts == ["0 %", "50 %", "100 %"]
    inside = np.vstack([chart.label_points(), points, *lines])
    assert np.all(inside.min(axis=0) > frame.min(axis=0))
    assert np.all(inside.max(axis=0) < frame.max(axis=0))


def test_a_filled_box_covers_exactly_its_bar():
    mins = np.array([[0.7, 0.0], [1.7, 0.0]])
    sizes = np.array([[0.6, 2.0], [0.6, 0.1]])
    centres, half, radii = filled_boxes(mins, sizes)
    # the outline is drawn radius-thick each side of the box's edges
    np.testing.assert_allclose(centres - half - radii[:, None], mins, atol=1e-12)
    np.testing.assert_allclose(centres + half + radii[:, None], mins + sizes, atol=1e-12)
    # and no hole is left inside it: across its narrower side the inner edges meet
    assert np.all((half - radii[:, None]).min(axis=1) <= 1e-12)


def test_the_table_lists_the_wilson_interval_per_bar():
    rows = tally_table(LABELS, TALLY).splitlines()
    assert rows[0] == "| bar | condition | ok / done | rate | 95 % Wilson |"
    assert rows[2:] == [
        "| 1 | m_c=0 | 0 / 3 | 0 % | 0-56 % |",
        "| 2 | m_c=0.05 | 3 / 4 | 75 % | 30-95 % |",
        "| 3 | m_c=0.5 | 0 / 0 | - | - |",
    ]
