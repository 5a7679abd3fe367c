"""index.html: one self-contained page (CSS inline, every PNG a base64 data URI, no script,
nothing fetched from the network), so it can be mailed or archived as a single file.

The conditions table has ``id="conditions"``; each of its cells carries ``data-col`` (the
conditions.csv column) and ``data-value`` (the cell's exact conditions.csv text), and shows
``rig.report.fmt.display_csv`` of it, with two exceptions that the pages make on purpose: the
label column shows the page's label (``rig.report.labels``), and a condition without a
counterweight shows "–" for l_6 and theta_c, its cells' ``title`` saying why (the CSV keeps
the numbers; see ``rig.report.tables``). Every other table shown from a CSV file (the model
verdicts, pooled, comparisons, claims, survival and trend tables: ``Table.csv_cells``) carries
``data-col`` and ``data-value`` the same way, its file's column and text.
"""

from __future__ import annotations

import base64
from html import escape
from pathlib import Path

from rig.report.build import Report
from rig.report.fmt import csv_text
from rig.report.plots import Figure
from rig.report.summary import header_facts
from rig.report.tables import Table, page_tables

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 1.5em auto;
       max-width: 1200px; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
dl.facts { display: grid; grid-template-columns: max-content 1fr; gap: 0.15em 1em; }
dl.facts dt { font-weight: 600; } dl.facts dd { margin: 0; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.4em 0; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.45em; }
th { background: #f1f3f5; text-align: center; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.disagree td { background: #fff0f0; }
#claims td:first-child, #claims th:first-child { min-width: 16em; }
p.note { font-size: 0.85em; color: #555; max-width: 60em; }
ul.warnings { background: #fff8e1; border: 1px solid #f0c36d; padding: 0.5em 2em; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #555; }
"""


def _cell(table: Table, row: dict, col) -> str:
    text = escape(table.text(row, col))
    text_cols = ("label", "fit", "formula", "status", "note", "outcome", "reason", "claim_what")
    num = col.key not in text_cols
    cls = ' class="num"' if num else ""
    if title := table.cell_title(row, col):
        cls += f' title="{escape(title, quote=True)}"'
    if table.csv_cells:
        value = escape(csv_text(row.get(col.key)), quote=True)
        return f'<td{cls} data-col="{escape(col.key)}" data-value="{value}">{text}</td>'
    return f"<td{cls}>{text}</td>"


def table_html(table: Table) -> str:
    head = "".join(f"<th>{escape(c.header)}</th>" for c in table.columns)
    body = []
    for row in table.rows:
        disagree = table.csv_cells and str(row.get("verdict", "")).startswith("differs")
        cls = ' class="disagree"' if disagree else ""
        cells = "".join(_cell(table, row, c) for c in table.columns)
        body.append(f"<tr{cls}>{cells}</tr>")
    note = f'<p class="note">{escape(table.note)}</p>' if table.note else ""
    return (
        f'<h2 id="h-{table.id}">{escape(table.title)}</h2>\n<div class="scroll">'
        f'<table id="{table.id}"><thead><tr>{head}</tr></thead>\n<tbody>\n'
        + "\n".join(body)
        + f"\n</tbody></table></div>\n{note}\n"
    )


def _img(out: Path, fig: Figure) -> str:
    data = base64.b64encode((out / fig.name).read_bytes()).decode("ascii")
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{escape(fig.title, quote=True)}">'
        f"<figcaption>{escape(fig.caption)}</figcaption></figure>\n"
    )


def render(report: Report, figures: list[Figure], out: Path, warnings: list[str]) -> str:
    """The page's HTML text."""
    facts = "".join(f"<dt>{escape(k)}</dt><dd>{escape(v)}</dd>" for k, v in header_facts(report))
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>walker-rig report: {escape(report.name)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>walker-rig report: {escape(report.name)}</h1>",
        f'<dl class="facts">{facts}</dl>',
    ]
    if warnings:
        items = "".join(f"<li>{escape(w)}</li>" for w in warnings)
        parts.append(f'<ul class="warnings" id="warnings">{items}</ul>')
    tables = page_tables(report)
    parts.append(table_html(tables[0]))
    parts.extend(_img(out, f) for f in figures[:1])
    for t in tables[1:-1]:
        parts.append(table_html(t))
    parts.append("<h2>Figures</h2>")
    parts.extend(_img(out, f) for f in figures[1:])
    parts.append(f"<details><summary>All trials</summary>{table_html(tables[-1])}</details>")
    parts.append(
        '<p class="note">Files: conditions.csv, pooled.csv, comparisons.csv, claims.csv, '
        "steady.csv, survival.csv, trend.csv (where a trend is shown) and trials.csv (full "
        "precision) next to this page; report.md references the same PNG files.</p>"
    )
    parts.append("</body></html>\n")
    return "\n".join(parts)


def write_html(report: Report, figures: list[Figure], out: Path, warnings: list[str]) -> Path:
    path = out / "index.html"
    path.write_text(render(report, figures, out, warnings), encoding="utf-8")
    return path
