"""The session's commands: ``rig validate``, ``rig run``, ``rig replay``, ``rig report`` and
``rig virtual-board`` (the robot, its sessions and their files)."""

from __future__ import annotations

import sys
from pathlib import Path

from rig.cli.common import Executing, console, read_protocol, walker_params
from rig.errors import EXIT_INTERRUPTED, EXIT_USAGE, RigError
from rig.version import software_version


def cmd_validate(args) -> int:
    """Check a protocol file; print one summary line, or every problem (exit 2). Writes nothing."""
    protocol = read_protocol(args.protocol)
    if protocol is None:
        return EXIT_USAGE
    for w in protocol.warnings():
        print(f"{args.protocol}: warning: {w}", file=sys.stderr)
    print(f"{args.protocol}: ok: {protocol.summary()}")
    return 0


def cmd_virtual_board(args) -> int:
    """The virtual robot out of process (``drivers.virtual.serve``)."""
    from drivers.virtual.serve import ServeError, VirtualBoardOptions, run_virtual_board

    truth = read_truth_file(Path(args.truth)) if args.truth else None
    options = VirtualBoardOptions(
        params=walker_params(args), preset=args.preset, seed=args.seed, strict=args.strict,
        inject=tuple(args.inject or ()), realism=tuple(args.realism or ()),
        launch_spread=args.launch_spread, truth=truth, truth_source=args.truth or "",
    )  # fmt: skip
    try:
        return run_virtual_board(options)
    except ValueError as e:
        raise RigError(str(e), EXIT_USAGE) from None
    except ServeError as e:
        raise RigError(str(e)) from None


def read_truth_file(path: Path):
    """A virtual robot's hidden truth from ``path``: a protocol's ``virtual.truth`` (checked
    as ``rig run`` checks it) or a session's virtual_truth.yaml. RigError (exit 2, one
    line) if it is neither or holds no truth."""
    import yaml

    from drivers.virtual.truth import VirtualTruth
    from rig.protocol import ProtocolError, load_protocol

    def bad(why: str) -> RigError:
        return RigError(f"--truth {path}: {why}", EXIT_USAGE)

    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as e:
        raise bad(e.strerror or "cannot be read") from None
    except yaml.YAMLError as e:
        raise bad(f"not YAML ({str(e).splitlines()[0]})") from None
    if isinstance(doc, dict) and "conditions" in doc:
        try:
            truth = load_protocol(path).truth
        except ProtocolError as e:
            first = str(e.problems[0]).removeprefix(f"{path}:")
            raise bad(
                f"{len(e.problems)} problem(s) (rig validate lists them), the first: {first}"
            ) from None
    else:
        try:
            truth = VirtualTruth.from_doc(doc if isinstance(doc, dict) else {"": doc})
        except (KeyError, TypeError, ValueError) as e:
            msg = e.args[0] if e.args else type(e).__name__
            raise bad(f"not a protocol nor a virtual_truth.yaml ({msg})") from None
    if truth.empty:
        raise bad("holds no truth (walker parameters, launch: or disturbance:)")
    return truth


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

        with Executing() as ex:  # rig report's defaults (DASK_SCHEDULER_ADDRESS included)
            return _report(session_dir, ReportOptions(executor=ex))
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

    with Executing(args.scheduler, args.workers) as ex:
        options = ReportOptions(
            out=Path(args.out) if args.out else None,
            model_trials=args.model_trials,
            cache_dir=Path(args.cache_dir) if args.cache_dir else None,
            test=args.test,
            jeffreys=args.jeffreys,
            trial=args.trial,
            model=not args.no_model,
            calibration=Path(args.calibration) if args.calibration else None,
            claims=args.claims,
            executor=ex,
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
