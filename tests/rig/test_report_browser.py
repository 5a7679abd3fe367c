"""index.html in a real browser (headless Chromium via playwright): every figure loads from
its data URI, nothing is fetched from the network, and the conditions table shows what
conditions.csv holds: cells carry the CSV text as data-value, and the number shown in each
cell, parsed back here independently of ``rig.report.fmt``, is within half a display unit
of the CSV's full-precision value ("–" for nan), but for the page's two deliberate
departures: the label column shows the page's label, and a condition without a
counterweight shows "–" for l_6 and theta_c (its cells' title says why) while the CSV keeps
the numbers. The session's trials ran shuffled; the table lists conditions 1, 2, 3, 4."""

from __future__ import annotations

import csv
import math
import re
import shutil

import pytest

from rig.report import CONDITION_COLUMNS, ReportOptions, make_report
from tests.rig.report_fixtures import TrialSpec, make_session, mixed_protocol

CHROMIUM = shutil.which("chromium")
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover
    sync_playwright = None

pytestmark = [
    pytest.mark.skipif(CHROMIUM is None, reason="needs chromium on PATH (apt install chromium)"),
    pytest.mark.skipif(sync_playwright is None, reason="needs playwright (pip install playwright)"),
]

CELLS_JS = """() => Array.from(document.querySelectorAll('#conditions tbody tr')).map(tr =>
    Array.from(tr.querySelectorAll('td[data-col]')).map(td =>
        [td.dataset.col, td.dataset.value, td.textContent, td.title]))"""
IMAGES_JS = """() => Array.from(document.images).map(i =>
    ({complete: i.complete, width: i.naturalWidth, height: i.naturalHeight,
      src: i.src.slice(0, 22)}))"""
#: The steady-gait figures (``rig.report.gait_plots``) this session has: no return map, as
#: the synthetic trials log no commands, so no heel strike's state can be measured.
GAIT_FIGURES = ("phase_portrait.png", "speed_l6.png", "period_histogram.png", "strobe.png")


DASH = "–"
NUMBER = re.compile(r"^(-?)(\d+)(?:\.(\d+))?(?:e([+-]?\d+))?$")


def shown_number(text: str) -> tuple[float, float]:
    """A cell's text as (value, display unit): "0.667" -> (0.667, 0.001), "12 %" ->
    (0.12, 0.01), "1.2e+03" -> (1200, 100), "∞" -> (inf, 0)."""
    t = text.strip().replace("\u2212", "-")
    if t in ("∞", "-∞"):
        return (math.inf if t == "∞" else -math.inf), 0.0
    scale = 1.0
    if t.endswith("%"):
        t, scale = t[:-1].strip(), 0.01
    m = NUMBER.match(t)
    assert m, f"not a number: {text!r}"
    sign, whole, frac, exp = m.groups()
    decimals = len(frac or "")
    e = int(exp or 0)
    value = float(f"{sign}{whole}.{frac or '0'}e{e}") * scale
    return value, 10.0 ** (e - decimals) * scale


def check_shown(col: str, text: str, csv_text: str) -> None:
    """The shown text agrees with the CSV cell: a number within half a display unit, "–"
    for nan or an empty cell, yes/no for True/False, other text as it is."""
    try:
        exact = float(csv_text)
    except ValueError:
        if csv_text == "":
            assert text == DASH, (col, text)
        elif csv_text in ("True", "False"):
            assert text == {"True": "yes", "False": "no"}[csv_text], (col, text)
        else:
            assert text == csv_text, (col, text, csv_text)
        return
    if math.isnan(exact):
        assert text == DASH, (col, text)
        return
    if text.startswith("<"):
        bound, _ = shown_number(text[1:])
        assert 0 <= exact < bound, (col, text, csv_text)
        return
    value, unit = shown_number(text)
    if math.isinf(exact):
        assert value == exact, (col, text, csv_text)
        return
    assert abs(value - exact) <= unit / 2 * (1 + 1e-9) + 1e-12, (col, text, csv_text)


