"""What the commands share: one-line argument errors, range-checked numbers, the console,
the walker from --preset/--set, and the executor from --scheduler."""

from __future__ import annotations

import argparse
import sys

from rig.errors import EXIT_FAILURE, EXIT_USAGE, RigError
from rig.version import software_version


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (what is wrong, and where to look)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def number(kind: type, low: float | None = None, high: float | None = None, *,
            above: float | None = None):  # fmt: skip
    """An argparse type: a finite ``kind`` (int or float) within [low, high] (or > above)."""
    import math

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {kind.__name__ == 'int' and 'an integer' or 'a number'}"
            ) from None
        if isinstance(v, float) and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number")
        if above is not None and not v > above:
            raise argparse.ArgumentTypeError(f"{text} must be above {above:g}")
        if low is not None and v < low:
            raise argparse.ArgumentTypeError(f"{text} is below {low:g}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"{text} is above {high:g}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


class Version(argparse.Action):
    """--version, reading the installed version only when asked (it costs a tenth of a
    second of imports that every other command would pay)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"rig {software_version()}")
        parser.exit(0)


def console(**kw):
    """A rich console on stderr that never wraps a line it prints (a path or a command
    stays on one line, to copy), terminal or not."""
    from rich.console import Console

    return Console(stderr=True, soft_wrap=True, **kw)


def float_list(text: str) -> list[float]:
    """'0.05,0.1' or 'start:stop:step' (stop included) into floats."""
    try:
        if ":" in text:
            a, b, s = (float(x) for x in text.split(":"))
            n = int(round((b - a) / s)) + 1
            return [round(a + i * s, 12) for i in range(n)]
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a list of numbers (use 0.05,0.1 or 0:0.25:0.05)"
        ) from None


def walker_params(args):
    from drivers.settings import parse_items
    from sim_model.params import parse_value, preset

    try:
        p = preset(args.preset)
        items = parse_items(args.set or [], "--set")
        return p.replace(**{name: parse_value(name, value) for name, value in items})
    except (KeyError, ValueError) as e:
        msg = e.args[0] if e.args else str(e)
        raise RigError(f"bad parameter: {msg}", EXIT_USAGE) from None


#: The most Monte Carlo launches per condition a command takes (--trials, --model-trials).
MAX_MODEL_TRIALS = 1_000_000


def scheduler_address(text: str) -> str:
    """An argparse type: a Dask scheduler address, tcp://HOST:PORT."""
    from sim_model.executor import ExecutorError, check_address

    try:
        return check_address(text)
    except ExecutorError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


class Executing:
    """``with Executing(scheduler, workers) as ex``: the executor a command asked for
    (``--scheduler``, else DASK_SCHEDULER_ADDRESS, else the local pool), closed at the end;
    its failures (a scheduler out of reach, a worker without the project) as one line."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None) -> None:
        self.scheduler, self.workers = scheduler, workers
        self.executor = None

    def __enter__(self):
        from sim_model.executor import ExecutorError, make_executor

        try:
            self.executor = make_executor(self.scheduler, self.workers)
        except ExecutorError as e:
            raise RigError(str(e), EXIT_USAGE if e.usage else EXIT_FAILURE) from None
        return self.executor

    def __exit__(self, kind, value, tb) -> None:
        from sim_model.executor import ExecutorError

        self.executor.close()
        if isinstance(value, ExecutorError):
            raise RigError(str(value), EXIT_USAGE if value.usage else EXIT_FAILURE) from None


def read_protocol(path: str):
    """The protocol at ``path``, or None once its problems are printed, one per line on
    stderr (the caller exits 2)."""
    from rig.protocol import ProtocolError, load_protocol

    try:
        return load_protocol(path)
    except ProtocolError as e:
        for problem in e.problems:
            print(problem, file=sys.stderr)
        return None
