"""``rig report``: a finished (or running) session against the model's predictions.

``make_report(session_dir, options)`` reads the session, predicts every condition (cached),
computes the statistics and writes SESSION/report/ (or ``options.out``): index.html
(self-contained), report.md, conditions.csv, comparisons.csv, pooled.csv, trials.csv (enriched) and
the PNG figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rig.report.build import Report, ReportError, ReportOptions, build_report
from rig.report.csvfiles import (
    COMPARISON_COLUMNS,
    CONDITION_COLUMNS,
    write_comparisons_csv,
    write_csvs,
)
from rig.report.html import write_html
from rig.report.markdown import write_markdown
from rig.report.plots import write_plots


@dataclass(frozen=True)
class ReportFiles:
    """What ``make_report`` wrote."""

    out: Path
    index_html: Path
    report_md: Path
    conditions_csv: Path
    trials_csv: Path
    figures: tuple[Path, ...]
    warnings: tuple[str, ...]
    report: Report
    comparisons_csv: Path | None = None


def make_report(session_dir: Path, options: ReportOptions | None = None) -> ReportFiles:
    """Build the report and write every output file."""
    options = options or ReportOptions()
    report = build_report(Path(session_dir), options)
    out = Path(options.out) if options.out else report.session.dir / "report"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ReportError(f"cannot create {out}: {e.strerror}; choose another --out") from None
    cond, trials = write_csvs(report, out)
    comparisons = write_comparisons_csv(report, out)
    figures, notes = write_plots(report, out)
    warnings = [*report.warnings, *notes]
    html = write_html(report, figures, out, warnings)
    md = write_markdown(report, figures, out, warnings)
    return ReportFiles(
        out=out,
        index_html=html,
        report_md=md,
        conditions_csv=cond,
        trials_csv=trials,
        figures=tuple(out / f.name for f in figures),
        warnings=tuple(warnings),
        report=report,
        comparisons_csv=comparisons,
    )


__all__ = [
    "COMPARISON_COLUMNS",
    "CONDITION_COLUMNS",
    "Report",
    "ReportError",
    "ReportFiles",
    "ReportOptions",
    "build_report",
    "make_report",
]
