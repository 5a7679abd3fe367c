"""index.html in a real browser (headless Chromium via playwright): every figure loads from
its data URI, nothing is fetched from the network, and every table the page shows from a CSV
file (``CSV_TABLES``: one line per table) shows what its file holds: each cell carries its
column (data-col) and the CSV text (data-value), and the number shown in it, parsed back
here independently of ``rig.report.fmt``, is within half a display unit of the CSV's
full-precision value ("–" for nan), but for the page's deliberate departures
(``DEPARTURES``, each with its reason). The session's trials ran shuffled; the tables list
conditions 1, 2, 3, 4."""

from __future__ import annotations

import csv
import math
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass

import pytest

from rig.protocol import parse_protocol
from rig.report import CONDITION_COLUMNS, ReportOptions, make_report
from rig.report.fmt import display
from tests.rig.report_fixtures import MIXED, TrialSpec, make_session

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

#: {table id: its body's rows, each cell [data-col, data-value, text, title]} (null: no table;
#: a cell without data-col has null there, so no cell escapes the check).
CELLS_JS = """(ids) => Object.fromEntries(ids.map(id => {
    const t = document.getElementById(id);
    return [id, t && Array.from(t.querySelectorAll('tbody tr')).map(tr =>
        Array.from(tr.querySelectorAll('td')).map(td =>
            [td.dataset.col ?? null, td.dataset.value ?? null, td.textContent, td.title]))];
}))"""
#: {column header: its rendered width in px, the em in px} of a table.
WIDTHS_JS = """(id) => {
    const t = document.getElementById(id);
    const em = parseFloat(getComputedStyle(t.querySelector('td')).fontSize);
    return {em: em, cols: Array.from(t.querySelectorAll('thead th')).map(th =>
        [th.textContent, th.getBoundingClientRect().width])};
}"""
IMAGES_JS = """() => Array.from(document.images).map(i =>
    ({complete: i.complete, width: i.naturalWidth, height: i.naturalHeight,
      src: i.src.slice(0, 22)}))"""
#: The steady-gait figures (``rig.report.gait_plots``, ``rig.report.steady_plots``) this
#: session has: no return map, as the synthetic trials log no commands, so no heel strike's
#: state can be measured.
GAIT_FIGURES = ("phase_portrait.png", "speed_l6.png", "period_histogram.png", "strobe.png",
                "steady_box.png", "energy_steps.png")  # fmt: skip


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
    for steps in (191.3, 6595.6, 7543.6):  # the page's format of large step counts parses
        check_shown("walking_mfpt_ci_high", display("walking_mfpt_ci_high", steps), repr(steps))
    check_shown("x", DASH, "nan")
    with pytest.raises(AssertionError):
        check_shown("success_rate", "0.667", "0.6680001")
    with pytest.raises(AssertionError):
        check_shown("success_rate", "0.667", "nan")


@dataclass(frozen=True)
class CsvTable:
    """A page table and the CSV file it shows: the file's rows that ``on_page`` keeps are
    the table's rows, in the file's order."""

    id: str
    csv: str
    on_page: Callable[[dict[str, str]], bool] = lambda row: True


#: The trend fits the page leaves out (named in its note instead): not identifiable.
NOT_IDENTIFIABLE = ("empty", "single_value", "rank_deficient")
#: Every table the page shows from a CSV file; a new one is checked by adding its line.
CSV_TABLES = (
    CsvTable("conditions", "conditions.csv"),
    CsvTable("vs_model", "conditions.csv"),
    CsvTable("pooled", "pooled.csv"),
    CsvTable("comparisons", "comparisons.csv"),
    CsvTable("claims", "claims.csv"),
    CsvTable("survival", "conditions.csv"),
    # the slopes only: trend.csv adds the intercepts and the fits the design cannot make
    CsvTable("trend", "trend.csv",
             lambda r: r["term"] != "intercept" and r["status"] not in NOT_IDENTIFIABLE),
    CsvTable("gait", "steady.csv"),
    CsvTable("outcomes", "conditions.csv"),
    CsvTable("trials", "trials.csv"),
)  # fmt: skip
NO_ARM = "no counterweight (m_c = 0)"
ALTERNATIVE = {"two-sided": "a ≠ b", "greater": "a > b", "less": "a < b"}


