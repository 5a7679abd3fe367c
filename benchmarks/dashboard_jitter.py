"""Does the live dashboard slow the control loop? Command-period jitter with it off and on.

One process, real time: the virtual board ticks in its own thread on python-can's
virtual bus (``drivers.virtual.realtime.run_realtime``), the host's BoardClient streams
HOST_CMD at 1 kHz from its own thread, and the trial's records go to a LiveDashboard
exactly as ``rig run`` sends them (states and commands at 1 kHz, heel strikes, steps,
CAN health). The same walk runs twice, dashboard off then on (saving an .rrd, which
logs everything a viewer would get), and the JSON gives the jitter of each and their
ratio. Timeouts are relaxed to 0.25 s as in ``can_loop.py``: this VM stalls whole
processes for tens of ms now and then, which is not what is measured here.

    python benchmarks/dashboard_jitter.py [--seconds 8]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import can

from drivers.board_client import BoardClient
from drivers.clock import RealClock
from drivers.virtual.board import VirtualBoard
from drivers.virtual.realism import Realism
from drivers.virtual.realtime import run_realtime, warm_up
from rig.controller import GaitController
from rig.live import LiveDashboard, SinkSpec
from rig.monitor import TrialMonitor
from rig.protocol import SuccessCriterion
from rig.records import CanFrame, CommandSample, StateSample, TrialInfo
from sim_model.launch import SPREADS
from sim_model.params import MODEL2

PARAMS = MODEL2


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def walk(seconds: float, dash: LiveDashboard, seed: int) -> dict:
    channel = f"dashboard-jitter-{time.monotonic_ns()}"
    board_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    realism = Realism(watchdog_s=0.25)
    board = VirtualBoard(board_bus, PARAMS, realism=realism, launch=SPREADS["small"], seed=seed)
    stop = threading.Event()
    stats: dict = {}
    bt = threading.Thread(target=lambda: stats.update(r=run_realtime(board, stop)), daemon=True)
    bt.start()
    ctl = GaitController(PARAMS)
    mon = TrialMonitor(PARAMS, SuccessCriterion(8, 1e9, 1.5, None))
    t0 = time.monotonic()
    mon.t0_s = t0

    def on_state(t, bs, la) -> None:
        s = StateSample.of(t, t0, bs, la, ctl.stance)
        mon.on_state(s)
        dash.state(s)

    def on_command(sent) -> None:
        dash.command(CommandSample.of(sent, t0))

    def on_strike(ev) -> None:
        if ctl.on_heel_strike(ev).accepted:
            hs, step = mon.on_strike(ev.foot, ev.t_host_s, ev.t_board_s, ev.t_rx_s, ev.event_count)
            dash.heel_strike(hs)
            dash.step(step)

    def on_frame(direction, t, fid, data, status) -> None:
        dash.frame(CanFrame(t, direction, fid, data, status))

    client = BoardClient(
        host_bus,
        RealClock(),
        stroke_m=(PARAMS.l_2min_m, PARAMS.l_2max_m),
        source=ctl.setpoint,
        on_frame=on_frame,
        on_state=on_state,
        on_command=on_command,
        on_heel_strike=on_strike,
        silence_timeout_s=0.25,
        heartbeat_timeout_s=0.5,
    )
    info = TrialInfo(1, 1, "model2", {}, 0.05, 0.17, 1.18, 1, seed)
    dash.begin_session("dashboard-jitter", ["model2"])
    dash.begin(info, PARAMS)
    try:
        client.connect(timeout_s=2.0)
        client.wait_for(lambda: client.heartbeat.state.name == "IDLE", 1.0)
        client.arm()
        client.wait_for(lambda: client.heartbeat.state.name == "ARMED", 0.5)
        client.reset_jitter()
        ctl.launch(time.monotonic())
        mon.launch(time.monotonic())
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end and client.fault is None:
            time.sleep(0.05)
        j = client.jitter()
        fault = client.fault
        client.disarm()
    finally:
        client.close()
        stop.set()
        bt.join(timeout=2.0)
        board_bus.shutdown()
        host_bus.shutdown()
    return {
        "commands": j.n,
        "p50_ms": round(j.p50_s * 1e3, 4),
        "p99_ms": round(j.p99_s * 1e3, 4),
        "max_ms": round(j.max_s * 1e3, 3),
        "mean_period_ms": round(j.mean_period_s * 1e3, 5),
        "steps": mon.n_steps,
        "fault": fault.reason if fault else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    log("warming up the model (compiles on a fresh checkout)")
    warm_up(PARAMS, Realism())
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "jitter.rrd"
        log(f"dashboard off: {args.seconds:g} s walk in real time")
        off_dash = LiveDashboard(SinkSpec.off())
        off = walk(args.seconds, off_dash, args.seed)
        off_dash.close()
        log(f"dashboard on (save to .rrd): {args.seconds:g} s walk in real time")
        on_dash = LiveDashboard(SinkSpec.parse(["save=" + str(rrd)]))
        on = walk(args.seconds, on_dash, args.seed)
        on_dash.close()
        # a dashboard that stopped (one line on stderr) sent nothing: "on" would measure off
        on["dashboard_stopped"] = on_dash.stopped
        rrd_bytes = rrd.stat().st_size if rrd.exists() else 0

    def ratio(k: str) -> float | None:
        return round(on[k] / off[k], 3) if off[k] else None

    out = {
        "benchmark": "dashboard_jitter",
        "seconds": args.seconds,
        "dashboard_off": off,
        "dashboard_on": on,
        "rrd_bytes": rrd_bytes,
        "ratio_on_off": {"p50": ratio("p50_ms"), "p99": ratio("p99_ms"), "max": ratio("max_ms")},
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
