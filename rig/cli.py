"""The ``rig`` command line.

Each subcommand is a small function taking parsed arguments; failures raise
``RigError`` with a one-line message saying what went wrong and what to do,
which ``main`` prints and turns into a non-zero exit status.
"""

from __future__ import annotations

import argparse
import json
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

EXIT_USAGE = 2
EXIT_FAILURE = 1


class RigError(Exception):
    """A failure to report in one line; ``status`` is the exit code."""

    def __init__(self, message: str, status: int = EXIT_FAILURE):
        super().__init__(message)
        self.status = status


def software_version() -> str:
    try:
        return version("walker-rig")
    except PackageNotFoundError:
        return "0+unknown"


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
    from sim_model.params import parse_value, preset

    try:
        p = preset(args.preset)
        changes = {}
        for item in args.set or []:
            name, sep, value = item.partition("=")
            if not sep:
                raise ValueError(f"--set {item!r} needs the form name=value")
            changes[name.strip()] = parse_value(name.strip(), value.strip())
        return p.replace(**changes)
    except (KeyError, ValueError) as e:
        msg = e.args[0] if e.args else str(e)
        raise RigError(f"bad parameter: {msg}", EXIT_USAGE) from None


def cmd_sim(args) -> int:
    from rich.console import Console

    from sim_model.gait import NoGaitError, find_limit_cycle

    params = _params(args)
    try:
        # the first run on a machine compiles the model (about 30 s); say so
        with Console(stderr=True).status(f"{args.preset}: finding the limit cycle"):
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

    from rig.plots import plot_sweep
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
    print(f"{args.protocol}: ok: {protocol.summary()}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="rig",
        description="Experiment rig for the parametrically excited walker with counterweights.",
    )
    ap.add_argument("--version", action="version", version=f"rig {software_version()}")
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
        "--steps", type=int, default=20, help="steps walked before the Newton refinement"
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
    sw.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    sw.set_defaults(func=cmd_sweep)

    va = sub.add_parser("validate", help="check a protocol file; print its size or every problem")
    va.add_argument("protocol", metavar="PROTOCOL.yaml")
    va.set_defaults(func=cmd_validate)
    return ap


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except RigError as e:
        print(f"rig {args.command}: error: {e}", file=sys.stderr)
        return e.status
    except KeyboardInterrupt:
        print(f"rig {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