def _label(text, title, row, col, labels) -> bool:
    """The page's label (rig.report.labels) for the CSV's protocol label: a condition
    without a counterweight is not named by its preset's meaningless arm."""
    assert text == labels[int(row["condition"])], (text, row["label"])
    return True


def _no_arm(text, title, row, col, labels) -> bool:
    """No counterweight: "–" for l_6 and theta_c (the title says why); the CSV keeps the
    numbers the model ran with. Elsewhere a plain number."""
    if float(row["m_c_kg"]) != 0.0:
        return False
    assert text == DASH and title.startswith(NO_ARM), (text, title)
    return True


def _count_of(total: str) -> Callable:
    """The count with what it is out of ("k / n"), the CSV's two columns."""

    def check(text, title, row, col, labels) -> bool:
        assert text == f"{row[col]} / {row[total]}", (col, text)
        return True

    return check


def _alternative(text, title, row, col, labels) -> bool:
    """The hypothesis in symbols, for the CSV's word."""
    assert text == ALTERNATIVE[row["alternative"]], text
    return True


def _paper_trend(text, title, row, col, labels) -> bool:
    """A trend claim's paper value is its sign (+1, -1), shown in words."""
    if row["claim_kind"] != "trend":
        return False
    assert text == ("rises" if float(row["paper_value"]) > 0 else "falls"), text
    return True


def _steps_share(text, title, row, col, labels) -> bool:
    """A steps claim's rig value shows its count too: "k/n = share"."""
    if row["claim_kind"] != "steps":
        return False
    counts, _, share = text.partition(" = ")
    assert counts == f"{row['rig_past_steps']}/{row['rig_trials']}", text
    check_shown("rig_value", share, row["rig_value"])
    return True


def _claim_what(text, title, row, col, labels) -> bool:
    """The claim in words; its id in the cell's title."""
    assert text == row["claim_what"] and title == row["claim_id"], (text, title)
    return True


def _term(text, title, row, col, labels) -> bool:
    """The slope's variable with its unit (trend.csv: term, estimate_unit)."""
    name, _, unit = text.partition(" [")
    assert name.replace("·", "*") == row["term"] and unit.endswith("]"), text
    assert row["estimate_unit"] == "log-odds/" + unit[:-1].removeprefix("1/"), text
    return True


#: (table id or None for every table, CSV column) -> its check; returns False where the
#: cell is a plain one after all (then checked as every other cell is).
DEPARTURES: dict[tuple[str | None, str], Callable] = {
    (None, "label"): _label,
    (None, "l_6_m"): _no_arm,
    (None, "theta_c_rad"): _no_arm,
    ("survival", "launch_falls"): _count_of("launch_trials"),
    ("survival", "walking_falls"): _count_of("walking_steps_at_risk"),
    ("comparisons", "alternative"): _alternative,
    ("claims", "claim_what"): _claim_what,
    ("claims", "paper_value"): _paper_trend,
    ("claims", "rig_value"): _steps_share,
    ("trend", "term"): _term,
}


def _steady_count(group: str) -> Callable:
    """The gait table's "trials / steps" of the successes' steady steps or the falls'."""
    n_trials = "successes" if group == "steady" else "falls"

    def check(text, title, row, col, labels) -> bool:
        assert text == f"{row[n_trials]} / {row[f'{group}_period_steps']}", (col, text)
        return True

    return check


def _steady_interval(quantity: str) -> Callable:
    """The gait table's "low–high" t interval: steady.csv's ci_low and ci_high."""

    def check(text, title, row, col, labels) -> bool:
        low, high = (row[k] for k in row if k.startswith(f"steady_{quantity}_ci_"))
        if text == DASH:
            assert not (math.isfinite(float(low)) and math.isfinite(float(high))), text
            return True
        a, _, b = text.partition("–")
        check_shown(col, a, low)
        check_shown(col, b, high)
        return True

    return check


def _no_success(text, title, row, col, labels) -> bool:
    """A condition without steady steps shows "–" and says why (not its falls' value)."""
    if row["steady_period_steps"] != "0":
        return False
    assert text == DASH, (col, text)
    titled = "_mean" in col and "specific_resistance" not in col  # the four shown gait means
    why = "the falls' steps are not a gait"
    assert title.endswith(why) if titled else title == "", (col, title)
    return True


