"""Screenshots of a report's sections for the docs: opens each SESSION_DIR/report/index.html
in headless Chromium (Debian's, through playwright) at 100 % zoom and saves one PNG per
section (a table with its title and note, or a figure with its caption).

    .venv/bin/python docs/screenshots.py SESSION_DIR [SESSION_DIR ...] --out docs/

The first session's files are report_<section>.png, a later one's
report_<protocol name>_<section>.png. A wide table is shown whole (the page's horizontal
scroll turned off for the shot) rather than cut at the window's edge. Each PNG is reduced
to a 256-colour palette when that keeps it under ``--max-kb`` (text and flat table colours
survive it); the script says which sections a session does not have.
"""

from __future__ import annotations

import argparse
import io
import shutil
import sys
from pathlib import Path

import yaml
from PIL import Image
from playwright.sync_api import sync_playwright

WIDTH_PX = 1200
#: section name -> what it is on the page: a table's id, or a figure's title (its img alt).
SECTIONS = {
    "claims": ("table", "claims"),
    "comparisons": ("table", "comparisons"),
    "verdicts": ("table", "vs_model"),
    "conditions": ("table", "conditions"),
    "survival": ("table", "survival"),
    "trend": ("table", "trend"),
    "gait": ("table", "gait"),
    "figure_success": ("figure", "Success rate"),
    "figure_survival": ("figure", "Steps reached"),
}
DEFAULT = "claims,comparisons,verdicts,trend,figure_success,figure_survival"
#: Shown whole: no scroll box, no page width limit (so the clip holds every column).
UNCLIPPED = ".scroll { overflow: visible !important; } body { max-width: none !important; }"
#: The union of a table's title, the table and its note, in page coordinates (null: none).
TABLE_BOX_JS = """(id) => {
    const t = document.getElementById(id);
    if (!t) return null;
    const parts = [document.getElementById('h-' + id), t, t.parentElement.nextElementSibling];
    const r = parts.filter(e => e).map(e => e.getBoundingClientRect());
    const x0 = Math.min(...r.map(b => b.left)), y0 = Math.min(...r.map(b => b.top));
    const x1 = Math.max(...r.map(b => b.right)), y1 = Math.max(...r.map(b => b.bottom));
    return {x: x0 + scrollX - 8, y: y0 + scrollY - 4, width: x1 - x0 + 16, height: y1 - y0 + 8};
}"""
FIGURE_BOX_JS = """(title) => {
    const img = Array.from(document.images).find(i => i.alt === title);
    if (!img) return null;
    const b = img.closest('figure').getBoundingClientRect();
    return {x: b.left + scrollX - 8, y: b.top + scrollY - 4, width: b.width + 16,
            height: b.height + 8};
}"""


def shrink(png: bytes, max_kb: float) -> bytes:
    """The PNG optimised; as a 256-colour palette image if that is what keeps it small."""
    image = Image.open(io.BytesIO(png)).convert("RGB")
    for candidate in (image, image.quantize(colors=256, method=Image.Quantize.MEDIANCUT)):
        buf = io.BytesIO()
        candidate.save(buf, "PNG", optimize=True)
        if buf.tell() <= max_kb * 1024:
            return buf.getvalue()
    return buf.getvalue()  # the palette one: the smallest there is


def protocol_name(session: Path) -> str:
    meta = yaml.safe_load((session / "session.yaml").read_text(encoding="utf-8")) or {}
    return str((meta.get("protocol") or {}).get("name") or session.name)


def shoot(page, index_html: Path, sections: list[str]) -> dict[str, bytes]:
    """{section: PNG} for the sections the page has."""
    page.goto(index_html.resolve().as_uri(), wait_until="load")
    page.wait_for_function("() => Array.from(document.images).every(i => i.complete)")
    page.add_style_tag(content=UNCLIPPED)
    shots = {}
    for name in sections:
        kind, key = SECTIONS[name]
        box = page.evaluate(TABLE_BOX_JS if kind == "table" else FIGURE_BOX_JS, key)
        if box:
            box = {**box, "x": max(0.0, box["x"]), "y": max(0.0, box["y"])}
            shots[name] = page.screenshot(clip=box, full_page=True)
    return shots


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sessions", nargs="+", type=Path, metavar="SESSION_DIR")
    ap.add_argument("--out", type=Path, default=Path("docs"))
    ap.add_argument("--sections", default=DEFAULT, help=f"from: {', '.join(SECTIONS)}")
    ap.add_argument("--max-kb", type=float, default=300.0)
    ap.add_argument("--chromium", default=shutil.which("chromium"))
    args = ap.parse_args(argv)
    sections = [s for s in args.sections.split(",") if s]
    if unknown := [s for s in sections if s not in SECTIONS]:
        ap.error(f"--sections: unknown {', '.join(unknown)}; use {', '.join(SECTIONS)}")
    if not args.chromium:
        ap.error("no chromium on PATH (apt install chromium) and no --chromium")
    args.out.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=args.chromium,
                                    args=["--no-sandbox", "--disable-gpu"])  # fmt: skip
        try:
            page = browser.new_page(viewport={"width": WIDTH_PX, "height": 900})
            for i, session in enumerate(args.sessions):
                index = session / "report" / "index.html"
                if not index.is_file():
                    print(f"{session}: no report/index.html: run `rig report {session}`")
                    return 2
                shots = shoot(page, index, sections)
                prefix = "report_" if i == 0 else f"report_{protocol_name(session)}_"
                for name, png in shots.items():
                    path = args.out / f"{prefix}{name}.png"
                    path.write_bytes(shrink(png, args.max_kb))
                    w, h = Image.open(path).size
                    print(f"{path}: {w} x {h} px, {path.stat().st_size / 1024:.0f} KB")
                if missing := [s for s in sections if s not in shots]:
                    print(f"{session}: no {', '.join(missing)} on its page")
        finally:
            browser.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
