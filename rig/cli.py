"""The ``rig`` command line.

Each subcommand is a small function taking parsed arguments; failures raise
``RigError`` with a one-line message saying what went wrong and what to do,
which ``main`` prints and turns into a non-zero exit status.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rig.errors import EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_USAGE, RigError
from rig.version import software_version


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (what is wrong, and where to look)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(kind: type, low: float | None = None, high: float | None = None, *,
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


class _Version(argparse.Action):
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


def _float_list(text: str) -> list[float]:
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


def _params(args):
    from drivers.settings import parse_items
    from sim_model.params import parse_value, preset

    try:
        p = preset(args.preset)
        items = parse_items(args.set or [], "--set")
        return p.replace(**{name: parse_value(name, value) for name, value in items})
    except (KeyError, ValueError) as e:
        msg = e.args[0] if e.args else str(e)
        raise RigError(f"bad parameter: {msg}", EXIT_USAGE) from None


def cmd_sim(args) -> int:
    from rich.console import Console

    from sim_model.gait import NoGaitError, find_limit_cycle

    params = _params(args)
    try:
        # the first run on a machine compiles the model (about 30 s); say so
        with console().status(f"{args.preset}: finding the limit cycle"):
            lc = find_limit_cycle(params, walk_steps=args.steps)
    except NoGaitError as e:
        out = {"preset": args.preset, "walks": False, "failure": e.reason, "detail": str(e)}
        if args.json:
            print(json.dumps(out))
        else:
            print(f"{args.preset}: no gait: {e}")
        return EXIT_FAILURE
    summary = {"preset": args.preset, "walks": True, **lc.summary()}
    if args.json:
        print(json.dumps(summary, default=float))
        return 0
    from rich.table import Table

    t = Table(title=f"{args.preset}: steady gait", show_header=False)
    g = lc.gait
    rows = [
        ("walking speed", f"{g.speed_m_s:.4f} m/s"),
        ("step period", f"{g.step_period_s:.4f} s"),
        ("step length", f"{g.step_length_m:.4f} m"),
        ("restored energy (net work)", f"{g.restored_energy_j:.4f} J/step"),
        ("absolute actuator work", f"{g.restored_energy_abs_j:.4f} J/step"),
        ("heel-strike loss", f"{g.impact_loss_j:.4f} J/step"),
        (
            "specific resistance (net / abs)",
            f"{g.specific_resistance:.4f} / {g.specific_resistance_abs:.4f}",
        ),
        ("peak actuator force", f"{g.peak_force_n:.1f} N"),
        ("stable", f"{lc.stable} (max |eig| {lc.eigenvalues_abs[0]:.4f})"),
        ("|eigenvalues|", ", ".join(f"{v:.3g}" for v in lc.eigenvalues_abs)),
    ]
    for k, v in rows:
        t.add_row(k, v)
    Console().print(t)
    return 0


def cmd_sweep(args) -> int:
    from rich.progress import Progress

    from rig.report.sweep_plot import plot_sweep
    from sim_model.sweep import sweep_l6, trend_sign

    params = _params(args)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RigError(f"cannot create {out}: {e.strerror}; choose another --out") from None
    import csv
    import dataclasses

    all_points = []
    with Progress(transient=True) as bar:
        task = bar.add_task("sweeping", total=len(args.theta_c) * len(args.m_c))
        for th in args.theta_c:
            pts = sweep_l6(
                args.m_c,
                args.l6,
                th,
                base=params,
                workers=args.workers,
                progress=lambda i, n: bar.advance(task),
            )
            all_points.extend(pts)
            png = out / f"sweep_theta_c_{th:+.2f}.png"
            plot_sweep(
                pts,
                png,
                title=f"theta_c = {th:.2f} rad, A = {params.A_m} m, T_set = {params.T_set_s} s",
            )
            print(f"theta_c {th:+.2f}: wrote {png}")
            for m in args.m_c:
                br = [p for p in pts if p.m_c_kg == m]
                signs = [
                    trend_sign(br, f)
                    for f in ("speed_m_s", "restored_energy_j", "specific_resistance")
                ]
                print(
                    f"  m_c {m:.3f} kg: d/dl_6 speed {signs[0]}, energy {signs[1]}, SR {signs[2]}"
                )
    csv_path = out / "sweep.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=[fl.name for fl in dataclasses.fields(all_points[0])])
        w.writeheader()
        for p in all_points:
            w.writerow(dataclasses.asdict(p))
    print(f"wrote {csv_path}")
    return 0


def cmd_validate(args) -> int:
    """Check a protocol file; print one summary line, or every problem (exit 2). Writes nothing."""
    from rig.protocol import ProtocolError, load_protocol

    try:
        protocol = load_protocol(args.protocol)
    except ProtocolError as e:
        for problem in e.problems:
            print(problem, file=sys.stderr)
        return EXIT_USAGE
    for w in protocol.warnings():
        print(f"{args.protocol}: warning: {w}", file=sys.stderr)
    print(f"{args.protocol}: ok: {protocol.summary()}")
    return 0


def cmd_virtual_board(args) -> int:
    """The virtual robot out of process (``drivers.virtual.serve``)."""
    from drivers.virtual.serve import ServeError, VirtualBoardOptions, run_virtual_board

    options = VirtualBoardOptions(
        params=_params(args), preset=args.preset, seed=args.seed, strict=args.strict,
        inject=tuple(args.inject or ()), realism=tuple(args.realism or ()),
        launch_spread=args.launch_spread,
    )  # fmt: skip
    try:
        return run_virtual_board(options)
    except ValueError as e:
        raise RigError(str(e), EXIT_USAGE) from None
    except ServeError as e:
        raise RigError(str(e)) from None


def cmd_run(args) -> int:
    """Run a protocol on the robot (or the virtual robot), trial by trial, recording all."""
    import dataclasses
    import time
    import zlib

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from rig.backends import BackendError, make_backend
    from rig.live import LiveDashboard, from_args
    from rig.live.sinks import SinkError
    from rig.protocol import ProtocolError, load_protocol
    from rig.runner import Operator, RunnerError, SessionRunner, resume_protocol
    from rig.session import SessionError, SessionWriter, new_session_dir

    err = console()
    try:
        if args.resume:
            session_dir = Path(args.resume)
            protocol, meta = resume_protocol(session_dir)
            if args.protocol:
                given = load_protocol(args.protocol)
                if given.resolved() | {"source": None} != protocol.resolved() | {"source": None}:
                    raise RigError(
                        f"{args.protocol} differs from the protocol of {session_dir}; "
                        "resume without a protocol file (the session's own is used)",
                        EXIT_USAGE,
                    )
            backend_name = args.backend or meta.get("backend", "virtual")
            channel = args.channel or meta.get("channel")
        else:
            if not args.protocol:
                raise RigError("rig run needs a PROTOCOL file (or --resume DIR)", EXIT_USAGE)
            protocol = load_protocol(args.protocol)
            if args.seed is not None:
                protocol = dataclasses.replace(protocol, seed=args.seed)
            backend_name = args.backend or "virtual"
            channel = args.channel
            session_dir = None
        sinks = from_args(args)
    except ProtocolError as e:
        print(str(e), file=sys.stderr)
        return EXIT_USAGE
    except (SessionError, RunnerError, SinkError) as e:
        raise RigError(str(e), EXIT_USAGE) from None
    from rig.backends import check_backend, default_silence_s, is_pseudo_terminal

    check_backend(backend_name, channel)
    if backend_name != "virtual" and not args.yes and not sys.stdin.isatty():
        raise RigError(
            "a real robot needs an operator at the terminal to answer the prompts "
            "(or --yes if you are watching it)",
            EXIT_USAGE,
        )
    writer = None
    if session_dir is not None:  # one writer per session: before anything is opened
        try:
            writer = SessionWriter(session_dir)
        except SessionError as e:
            raise RigError(str(e), EXIT_USAGE) from None
        if writer.stale_lock:
            err.print(f"took over the lock of {session_dir} from {writer.stale_lock} (gone)")
    try:
        dash = LiveDashboard(sinks, track_length_m=protocol.success.track_length_m)
    except SinkError as e:
        raise RigError(str(e), EXIT_USAGE) from None
    board_session = zlib.crc32(f"{protocol.name}:{time.time_ns()}".encode())
    silence_s = (
        args.silence_ms / 1e3
        if args.silence_ms is not None
        else default_silence_s(backend_name, channel)
    )
    if args.silence_ms is None and is_pseudo_terminal(channel):
        err.print(
            f"{channel} is a pseudo-terminal: a simulated board (rig virtual-board), not an "
            f"adapter; silence limits {silence_s * 1e3:g}/{3 * silence_s * 1e3:g} ms "
            "(--silence-ms 50 for the design's)"
        )
    try:
        backend = make_backend(
            protocol, backend_name, channel, args.bitrate, board_session, silence_s
        )
    except BackendError:
        dash.close()
        if writer is not None:
            writer.close()
        raise
    if session_dir is None:
        try:
            session_dir = new_session_dir(Path(args.out), protocol.name)
            writer = SessionWriter(session_dir)
        except (OSError, SessionError) as e:
            dash.close()
            backend.close(disarm=False)
            why = e.strerror if isinstance(e, OSError) else str(e)
            raise RigError(
                f"cannot create a session in {args.out} ({why}); choose another --out",
                EXIT_USAGE,
            ) from None
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn())  # fmt: skip
    progress = Progress(*columns, console=err, transient=False)
    operator = Operator(
        auto=args.yes or backend.simulated, ask=err.input, pause=progress.stop,
        resume=progress.start,
    )  # fmt: skip
    for w in protocol.warnings():
        err.print(f"warning: {w}")
    err.print(f"[bold]{protocol.name}[/]: {protocol.summary()} on {backend.description}")
    err.print(f"session: {session_dir}")
    if dash.enabled:
        err.print(f"dashboard: {sinks.describe()}")
        if sinks.serve_url:
            err.print(f"  open it with:  rerun {sinks.serve_url}")
        if dash.web_url:
            err.print(f"  or in a browser:  {dash.web_url}")
    runner = SessionRunner(
        protocol,
        backend,
        session_dir,
        operator=operator,
        dashboard=dash,
        progress=progress,
        software_version=software_version(),
        backend_name=backend_name,
        channel=channel,
        resume=bool(args.resume),
        pace=args.pace,
        writer=writer,
    )
    try:
        with progress:
            summary = runner.run()
        if sinks.serve_address is not None and not summary.interrupted:
            _keep_serving(err, sinks, dash)
    except (SessionError, RunnerError) as e:
        raise RigError(str(e)) from None
    finally:
        dash.close()
    for c in protocol.conditions:
        ok, n = summary.tally.as_dict().get(c.label, (0, 0))
        rate = f"{ok / n:.2f}" if n else "-"
        err.print(f"  {c.label}: {ok}/{n} walked >= {protocol.success.min_steps} steps ({rate})")
    print(session_dir)
    if summary.interrupted:
        err.print(f"stopped: resume with  rig run --resume {session_dir}")
        return EXIT_INTERRUPTED
    aborted = summary.all_aborted()
    if aborted:
        raise RigError(aborted)
    if args.report:
        from rig.report import ReportOptions

        return _report(session_dir, ReportOptions())  # rig report's defaults
    return 0


def _keep_serving(err, sinks, dash) -> None:
    """After the session, the served dashboard stays up until Ctrl-C or SIGTERM (unless
    it has stopped: then there is nothing to serve)."""
    import signal
    import threading

    if not dash.enabled:
        return
    stop = threading.Event()
    old = signal.signal(signal.SIGTERM, lambda *a: stop.set())
    err.print(f"done; still serving the dashboard ({sinks.describe()}): Ctrl-C to quit")
    try:
        while not stop.wait(0.2) and dash.enabled:
            pass
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, old)
        dash.flush()


def cmd_replay(args) -> int:
    """Stream recorded trials (MCAP files or session directories) into the dashboard."""
    import functools

    from rig.live.sinks import DashboardError, SinkError, check_sinks, from_args, preflight

    for p in args.paths:
        if not Path(p).exists():
            raise RigError(f"{p}: no such file or session directory", EXIT_USAGE)
    try:
        sinks = from_args(args)
        if not sinks.enabled:
            raise RigError("replay needs a dashboard: --rerun spawn|serve|connect|save", EXIT_USAGE)
        # a sink that cannot work fails now, before the heavy imports (e.g. no display)
        check_sinks(sinks)
        preflight(sinks)
    except SinkError as e:
        raise RigError(str(e), EXIT_USAGE) from None
    except DashboardError as e:
        raise RigError(str(e)) from None
    from rig.live.replay import replay
    from rig.session import SessionError

    keep = None
    if sinks.serve_address is not None:
        keep = functools.partial(_keep_serving, console(), sinks)
    try:
        n = replay([Path(p) for p in args.paths], sinks, realtime=not args.fast, keep_serving=keep)
    except SinkError as e:
        raise RigError(str(e), EXIT_USAGE) from None
    except (DashboardError, SessionError) as e:
        raise RigError(str(e)) from None
    print(f"replayed {n} trial{'s' if n != 1 else ''} into {sinks.describe()}", file=sys.stderr)
    return 0


def cmd_report(args) -> int:
    """The post-trial report of a session: HTML, Markdown, CSV and PNG in SESSION/report/."""
    from rig.report import ReportOptions

    options = ReportOptions(
        out=Path(args.out) if args.out else None,
        model_trials=args.model_trials,
        cache_dir=Path(args.cache_dir) if args.cache_dir else None,
        test=args.test,
        jeffreys=args.jeffreys,
        trial=args.trial,
        model=not args.no_model,
    )
    return _report(Path(args.session), options)


def _report(session_dir: Path, options) -> int:
    """Write the report of ``session_dir``; print its warnings and the index's path."""
    from rig.report import make_report
    from rig.session import SessionError

    try:
        files = make_report(session_dir, options)
    except SessionError as e:
        raise RigError(str(e)) from None
    for w in files.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(files.index_html)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="rig",
        description="Experiment rig for the parametrically excited walker with counterweights.",
    )
    ap.add_argument("--version", action=_Version, nargs=0, help="print the version and exit")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def model_args(p):
        p.add_argument("--preset", default="model2", help="model1 or model2 (default model2)")
        p.add_argument(
            "--set",
            action="append",
            metavar="NAME=VALUE",
            help="override by paper symbol (m_c, l_6, theta_c, A, T_set, R) or field name",
        )

    sim = sub.add_parser("sim", help="steady gait of the model: speed, energy, stability")
    model_args(sim)
    sim.add_argument(
        "--steps",
        type=_number(int, 1, 10_000),
        default=20,
        help="steps walked before the Newton refinement (1 to 10000)",
    )
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.set_defaults(func=cmd_sim)

    sw = sub.add_parser("sweep", help="Figs. 5-8: gait against counterweight arm length")
    model_args(sw)
    sw.add_argument(
        "--theta-c", type=_float_list, default=[-0.52, 0.0, 0.79, 1.18], help="angles (rad)"
    )
    sw.add_argument("--m-c", type=_float_list, default=[0.05, 0.1, 0.2, 0.3], help="masses (kg)")
    sw.add_argument(
        "--l6", type=_float_list, default=_float_list("0:0.25:0.025"), help="arm lengths (m)"
    )
    sw.add_argument("--out", default="out/sweep", help="folder for sweep.csv and the PNGs")
    sw.add_argument(
        "--workers", type=_number(int, 1, 1024), default=None,
        help="processes (default: all cores)",
    )  # fmt: skip
    sw.set_defaults(func=cmd_sweep)

    va = sub.add_parser("validate", help="check a protocol file; print its size or every problem")
    va.add_argument("protocol", metavar="PROTOCOL.yaml")
    va.set_defaults(func=cmd_validate)

    rp = sub.add_parser("report", help="post-trial report: rig against model, HTML/MD/CSV/PNG")
    rp.add_argument("session", metavar="SESSION_DIR", help="e.g. logs/20261213-142501-demo")
    rp.add_argument("--out", help="output folder (default SESSION_DIR/report)")
    rp.add_argument(
        "--model-trials",
        type=_number(int, 1, 1_000_000),
        metavar="N",
        help="Monte Carlo launches per condition (default: the protocol's model.trials)",
    )
    rp.add_argument(
        "--cache-dir", help="prediction cache (default ~/.cache/walker-rig/predictions)"
    )
    rp.add_argument(
        "--test",
        choices=("fisher", "boschloo"),
        default="fisher",
        help="rig-vs-model exact test (default fisher; boschloo: ~18 s per condition)",
    )
    rp.add_argument("--jeffreys", action="store_true", help="Jeffreys instead of Wilson intervals")
    rp.add_argument("--trial", type=_number(int, 1), metavar="N", help="trial for the period plot")
    rp.add_argument("--no-model", action="store_true", help="skip the model predictions")
    rp.set_defaults(func=cmd_report)

    run = sub.add_parser("run", help="run a protocol on the robot or the virtual robot")
    run.add_argument("protocol", nargs="?", help="protocol YAML (not needed with --resume)")
    run.add_argument(
        "--backend",
        help="virtual (default), slcan, config (python-can's ~/.canrc or CAN_INTERFACE), or any "
        "python-can interface: socketcan, pcan, gs_usb, kvaser, ...",
    )
    run.add_argument("--channel", help="the interface's channel: can0, /dev/pts/3, PCAN_USBBUS1")
    run.add_argument(
        "--bitrate", type=_number(int, 10_000, 1_000_000), default=1_000_000,
        help="default 1000000",
    )  # fmt: skip
    run.add_argument(
        "--silence-ms",
        type=_number(float, 5.0, 2000.0),
        default=None,
        help="real board: abort after this long without a board frame (default 50, the "
        "design's; 250 on a pseudo-terminal, where the board is a simulation; HEARTBEAT: 3x; "
        "5 to 2000); raise it only on a host that stalls",
    )
    run.add_argument("--out", default="logs", help="where sessions go (default logs/)")
    run.add_argument("--seed", type=_number(int, 0, 2**63 - 1), help="override the protocol's seed")
    run.add_argument("--yes", action="store_true", help="answer every operator prompt")
    run.add_argument("--resume", metavar="DIR", help="continue a session after its last trial")
    run.add_argument("--report", action="store_true", help="write the report at the end")
    run.add_argument(
        "--pace",
        type=_number(float, 0.01, 100.0),
        metavar="FACTOR",
        help="virtual robot: run at FACTOR x real time (1: real time) instead of flat out",
    )
    from rig.live import add_arguments as rerun_arguments

    rerun_arguments(run)
    run.set_defaults(func=cmd_run)

    rpl = sub.add_parser("replay", help="stream recorded trials into the live dashboard")
    rpl.add_argument("paths", nargs="+", help="trial .mcap files or session directories")
    rpl.add_argument("--fast", action="store_true", help="as fast as possible, not real time")
    rerun_arguments(rpl, default="spawn")
    rpl.set_defaults(func=cmd_replay)

    from drivers.virtual.serve import TOLERANT_WATCHDOG_S

    vb = sub.add_parser(
        "virtual-board", help="the virtual robot in real time, on an slcan pseudo-terminal"
    )
    vb.add_argument(
        "--slcan",
        action="store_true",
        help="speak slcan on a new pseudo-terminal (the default, and today the only transport)",
    )
    vb.add_argument(
        "--strict",
        action="store_true",
        help="the design's 20 ms command watchdog and 1 kHz state frames (default: tolerant, "
        f"{TOLERANT_WATCHDOG_S * 1e3:g} ms and 500 Hz, for a host that is not real-time)",
    )
    model_args(vb)
    vb.add_argument(
        "--seed", type=_number(int, 0, 2**63 - 1), default=0,
        help="seed of launches, noise and faults",
    )  # fmt: skip
    vb.add_argument(
        "--inject", action="append", metavar="FAULT=VALUE,...", help="e.g. drop=0.01,bounce=1"
    )
    vb.add_argument(
        "--realism", action="append", metavar="NAME=VALUE", help="e.g. can_latency_s=5e-4"
    )
    vb.add_argument(
        "--launch-spread",
        choices=("none", "small", "nominal", "wide"),
        default="nominal",
        help="launch distribution around the launch centre (default nominal)",
    )
    vb.set_defaults(func=cmd_virtual_board)
    return ap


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


if __name__ == "__main__":
    sys.exit(main())
