"""index.html in a real browser (headless Chromium via playwright): every figure loads from
its data URI, nothing is fetched from the network, and the conditions table shows exactly
what conditions.csv holds (cells carry the CSV text as data-value; the shown text is
``rig.report.fmt.display_csv`` of it)."""

from __future__ import annotations

import csv
import shutil

import pytest

from rig.report import CONDITION_COLUMNS, ReportOptions, make_report
from rig.report.fmt import display_csv
from tests.rig.report_fixtures import TrialSpec, make_session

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
        [td.dataset.col, td.dataset.value, td.textContent]))"""
IMAGES_JS = """() => Array.from(document.images).map(i =>
    ({complete: i.complete, width: i.naturalWidth, src: i.src.slice(0, 22)}))"""


@pytest.fixture(scope="module")
def page_data(tmp_path_factory):
    base = tmp_path_factory.mktemp("browser")
    session = make_session(
        base / "s",
        {1: ["s", "f", "s", TrialSpec(mcap="missing")], 2: ["a"]},  # condition 2: no walks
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
    assert len(images) == len(files.figures) == 4
    for img in images:
        assert img["complete"] and img["width"] > 0, img
        assert img["src"].startswith("data:image/png;base64")


def test_nothing_is_fetched(page_data):
    *_, external, title = page_data
    assert external == []
    assert title.startswith("walker-rig report")


def test_conditions_table_equals_the_csv(page_data):
    _, _, cells, rows, *_ = page_data
    assert len(cells) == len(rows) == 2
    for shown, row in zip(cells, rows, strict=True):
        cols = [c for c, _, _ in shown]
        assert set(CONDITION_COLUMNS) <= set(cols)
        for col, value, text in shown:
            assert value == row[col], col
            assert text == display_csv(col, row[col]), col
    # the condition without a walk shows dashes, not numbers
    second = {c: t for c, _, t in cells[1]}
    assert second["trials"] == "0" and second["success_rate"] == "–"
