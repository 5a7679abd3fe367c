"""A scripted walk (not the model: kinematics only) for trying and testing the dashboard.

Each step the stance leg sweeps from -a to +a while the swing leg mirrors it and shortens
by A sin(pi tau / T), so at every heel strike both feet touch the ground (a consistent
double support). ``python -m tests.rig.live.synthetic --rerun serve`` feeds a dashboard forever:
the browser test's feeder, which ``rig run --rerun serve`` on the virtual robot can replace.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from rig.live import sinks as sinks_mod
from rig.records import (
    CanFrame,
    CommandSample,
    HeelStrikeRecord,
    StateSample,
    Step,
    TrialEvent,
    TrialInfo,
    TrialLog,
    TrialResult,
)
from sim_model.params import MODEL2, WalkerParams

# the DBC's ids, so the health reads the rates against the DBC's
STATE_ID = 0x160
ANGLES_ID = 0x170
COMMAND_ID = 0x140
HEARTBEAT_ID = 0x030
HEARTBEAT_EVERY = 50
"""Samples between heartbeats: 20 Hz at 1 kHz."""


def synthetic_trial(
    trial: int = 1,
    n_steps: int = 8,
    *,
    rate_hz: float = 1000.0,
    period_s: float = 0.5,
    amplitude_rad: float = 0.25,
    params: WalkerParams = MODEL2,
    t0_host_s: float = 100.0,
    label: str = "model2",
    condition: int = 1,
    outcome: str = "success",
    frames: bool = True,
    rejected_at: tuple[int, ...] = (),
    heartbeats_dropped: tuple[int, ...] = (),
) -> TrialLog:
    """One trial of ``n_steps`` steps sampled at ``rate_hz``, with every record kind.

    The frames: BOARD_STATE, LEG_ANGLES and HOST_CMD per sample, a HEARTBEAT every
    ``HEARTBEAT_EVERY`` samples except the ``heartbeats_dropped`` (counted from 0), and at
    each sample index in ``rejected_at`` the BOARD_STATE rejected (``bad_crc``)."""
    p, a, T = params, amplitude_rad, period_s
    lmax = p.l_2max_m
    L = p.l_3_m + lmax
    info = TrialInfo(
        trial=trial,
        condition=condition,
        condition_label=label,
        overrides={"m_c": p.m_c_kg, "l_6": p.l_6_m},
        m_c_kg=p.m_c_kg,
        l_6_m=p.l_6_m,
        theta_c_rad=p.theta_c_rad,
        repetition=trial,
        seed=trial,
    )
    log = TrialLog(info=info)
    log.events.append(TrialEvent(t0_host_s, 0.0, "arm"))
    log.events.append(TrialEvent(t0_host_s, 0.0, "launch"))
    n = int(round(n_steps * T * rate_hz))
    stance = 1
    x_strike = 0.0
    for i in range(n + 1):
        t = i / rate_hz
        k, tau = divmod(t, T)
        k = int(k)
        if k >= n_steps:
            break
        th_st = -a + 2.0 * a * tau / T
        th_sw = -th_st
        l_sw = lmax - p.A_m * math.sin(math.pi * tau / T)
        stance = 1 if k % 2 == 0 else 2
        th = {stance: th_st, 3 - stance: th_sw}
        ln = {stance: lmax, 3 - stance: l_sw}
        w = 2.0 * a / T
        th_dot = {stance: w, 3 - stance: -w}
        th_host = t0_host_s + t
        log.states.append(
            StateSample(
                th_host,
                t,
                ln[1],
                ln[2],
                th[1] - th[2] if stance == 1 else th[2] - th[1],
                0.0,
                0.0,
                th[1],
                th[2],
                th_dot[1],
                th_dot[2],
                stance,
            )
        )
        l_d = {stance: lmax, 3 - stance: lmax - p.A_m * math.sin(math.pi * (tau + 0.002) / T)}
        log.commands.append(CommandSample(th_host, t, "TRACK", l_d[1], l_d[2], 0.0, stance))
        if frames:
            status = "bad_crc" if i in rejected_at else "ok"
            log.frames.append(CanFrame(th_host, "rx", STATE_ID, bytes(8), status))
            log.frames.append(CanFrame(th_host, "rx", ANGLES_ID, bytes(8)))
            beat, rest = divmod(i, HEARTBEAT_EVERY)
            if rest == 0 and beat not in heartbeats_dropped:
                log.frames.append(CanFrame(th_host, "rx", HEARTBEAT_ID, bytes(8)))
            log.frames.append(CanFrame(th_host + 1e-5 * (i % 7), "tx", COMMAND_ID, bytes(8)))
        next_t = (i + 1) / rate_hz
        if int(next_t // T) != k:  # the swing foot lands between this sample and the next
            t_hs = (k + 1) * T
            foot = 3 - stance
            rolled = p.R_m * 2.0 * a
            stride = rolled + 2.0 * L * math.sin(a)  # rolling, then the feet's separation
            x_strike = x_strike + stride
            log.heel_strikes.append(
                HeelStrikeRecord(
                    t0_host_s + next_t,
                    t_hs,
                    5.0 + t_hs,
                    t0_host_s + t_hs,
                    foot,
                    k + 1,
                    k,
                )
            )
            log.steps.append(Step(k, foot, t_hs, T, stride, t0_host_s + next_t))
    t_end = n_steps * T
    distance = x_strike
    log.events.append(TrialEvent(t0_host_s + t_end, t_end, outcome, "max_steps"))
    log.result = TrialResult(
        outcome, "max_steps", n_steps, distance, t_end, distance / t_end, distance / n_steps
    )  # type: ignore[arg-type]
    return log


def stride_contacts(log: TrialLog, R_m: float, amplitude_rad: float = 0.25) -> np.ndarray:
    """Where the synthetic walk's feet landed (for tests)."""
    return np.cumsum([s.stride_m for s in log.steps])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sinks_mod.add_arguments(ap, default="spawn")
    ap.add_argument("--trials", type=int, default=0, help="how many trials (0: forever)")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--fast", action="store_true", help="as fast as possible, not real time")
    args = ap.parse_args(argv)
    from rig.live.dashboard import LiveDashboard
    from rig.live.replay import stream_trial

    spec = sinks_mod.from_args(args)
    labels = ["model1", "model2"]
    try:  # a feeder without its dashboard has nothing to do
        dash = LiveDashboard(spec, required=True)
    except (sinks_mod.SinkError, sinks_mod.DashboardError) as e:
        print(f"synthetic: error: {e}", file=sys.stderr)
        return 1
    with dash:
        if dash.web_url:
            print(f"web viewer: {dash.web_url}", flush=True)
        dash.begin_session("synthetic", labels)
        i = 0
        t0 = time.monotonic()
        while args.trials == 0 or i < args.trials:
            i += 1
            label = labels[i % 2]
            p = MODEL2 if label == "model2" else MODEL2.replace(m_c=0.0)
            outcome = "success" if i % 3 else "fall"
            log = synthetic_trial(
                i,
                args.steps,
                params=p,
                label=label,
                condition=1 + i % 2,
                outcome=outcome,
                t0_host_s=time.monotonic() - t0 if not args.fast else 10.0 * i,
            )
            stream_trial([dash], log, realtime=not args.fast, params=p)
            if dash.stopped is not None:
                print(f"synthetic: error: the dashboard stopped ({dash.stopped})", file=sys.stderr)
                return 1
            print(f"trial {i} streamed", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
