"""The ``rig`` command line.

Each subcommand is a small function taking parsed arguments (``rig.cli.model`` for the
model's, ``rig.cli.session`` for the robot's and its sessions'; ``rig.cli.parser`` holds
the argument table); failures raise ``RigError`` with a one-line message saying what went
wrong and what to do, which ``main`` prints and turns into a non-zero exit status.
"""

from __future__ import annotations

import sys

from rig.cli.parser import build_parser
from rig.errors import EXIT_INTERRUPTED, RigError


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except RigError as e:
        print(f"rig {args.command}: error: {e}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt:
        print(f"rig {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


__all__ = ["build_parser", "main"]
