"""The ``rig`` argument table: every command, its options and their ranges."""

from __future__ import annotations

import argparse

from rig.cli.calibrate import cmd_calibrate
from rig.cli.common import MAX_MODEL_TRIALS, Parser, Version, float_list, number, scheduler_address
from rig.cli.compare import add_compare_parser
from rig.cli.export import add_export_parser
from rig.cli.model import cmd_predict, cmd_sim, cmd_sweep
from rig.cli.session import cmd_replay, cmd_report, cmd_run, cmd_validate, cmd_virtual_board


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog="rig",
        description="Experiment rig for the parametrically excited walker with counterweights.",
    )
    ap.add_argument("--version", action=Version, nargs=0, help="print the version and exit")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def model_args(p):
        p.add_argument(
            "--preset",
            default="model2",
            help="model1, model2 (Table I) or model1_b, model2_b (reading B) (default model2)",
        )
        p.add_argument(
            "--set",
            action="append",
            metavar="NAME=VALUE",
            help="override by paper symbol (m_c, l_6, theta_c, A, T_set, R) or field name",
        )

    def executor_args(p):
        p.add_argument(
            "--scheduler", type=scheduler_address, metavar="tcp://HOST:PORT",
            help="compute on this Dask cluster (default: DASK_SCHEDULER_ADDRESS if set, "
            "else this machine's cores)",
        )  # fmt: skip
        p.add_argument(
            "--workers", type=number(int, 1, 1024), default=None,
            help="processes on this machine (default: all cores; 1 to 1024)",
        )  # fmt: skip

    sim = sub.add_parser("sim", help="steady gait of the model: speed, energy, stability")
    model_args(sim)
    sim.add_argument(
        "--steps",
        type=number(int, 1, 10_000),
        default=20,
        help="steps walked before the Newton refinement (1 to 10000)",
    )
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.set_defaults(func=cmd_sim)

    sw = sub.add_parser("sweep", help="Figs. 5-8: gait against counterweight arm length")
    model_args(sw)
    sw.add_argument(
        "--theta-c", type=float_list, default=[-0.52, 0.0, 0.79, 1.18], help="angles (rad)"
    )
    sw.add_argument("--m-c", type=float_list, default=[0.05, 0.1, 0.2, 0.3], help="masses (kg)")
    sw.add_argument(
        "--l6", type=float_list, default=float_list("0:0.25:0.025"), help="arm lengths (m)"
    )
    sw.add_argument("--out", default="out/sweep", help="folder for sweep.csv and the PNGs")
    executor_args(sw)
    sw.set_defaults(func=cmd_sweep)

    va = sub.add_parser("validate", help="check a protocol file; print its size or every problem")
    va.add_argument("protocol", metavar="PROTOCOL.yaml")
    va.set_defaults(func=cmd_validate)

    rp = sub.add_parser("report", help="post-trial report: rig against model, HTML/MD/CSV/PNG")
    rp.add_argument("session", metavar="SESSION_DIR", help="e.g. logs/20261213-142501-demo")
    rp.add_argument("--out", help="output folder (default SESSION_DIR/report)")
    rp.add_argument(
        "--model-trials",
        type=number(int, 1, MAX_MODEL_TRIALS),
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
    rp.add_argument("--trial", type=number(int, 1), metavar="N", help="trial for the period plot")
    rp.add_argument("--no-model", action="store_true", help="skip the model predictions")
    rp.add_argument(
        "--calibration", metavar="FILE", help="also predict with this calibration (rig calibrate)"
    )
    rp.add_argument(
        "--claims",
        metavar="FILE|paper|none",
        default="paper",
        help="the claims tested on the session (default paper: targets/paper.yaml; none: skip)",
    )
    executor_args(rp)
    rp.set_defaults(func=cmd_report)

    pr = sub.add_parser(
        "predict",
        help="the model's success probability, gait and eigenvalues per condition of a "
        "protocol, without running a trial",
    )
    pr.add_argument("protocol", metavar="PROTOCOL.yaml")
    pr.add_argument(
        "--trials",
        type=number(int, 1, MAX_MODEL_TRIALS),
        metavar="N",
        help="Monte Carlo launches per condition (default: the protocol's model.trials; "
        f"1 to {MAX_MODEL_TRIALS})",
    )
    pr.add_argument("--seed", type=number(int, 0, 2**63 - 1), help="override the protocol's seed")
    pr.add_argument(
        "--cache-dir", help="prediction cache (default ~/.cache/walker-rig/predictions)"
    )
    pr.add_argument("--no-cache", action="store_true", help="compute all, read and write no cache")
    pr.add_argument(
        "--calibration",
        metavar="FILE",
        help="predict with this calibration's launch (rig calibrate)",
    )
    pr.add_argument("--json", action="store_true", help="print one JSON object")
    executor_args(pr)
    pr.set_defaults(func=cmd_predict)

    cal = sub.add_parser(
        "calibrate",
        help="estimate what the model does not know (the launch) from recorded sessions, "
        "and predict with it",
    )
    cal.add_argument("sessions", nargs="*", metavar="SESSION", help="session directories")
    cal.add_argument(
        "--targets", metavar="FILE|paper",
        help="instead of sessions: fit one launch and disturbance, shared by Model 1 and "
        "Model 2, to a publication's outcomes (paper: section IV; targets/*.yaml)",
    )  # fmt: skip
    cal.add_argument("--seed", type=number(int, 0), default=0, help="--targets: Monte Carlo seed")
    cal.add_argument(
        "--fit",
        default="launch",
        help="what to estimate, comma-separated: launch, disturbance, actuator, R, l_4, l_5, "
        "m_2, theta_c_offset (default launch)",
    )
    cal.add_argument(
        "--holdout", type=number(int, 1), action="append", metavar="CONDITION",
        help="leave this condition out of the fit (repeatable); its prediction tests the fit",
    )  # fmt: skip
    cal.add_argument(
        "--trials", type=number(int, 1, MAX_MODEL_TRIALS), metavar="N",
        help="Monte Carlo launches per condition (default: the protocol's model.trials)",
    )  # fmt: skip
    cal.add_argument("-o", "--output", metavar="calibration.yaml", help="write the calibration")
    cal.add_argument("--json", action="store_true", help="print one JSON object")
    executor_args(cal)
    cal.set_defaults(func=cmd_calibrate)

    run = sub.add_parser("run", help="run a protocol on the robot or the virtual robot")
    run.add_argument("protocol", nargs="?", help="protocol YAML (not needed with --resume)")
    run.add_argument(
        "--backend",
        help="virtual (default), slcan, config (python-can's ~/.canrc or CAN_INTERFACE), or any "
        "python-can interface: socketcan, pcan, gs_usb, kvaser, ...",
    )
    run.add_argument("--channel", help="the interface's channel: can0, /dev/pts/3, PCAN_USBBUS1")
    run.add_argument(
        "--bitrate", type=number(int, 10_000, 1_000_000), default=1_000_000,
        help="default 1000000",
    )  # fmt: skip
    run.add_argument(
        "--silence-ms",
        type=number(float, 5.0, 2000.0),
        default=None,
        help="real board: abort after this long without a board frame (default 50, the "
        "design's; 250 on a pseudo-terminal, where the board is a simulation; HEARTBEAT: 3x; "
        "5 to 2000); raise it only on a host that stalls",
    )
    run.add_argument("--out", default="logs", help="where sessions go (default logs/)")
    run.add_argument("--seed", type=number(int, 0, 2**63 - 1), help="override the protocol's seed")
    run.add_argument("--yes", action="store_true", help="answer every operator prompt")
    run.add_argument("--resume", metavar="DIR", help="continue a session after its last trial")
    run.add_argument("--report", action="store_true", help="write the report at the end")
    run.add_argument(
        "--pace",
        type=number(float, 0.01, 100.0),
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
        "--seed", type=number(int, 0, 2**63 - 1), default=0,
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
    vb.add_argument(
        "--truth",
        metavar="FILE",
        help="a hidden truth the host does not know: a protocol's virtual.truth, or a "
        "session's virtual_truth.yaml (its launch replaces --launch-spread)",
    )
    vb.set_defaults(func=cmd_virtual_board)

    add_export_parser(sub)  # rig/cli/export.py
    add_compare_parser(sub)  # rig/cli/compare.py
    return ap