DEPARTURES.update({
    ("gait", "steady_trials_steps"): _steady_count("steady"),
    ("gait", "falls_trials_steps"): _steady_count("falls"),
    **{("gait", f"_ci_{q}"): _steady_interval(name) for q, name in (
        ("speed_m_s", "speed"), ("stride_m", "stride"), ("period_s", "period"),
        ("energy_per_step_j", "energy_per_step"))},
})  # fmt: skip


def check_table(spec: CsvTable, cells: list, rows: list[dict[str, str]], labels) -> int:
    """Every cell of a page table against its CSV row; the number of cells checked. A cell
    the page computes from several columns (``DEPARTURES`` only) need not name one."""
    shown = [r for r in rows if spec.on_page(r)]
    assert len(cells) == len(shown), (spec.id, len(cells), len(shown))
    checked = 0
    for page_row, row in zip(cells, shown, strict=True):
        for col, value, text, title in page_row:
            assert col is not None, (spec.id, text)  # every cell names its CSV column
            check = DEPARTURES.get((spec.id, col)) or DEPARTURES.get((None, col))
            if col.startswith("_") or col.endswith("_trials_steps"):
                assert check is not None, (spec.id, col)  # computed: only as a departure
                assert check(text, title, row, col, labels), (spec.id, col)
                checked += 1
                continue
            assert col in row, (spec.id, col)
            assert value == row[col], (spec.id, col, value, row[col])
            if check is None and spec.id == "gait" and col.startswith("steady_"):
                check = _no_success
            if check is None or not check(text, title, row, col, labels):
                check_shown(col, text, row[col])
                assert title == "", (spec.id, col, title)
            checked += 1
    return checked


#: ``MIXED`` with l_6 compared within 0.1 kg (conditions 1 and 2): a comparisons table.
COMPARED = MIXED + "compare:\n  trends:\n    - {vary: l_6, reference: lowest}\n"


@pytest.fixture(scope="module")
def page_data(tmp_path_factory):
    base = tmp_path_factory.mktemp("browser")
    session = make_session(
        base / "s",
        # condition 2: an abort among its walks; 3: no trial; 4: no counterweight
        {1: ["s", "f", "s", TrialSpec(mcap="missing")], 2: ["a", "f", "s", "f"],
         4: ["s", "f"]},
        protocol=parse_protocol(COMPARED, file="compared.yaml"),
        order=[4, 1, 2, 1, 2, 4, 1, 2, 1, 2],
    )  # fmt: skip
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
            cells = page.evaluate(CELLS_JS, [t.id for t in CSV_TABLES])
            widths = page.evaluate(WIDTHS_JS, "claims")
            title = page.title()
        finally:
            browser.close()
    rows = {}
    for name in {t.csv for t in CSV_TABLES}:
        with (files.out / name).open(newline="", encoding="utf-8") as f:
            rows[name] = list(csv.DictReader(f))
    return files, images, cells, rows, widths, external, title


def test_every_image_loads(page_data):
    files, images, *_ = page_data
    names = [f.name for f in files.figures]
    # every figure the report wrote is on the page (the steady gait's too, whatever they are)
    assert len(images) == len(names) >= 4 + len(GAIT_FIGURES)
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


def _labels(files) -> dict[int, str]:
    return {c.index: c.shown_label for c in files.report.conditions}


@pytest.mark.parametrize("spec", CSV_TABLES, ids=[t.id for t in CSV_TABLES])
def test_every_number_shown_is_its_csv_value(page_data, spec):
    """Each table's cells against its file, every row and column; none of them empty."""
    files, _, cells, rows, *_ = page_data
    assert cells[spec.id], f"the page shows no {spec.id} table: the session must make one"
    n = check_table(spec, cells[spec.id], rows[spec.csv], _labels(files))
    assert n >= 2 * len(cells[spec.id])


def test_a_wrong_number_is_caught(page_data):
    """The check is not vacuous: one shown number off by a display unit fails it, in every
    table (the first numeric cell that is not a departure)."""
    files, _, cells, rows, *_ = page_data
    for spec in CSV_TABLES:
        page = [list(map(list, r)) for r in cells[spec.id]]
        shown = [r for r in rows[spec.csv] if spec.on_page(r)]
        numeric = [c for r, row in zip(page, shown, strict=True) for c in r
                   if (spec.id, c[0]) not in DEPARTURES and (None, c[0]) not in DEPARTURES
                   and NUMBER.match(c[2])]  # fmt: skip
        cell = next((c for c in numeric if "." in c[2]), numeric[0])  # a count if no decimal
        value, unit = shown_number(cell[2])
        decimals = len(cell[2].partition(".")[2].partition("e")[0])
        cell[2] = f"{value + unit:.{decimals}f}" if "e" not in cell[2] else cell[2] + "1"
        with pytest.raises(AssertionError):
            check_table(spec, page, rows[spec.csv], _labels(files))


