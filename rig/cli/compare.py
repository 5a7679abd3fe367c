"""``rig compare``: one report across sessions, conditions matched by parameters
(``rig.report.across``)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rig.errors import RigError


def add_compare_parser(sub) -> None:
    """The ``compare`` subcommand's arguments."""
    cp = sub.add_parser(
        "compare",
        help="sessions side by side: each condition's success rate per session, each later "
        "session against the first",
    )
    cp.add_argument(
        "sessions", metavar="SESSION_DIR", nargs="+", help="two or more; the first is the reference"
    )
    cp.add_argument(
        "-o", "--out", metavar="DIR",
        help="output folder (default: compare-<time> beside the first session)",
    )  # fmt: skip
    cp.set_defaults(func=cmd_compare)


def cmd_compare(args) -> int:
    """Write the comparison; print its warnings and the index's path."""
    from rig.report.across import write_across
    from rig.report.build import ReportError

    dirs = [Path(d) for d in args.sessions]
    out = Path(args.out) if args.out else dirs[0].parent / time.strftime("compare-%Y%m%d-%H%M%S")
    try:
        files = write_across(dirs, out)
    except ReportError as e:
        raise RigError(str(e), e.status) from None
    for w in files.across.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(files.index_html)
    return 0
