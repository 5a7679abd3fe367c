"""report.md: the same tables and figures as index.html, in Markdown (PNG files referenced
by relative path, so the folder renders on GitHub or in any Markdown viewer)."""

from __future__ import annotations

from pathlib import Path

from rig.report.build import Report
from rig.report.plots import Figure
from rig.report.summary import header_facts
from rig.report.tables import Table, page_tables


def _esc(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table_md(table: Table) -> str:
    head = "| " + " | ".join(_esc(c.header) for c in table.columns) + " |"
    rule = "|" + "|".join("---" for _ in table.columns) + "|"
    rows = [
        "| " + " | ".join(_esc(table.text(r, c)) for c in table.columns) + " |" for r in table.rows
    ]
    lines = [f"## {table.title}", "", head, rule, *rows, ""]
    if table.note:
        lines += [table.note, ""]
    return "\n".join(lines)


def _fig(f: Figure) -> str:
    return f"![{f.title}]({f.name})\n\n*{f.caption}*\n"


def render(report: Report, figures: list[Figure], warnings: list[str]) -> str:
    lines = [f"# walker-rig report: {report.name}", ""]
    lines += [f"- **{k}**: {_esc(v)}" for k, v in header_facts(report)]
    lines.append("")
    if warnings:
        lines += ["**Warnings**", ""] + [f"- {_esc(w)}" for w in warnings] + [""]
    tables = page_tables(report)
    lines.append(table_md(tables[0]))
    lines += [_fig(f) for f in figures[:1]]
    lines += [table_md(t) for t in tables[1:]]
    lines += ["## Figures", ""] + [_fig(f) for f in figures[1:]]
    return "\n".join(lines)


def write_markdown(report: Report, figures: list[Figure], out: Path, warnings: list[str]) -> Path:
    path = out / "report.md"
    path.write_text(render(report, figures, warnings), encoding="utf-8")
    return path
