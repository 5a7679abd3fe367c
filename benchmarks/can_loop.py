"""The host-board CAN loop, in lockstep and in real time over slcan, and the bus load.

    python benchmarks/can_loop.py [--seconds 10] [--skip-realtime]   # one JSON object

- ``lockstep``: the whole loop in one process (virtual board on python-can's
  ``virtual`` bus, ``BoardClient`` and ``GaitController`` on one simulated clock),
  walking ``--seconds`` simulated seconds after an untimed warm-up (compilation): how
  much faster than real time it runs.
- ``realtime_slcan``: ``rig virtual-board --slcan`` as a subprocess on a pseudo-terminal,
  the host on python-can's real ``slcan`` interface with a RealClock, walking for
  ``--seconds``: the host's command period jitter; the heel-strike-to-trajectory-reset
  latency (from the strike's board-accurate host time to the first HOST_CMD sent after
  its frame arrived, split at the arrival); frames lost (counter skips seen by the
  host, and the board's sent counts against the host's received counts, which also
  counts the frames in flight when the host closes); rejections by reason; and the
  board's own tick lateness. A shared virtual machine stalls processes for tens of
  milliseconds now and then, which the design's timeouts (the board's 20 ms command
  watchdog, the host's 50 ms silence rule) rightly call faults, ending the walk. So by
  default the walk runs with those timeouts relaxed (0.25 s) and ``would_fault`` counts
  the gaps that broke the design's limits: command gaps over 20 ms, board-frame gaps
  over 50 ms. ``--strict`` walks with the design's timeouts (a fault ends the walk).
  The latency's first part (strike to arrival) rests on the host's board-to-host clock
  fit; a negative value there is an error of that fit, not time travel.
- ``bus_load``: ``drivers.busload.bus_load()`` at the DBC's nominal rates.

Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import re
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import can
import numpy as np

from drivers.board_client import BoardClient, HeelStrikeEvent
from drivers.busload import bus_load
from drivers.clock import RealClock
from drivers.codec import HostCmd, default_codec
from drivers.virtual.lockstep import open_lockstep
from drivers.virtual.realism import Realism
from drivers.virtual.serve import read_first_line
from rig.controller import GaitController
from sim_model.launch import SPREADS
from sim_model.params import MODEL2

ROOT = Path(__file__).resolve().parents[1]
PARAMS = MODEL2
READY_TIMEOUT_S = 180.0
SPEEDUP_TARGET = 20.0
"""Lockstep against real time: a 40-trial session in a few minutes, including the model."""


def log(msg: str) -> None:
    print(f"[can_loop] {msg}", file=sys.stderr, flush=True)


def _ms(x: float) -> float:
    return round(float(x) * 1e3, 4)


def _pct_ms(xs: list[float]) -> dict:
    if not xs:
        return {"n": 0}
    a = np.asarray(xs)
    return {
        "n": int(a.size),
        "p50_ms": _ms(np.percentile(a, 50)),
        "p99_ms": _ms(np.percentile(a, 99)),
        "max_ms": _ms(a.max()),
    }


class Walk:
    """A GaitController and a BoardClient on ``bus``; records accepted strikes and latency."""

    def __init__(self, bus: can.BusABC, clock, instrument: bool = True, **client_kw) -> None:
        """``instrument``: watch every frame (latency, gaps); off for the pure loop speed."""
        self.ctl = GaitController(PARAMS)
        self.accepted: list[HeelStrikeEvent] = []
        self.latency: list[tuple[float, float]] = []
        """Per accepted strike: (first command after arrival - t_host_s, ... - t_rx_s)."""
        self.rx_by_id: Counter[int] = Counter()
        self.cmd_gaps: list[float] = []
        self.rx_gaps: list[float] = []
        self._last_cmd: float | None = None
        self._last_rx: float | None = None
        self._pending: list[HeelStrikeEvent] = []
        self._lock = threading.Lock()
        self._cmd_id = default_codec().frame_id(HostCmd)
        self.client = BoardClient(
            bus,
            clock,
            stroke_m=(PARAMS.l_2min_m, PARAMS.l_2max_m),
            source=self.ctl.setpoint,
            on_heel_strike=self._on_strike,
            on_frame=self._on_frame if instrument else None,
            **client_kw,
        )

    def _on_strike(self, ev: HeelStrikeEvent) -> None:
        if self.ctl.on_heel_strike(ev).accepted:
            with self._lock:
                self.accepted.append(ev)
                self._pending.append(ev)

    def _on_frame(self, direction: str, t: float, fid: int, data: bytes, status: str) -> None:
        if direction == "rx":
            self.rx_by_id[fid] += 1
            if self._last_rx is not None:
                self.rx_gaps.append(t - self._last_rx)
            self._last_rx = t
            return
        if fid != self._cmd_id:
            return
        if self._last_cmd is not None:
            self.cmd_gaps.append(t - self._last_cmd)
        self._last_cmd = t
        if self._pending:
            with self._lock:
                for ev in [e for e in self._pending if e.t_rx_s <= t]:
                    self.latency.append((t - ev.t_host_s, t - ev.t_rx_s))
                    self._pending.remove(ev)

    def start(self, settle_s: float = 0.0) -> None:
        """Connect, arm, launch."""
        c = self.client
        c.connect(timeout_s=2.0)
        if not c.wait_for(lambda: c.heartbeat.state.name == "IDLE", 1.0):
            raise RuntimeError(f"board not IDLE: {c.heartbeat}")
        c.arm()
        if not c.wait_for(lambda: c.heartbeat.state.name == "ARMED", 0.5):
            raise RuntimeError(f"board not ARMED: {c.heartbeat} ({c.fault})")
        c.reset_jitter()
        self.ctl.launch(c.clock.now())

    def step_periods(self) -> list[float]:
        ts = [ev.t_board_s for ev in self.accepted]
        return list(np.diff(ts)) if len(ts) > 1 else []


# --- lockstep --------------------------------------------------------------------------


def lockstep_walk(seconds: float, seed: int) -> dict:
    with open_lockstep(PARAMS, realism=Realism(), launch=SPREADS["small"], seed=seed) as ls:
        w = Walk(ls.host_bus, ls.clock, instrument=False)
        t_wall = time.perf_counter()
        w.start()
        t_sim0 = ls.clock.now()
        t_walk = time.perf_counter()
        w.client.wait_for(lambda: w.client.fault is not None, seconds)
        end = time.perf_counter()
        sim_s = ls.clock.now() - t_sim0
        w.client.close()
        fault = w.client.fault
    return {
        "simulated_s": round(sim_s, 6),
        "wall_s": round(end - t_walk, 4),
        "speedup": round(sim_s / (end - t_walk), 2),
        "wall_s_with_setup": round(end - t_wall, 4),
        "heel_strikes_accepted": len(w.accepted),
        "mean_step_period_s": round(float(np.mean(w.step_periods())), 4)
        if w.step_periods()
        else None,
        "fault": fault.reason if fault else None,
    }


def lockstep(seconds: float, seed: int) -> dict:
    log("lockstep: warm-up walk (loads or compiles the model)")
    t = time.perf_counter()
    lockstep_walk(1.0, seed)
    log(f"  warm-up {time.perf_counter() - t:.1f} s; 3 timed walks of {seconds:g} simulated s")
    runs = [lockstep_walk(seconds, seed) for _ in range(3)]
    speedups = sorted(r["speedup"] for r in runs)
    out = dict(runs[0])
    out["speedup_runs"] = [r["speedup"] for r in runs]
    out["speedup"] = speedups[1]  # the median of three: the VM stalls now and then
    out["speedup_target"] = SPEEDUP_TARGET
    out["speedup_ok"] = out["speedup"] >= SPEEDUP_TARGET
    if not out["speedup_ok"]:
        out["speedup_missed_by"] = round(SPEEDUP_TARGET / out["speedup"], 2)
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    log(f"  {out['simulated_s']:.1f} s each: {out['speedup_runs']}x real time")
    out["profile_top"] = lockstep_profile(min(seconds, 2.0), seed)
    return out


def lockstep_profile(seconds: float, seed: int, top: int = 10) -> list[dict]:
    """Where a lockstep walk spends its time: the functions with the most time of their
    own (cProfile, after the timed walks, so it does not slow them)."""
    log(f"  profiling a walk of {seconds:g} simulated s")
    prof = cProfile.Profile()
    prof.runcall(lockstep_walk, seconds, seed)
    stats = pstats.Stats(prof).stats  # (file, line, name) -> (cc, nc, tottime, cumtime, callers)
    total = sum(v[2] for v in stats.values()) or 1.0
    rows = sorted(stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    root = str(ROOT) + os.sep
    return [
        {
            "function": f"{file.replace(root, '')}:{line}({name})",
            "calls": v[1],
            "own_share": round(v[2] / total, 3),
            "cumulative_share": round(v[3] / total, 3),
        }
        for (file, line, name), v in rows
    ]


# --- real time over slcan --------------------------------------------------------------


def _summary_fields(line: str) -> dict[str, str]:
    return dict(re.findall(r"(\w+)=(\S+)", line))


def _counts(text: str) -> dict[str, int]:
    if text in ("", "none"):
        return {}
    return {k: int(v) for k, v in (item.split(":") for item in text.split(","))}


def realtime_slcan(seconds: float, seed: int, strict: bool = False) -> dict:
    cmd = [sys.executable, "-m", "rig.cli", "virtual-board", "--slcan", "--preset", "model2"]
    cmd += ["--launch-spread", "small", "--seed", str(seed)]
    relaxed = {} if strict else {"silence_timeout_s": 0.25, "heartbeat_timeout_s": 0.5}
    if not strict:
        cmd += ["--realism", "watchdog_s=0.25"]
    log("realtime: starting rig virtual-board --slcan")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        line = read_first_line(proc, READY_TIMEOUT_S)
        path = line.split()[-1]
        log(f"  board ready on {path}; walking {seconds:g} s over python-can slcan")
        codec = default_codec()
        bus = can.Bus(interface="slcan", channel=path, bitrate=1_000_000, sleep_after_open=0)
        try:
            w = Walk(bus, RealClock(), **relaxed)
            w.start()
            t0 = time.monotonic()
            w.cmd_gaps.clear()
            w.rx_gaps.clear()
            w.client.wait_for(lambda: False, seconds)
            walked_s = time.monotonic() - t0
            jitter = w.client.jitter()
            fault = w.client.fault
            w.client.disarm()
            time.sleep(0.05)
            w.client.close()
        finally:
            bus.shutdown()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    summary_line = out.decode().strip().splitlines()[-1]
    board = _summary_fields(summary_line)
    board_sent = _counts(board.get("sent_by_frame", ""))
    host_rx = {codec.database.get_message_by_frame_id(i).name: n for i, n in w.rx_by_id.items()}
    stats = w.client.decoder.stats
    total = [a for a, _ in w.latency]
    after_rx = [b for _, b in w.latency]
    before_rx = [a - b for a, b in w.latency]
    periods = w.step_periods()
    log(f"  {len(w.accepted)} strikes; fault {fault.reason if fault else None}")
    return {
        "walked_s": round(walked_s, 3),
        "heel_strikes_accepted": len(w.accepted),
        "mean_step_period_s": round(float(np.mean(periods)), 4) if periods else None,
        "timeouts": "design" if strict else "relaxed to 0.25 s",
        "fault": {"reason": fault.reason, "detail": fault.detail} if fault else None,
        "would_fault": {
            "command_gaps_over_20ms": sum(g > 0.020 for g in w.cmd_gaps),
            "board_frame_gaps_over_50ms": sum(g > 0.050 for g in w.rx_gaps),
            "max_command_gap_ms": _ms(max(w.cmd_gaps, default=0.0)),
            "max_board_frame_gap_ms": _ms(max(w.rx_gaps, default=0.0)),
        },
        "command_jitter": {
            "n": jitter.n,
            "mean_period_ms": _ms(jitter.mean_period_s),
            "p50_ms": _ms(jitter.p50_s),
            "p99_ms": _ms(jitter.p99_s),
            "max_ms": _ms(jitter.max_s),
        },
        "strike_to_reset_latency": {
            **_pct_ms(total),
            "strike_to_arrival": _pct_ms(before_rx),
            "arrival_to_command": _pct_ms(after_rx),
        },
        "frames_lost": {
            "host_counter_skips": int(stats["counter_skip"]),
            "board_sent": board_sent,
            "host_received": host_rx,
            "board_sent_minus_host_received": {
                k: v - host_rx.get(k, 0) for k, v in board_sent.items()
            },
        },
        "rejected_by_host": {r.value: n for r, n in stats.items() if n},
        "rejected_by_board": _counts(board.get("reasons", "")),
        "board": {
            "received": int(board["received"]),
            "ticks": int(board["ticks"]),
            "tick_late_p99_ms": int(board["late_p99_us"]) / 1e3,
            "tick_late_max_ms": int(board["late_max_us"]) / 1e3,
            "resyncs": int(board["resyncs"]),
            "summary": summary_line,
        },
    }


# --- bus load ----------------------------------------------------------------------------


def load() -> dict:
    fraction, rows = bus_load()
    return {
        "fraction": round(fraction, 4),
        "kbit_s": round(sum(r.kbit_s for r in rows), 2),
        "per_frame_kbit_s": {r.name: round(r.kbit_s, 3) for r in rows},
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="walk this long (default 10)")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--skip-realtime", action="store_true", help="lockstep and bus load only")
    ap.add_argument("--strict", action="store_true", help="real time with the design's timeouts")
    args = ap.parse_args(argv)
    t = time.perf_counter()
    bl = load()
    report = {
        "lockstep": lockstep(args.seconds, args.seed),
        "realtime_slcan": None
        if args.skip_realtime
        else realtime_slcan(args.seconds, args.seed, args.strict),
        "bus_load": bl,
        "bus_load_ok": bl["fraction"] <= 0.5,
        "machine": {
            "python": platform.python_version(),
            "python_can": can.__version__,
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
        },
        "total_wall_s": round(time.perf_counter() - t, 2),
    }
    return report


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