def test_shown_number_parser():
    assert shown_number("0.667") == (0.667, pytest.approx(0.001))
    assert shown_number("12") == (12.0, 1.0)
    assert shown_number("-0.25") == (-0.25, pytest.approx(0.01))
    assert shown_number("12.5 %") == (pytest.approx(0.125), pytest.approx(0.001))
    assert shown_number("1.23e+03") == (1230.0, pytest.approx(10.0))
    assert shown_number("∞") == (math.inf, 0.0)
    check_shown("p_value", "<0.001", "0.0002")
    check_shown("x", DASH, "nan")
    with pytest.raises(AssertionError):
        check_shown("success_rate", "0.667", "0.6680001")
    with pytest.raises(AssertionError):
        check_shown("success_rate", "0.667", "nan")


@pytest.fixture(scope="module")
def page_data(tmp_path_factory):
    base = tmp_path_factory.mktemp("browser")
    session = make_session(
        base / "s",
        # condition 2: no walks; 3: no trial; 4: no counterweight
        {1: ["s", "f", "s", TrialSpec(mcap="missing")], 2: ["a"], 4: ["s", "f"]},
        protocol=mixed_protocol(),
        order=[4, 1, 2, 1, 4, 1, 1],
    )
    files = make_report(
        session, ReportOptions(model_trials=20, cache_dir=base / "cache", show_progress=False)
    )
    external: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page()

            def guard(route):
                url = route.request.url
                if url.startswith(("file:", "data:")):
                    route.continue_()
                else:
                    external.append(url)
                    route.abort()

            page.route("**/*", guard)
            page.goto(files.index_html.resolve().as_uri(), wait_until="load")
            page.wait_for_function("() => Array.from(document.images).every(i => i.complete)")
            images = page.evaluate(IMAGES_JS)
            cells = page.evaluate(CELLS_JS)
            title = page.title()
        finally:
            browser.close()
    with files.conditions_csv.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return files, images, cells, rows, external, title


def test_every_image_loads(page_data):
    files, images, *_ = page_data
    names = [f.name for f in files.figures]
    assert len(images) == len(names) == 4 + len(GAIT_FIGURES)
    assert set(GAIT_FIGURES) <= set(names)
    assert any("the return map is left out" in w for w in files.warnings)
    for img, path in zip(images, files.figures, strict=True):
        assert img["complete"] and img["width"] > 0 and img["height"] > 0, img
        assert img["src"].startswith("data:image/png;base64")
        # the browser decoded the file's own image: its size is the PNG header's
        head = path.read_bytes()[16:24]
        size = int.from_bytes(head[:4], "big"), int.from_bytes(head[4:], "big")
        assert (img["width"], img["height"]) == size, path.name


def test_nothing_is_fetched(page_data):
    *_, external, title = page_data
    assert external == []
    assert title.startswith("walker-rig report")


def test_conditions_table_equals_the_csv(page_data):
    files, _, cells, rows, *_ = page_data
    assert len(cells) == len(rows) == 4
    labels = [c.shown_label for c in files.report.conditions]
    for shown, row, label in zip(cells, rows, labels, strict=True):
        cols = [c for c, *_ in shown]
        assert set(CONDITION_COLUMNS) <= set(cols)
        no_arm = float(row["m_c_kg"]) == 0.0
        for col, value, text, title in shown:
            assert value == row[col], col
            if col == "label":
                assert text == label
            elif no_arm and col in ("l_6_m", "theta_c_rad"):
                assert float(value) > 0 and text == DASH, (col, value, text)
                assert title.startswith("no counterweight (m_c = 0)"), title
            else:
                check_shown(col, text, row[col])
                assert title == "", (col, title)
    assert [{c: t for c, _, t, _ in r}["condition"] for r in cells] == ["1", "2", "3", "4"]
    # the conditions without a walk show dashes, not numbers
    for second in ({c: t for c, _, t, _ in cells[i]} for i in (1, 2)):
        assert second["trials"] == "0" and second["success_rate"] == DASH
    # the one without a counterweight says so instead of its protocol label's arm
    assert labels[3] == "m_c=0 (no counterweight)" != rows[3]["label"]
