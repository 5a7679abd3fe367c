"""The model's commands: ``rig sim``, ``rig sweep``, ``rig predict`` (no robot, no session)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from rig.cli.common import Executing, console, read_protocol, walker_params
from rig.errors import EXIT_FAILURE, EXIT_USAGE, RigError


def cmd_sim(args) -> int:
    from rich.console import Console

    from sim_model.gait import NoGaitError, reach_limit_cycle

    params = walker_params(args)
    try:
        # the first run on a machine compiles the model (about 30 s); say so
        with console().status(f"{args.preset}: finding the limit cycle"):
            lc = reach_limit_cycle(params, walk_steps=args.steps)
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
        (
            f"heel-strike loss ({lc.params.impact_rule})",
            f"{g.impact_loss_j:.4f} J/step (foot {g.impact_loss_foot_j:.4f}"
            f", lock {g.impact_loss_lock_j:.4f})",
        ),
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
    from sim_model.sweep import sweep_grid, trend_sign

    params = walker_params(args)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RigError(f"cannot create {out}: {e.strerror}; choose another --out") from None
    import csv
    import dataclasses

    all_points = []
    with (
        Executing(args.scheduler, args.workers) as ex,
        Progress(console=console(), transient=True) as bar,
    ):
        task = bar.add_task("sweeping", total=len(args.theta_c) * len(args.m_c))
        grid = sweep_grid(
            args.m_c,
            args.l6,
            args.theta_c,
            base=params,
            executor=ex,
            progress=lambda i, n: bar.update(task, completed=i),
        )
        for th, pts in zip(args.theta_c, grid, strict=True):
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


def _nan_none(v):
    import math

    return None if isinstance(v, float) and not math.isfinite(v) else v


def cmd_predict(args) -> int:
    """The model's prediction for every condition of a protocol, without running a trial."""
    from rig.report.model import predictions

    protocol = read_protocol(args.protocol)
    if protocol is None:
        return EXIT_USAGE
    if args.seed is not None:
        import dataclasses

        protocol = dataclasses.replace(protocol, seed=args.seed)
    calibration = args.calibration or protocol.model_calibration
    if calibration:
        from rig.calibrate import calibrated_protocol

        protocol, _ = calibrated_protocol(protocol, Path(calibration))
    n = protocol.model_trials if args.trials is None else args.trials
    with Executing(args.scheduler, args.workers) as ex:
        preds = predictions(
            protocol,
            n,
            Path(args.cache_dir) if args.cache_dir else None,
            show_progress=True,
            executor=ex,
            use_cache=not args.no_cache,
        )
        executor = ex.describe()
    rows = []
    for c in protocol.conditions:
        p = preds[c.index]
        params = {"m_c_kg": c.m_c_kg, "l_6_m": c.l_6_m, "theta_c_rad": c.theta_c_rad}
        params.update({k: v for k, v in c.overrides.items() if k not in ("m_c", "l_6", "theta_c")})
        rows.append(
            {
                "condition": c.index,
                "label": c.label,
                "params": params,
                "p_success": p.p_success,
                "ci_low": p.ci_low,
                "ci_high": p.ci_high,
                "n_trials": p.n_trials,
                "successes": p.successes,
                "min_steps": p.min_steps,
                "walks": p.walks,
                "no_gait_reason": p.no_gait_reason,
                "stable": p.stable,
                "speed_m_s": _nan_none(p.speed_m_s),
                "period_s": _nan_none(p.period_s),
                "stride_m": _nan_none(p.stride_m),
                "energy_per_step_j": _nan_none(p.energy_per_step_j),
                "max_abs_eigenvalue": _nan_none(p.max_abs_eigenvalue),
                "eigenvalues_abs": list(p.eigenvalues_abs),
                "failures": p.failures,
            }
        )
    if args.json:
        doc = {
            "protocol": protocol.name,
            "conditions": rows,
            "seed": protocol.seed,
            "n_trials": n,
            "executor": executor,
        }
        print(json.dumps(doc))
        return 0
    from rich.console import Console
    from rich.table import Table

    t = Table(
        title=f"{protocol.name}: the model, {n} launches per condition (seed {protocol.seed}, "
        f"walks >= {protocol.success.min_steps} steps)"
    )
    for col in ("#", "condition", "P(success)", "95 % interval", "gait", "speed m/s",
                "period s", "stride m", "|eigenvalues|"):  # fmt: skip
        t.add_column(col, justify="left" if col in ("condition", "gait") else "right")
    for r in rows:
        gait = ("stable" if r["stable"] else "unstable") if r["walks"] else "no gait"
        num = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
        t.add_row(
            str(r["condition"]),
            r["label"],
            f"{r['p_success']:.3f}",
            f"{r['ci_low']:.3f}-{r['ci_high']:.3f}",
            gait,
            num(r["speed_m_s"], ".4f"),
            num(r["period_s"], ".4f"),
            num(r["stride_m"], ".4f"),
            ", ".join(f"{v:.3g}" for v in r["eigenvalues_abs"]) or "-",
        )
    # piped: wide enough that no cell wraps (rich assumes 80 columns off a terminal)
    Console(width=None if sys.stdout.isatty() else 200).print(t)
    console().print(f"computed on {executor}")
    return 0
