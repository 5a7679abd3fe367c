"""``rig export``: a session's tables as Parquet or CSV files (``rig.export``)."""

from __future__ import annotations

import sys
from pathlib import Path

from rig.cli.common import console
from rig.errors import EXIT_USAGE, RigError

#: ``rig.export``'s FORMATS and DEFAULT_DIR, written out: every ``rig`` command builds the
#: parser, and importing ``rig.export`` (pyarrow, the report) would cost each of them
#: a second (a test checks that they agree).
FORMATS = ("parquet", "csv")
DEFAULT_DIR = "export"


def add_export_parser(sub) -> None:
    """The ``export`` subcommand's arguments."""
    ex = sub.add_parser(
        "export",
        help="a session as tidy tables (trials, steps, heel strikes, time series) for "
        "pandas and polars",
    )
    ex.add_argument("session", metavar="SESSION_DIR", help="e.g. logs/20261213-142501-demo")
    ex.add_argument(
        "--format", choices=FORMATS, default="parquet", help="file format (default parquet)"
    )
    ex.add_argument(
        "-o", "--out", metavar="DIR", help=f"output folder (default SESSION_DIR/{DEFAULT_DIR})"
    )
    ex.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    """Write the session's tables; a trial file that cannot be read is a warning (its row
    stays in trials), and the export fails only when no trial's data could be read."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from rig.export import ExportError, export_session
    from rig.session import SessionError

    err = console()
    columns = (TextColumn("exporting"), BarColumn(), MofNCompleteColumn(), TextColumn("trials"))
    progress = Progress(*columns, console=err, transient=True)
    task = progress.add_task("export", total=None)
    try:
        with progress:
            result = export_session(
                Path(args.session),
                args.format,
                Path(args.out) if args.out else None,
                progress=lambda done, total: progress.update(task, completed=done, total=total),
            )
    except SessionError as e:
        raise RigError(str(e), EXIT_USAGE) from None
    except ExportError as e:
        raise RigError(str(e), e.exit_status) from None
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    skipped = len(result.warnings)
    counts = ", ".join(f"{name} {n}" for name, n in result.rows.items())
    note = f"; {skipped} trial file{'s' if skipped != 1 else ''} skipped (see warnings)"
    err.print(
        f"exported {result.trials_read} trial{'s' if result.trials_read != 1 else ''}"
        f"{note if skipped else ''} in {result.seconds:.1f} s: {counts} rows"
    )
    print(result.out)
    return 0