def test_the_claim_column_is_not_one_word_a_line(page_data):
    """The claims table is wider than the page: its claim column, the one the eye reads,
    keeps a readable width instead of wrapping word by word (html.CSS)."""
    *_, widths, _, _ = page_data
    (header, width), *_ = widths["cols"]
    assert header == "claim"
    assert width >= 15 * widths["em"], widths


def test_trend_csv_holds_what_the_page_leaves_out(page_data):
    """trend.csv: the intercepts and the fits the design cannot make (not on the page) are
    there, with why: the pooled fits see one mass (0.05 kg has no trial, so no fit)."""
    files, _, cells, rows, *_ = page_data
    trend = rows["trend.csv"]
    assert [r["fit"] for r in trend] == ["m_c = 0.1 kg"] * 2 + ["pooled"] * 3 + [
        "pooled + moment"] * 4  # fmt: skip
    assert {r["term"] for r in trend if r["fit"] == "m_c = 0.1 kg"} == {"intercept", "l_6"}
    gone = {r["fit"]: r["note"] for r in trend if r["status"] in NOT_IDENTIFIABLE}
    assert set(gone) == {"pooled", "pooled + moment"}
    assert gone["pooled"].startswith("single_value: m_c takes a single value (0.1)")
    assert all(r["estimate"] == "nan" for r in trend if r["fit"] in gone)
    assert "Not identifiable from this design, so not shown: pooled (m_c takes" in (
        files.index_html.read_text(encoding="utf-8"))  # fmt: skip


def test_conditions_table_equals_the_csv(page_data):
    files, _, cells, all_rows, *_ = page_data
    cells, rows = cells["conditions"], all_rows["conditions.csv"]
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
    # the condition without a walk shows dashes, not numbers
    third = {c: t for c, _, t, _ in cells[2]}
    assert third["trials"] == "0" and third["success_rate"] == DASH
    # the one without a counterweight says so instead of its protocol label's arm
    assert labels[3] == "m_c=0 (no counterweight)" != rows[3]["label"]


def test_survival_csv_is_the_kaplan_meier_of_the_trials(page_data):
    """survival.csv, from the trials themselves: at risk, falls and censored per whole step
    add up, S(k) is the product of (1 - falls / at risk), the model's S stops at its cap,
    and the launch and per-step hazard stay in conditions.csv (not repeated here)."""
    files, *_ = page_data
    with (files.out / "survival.csv").open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert "launch_fail_p" not in rows[0] and "step_hazard" not in rows[0]
    min_steps = files.report.protocol.success.min_steps
    for c in files.report.conditions:
        mine = [r for r in rows if int(r["condition"]) == c.index]
        done = [t.row for t in files.report.trials if t.row.condition == c.index and t.finished]
        assert [int(r["step"]) for r in mine] == list(range(len(mine)))
        s = 1.0
        for k, r in enumerate(mine):
            at_risk, falls, cens = int(r["at_risk"]), int(r["falls"]), int(r["censored"])
            if not done:  # no trial: the model's curve alone
                assert at_risk == 0 and r["survival"] == "nan"
                continue
            if k + 1 < len(mine) and mine[k + 1]["survival"] != "nan":
                assert int(mine[k + 1]["at_risk"]) == at_risk - falls - cens
            assert falls == sum(t.reason not in ("track_end", "max_steps") and t.steps + 1 == k
                                for t in done)  # fmt: skip
            s *= 1 - falls / at_risk if at_risk else 1.0
            assert float(r["survival"]) == pytest.approx(s)
            assert float(r["band_low"]) <= s <= float(r["band_high"])
        model = [r["model_survival"] for r in mine]
        assert model[0] == "1.0" and all(m == "nan" for m in model[min_steps + 1 :])
        assert sum(int(r["censored"]) + int(r["falls"]) for r in mine) == len(done)
