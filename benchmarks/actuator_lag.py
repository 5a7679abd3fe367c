"""What the actuators' lag costs the model's walks, and what it costs the Monte Carlo.

    python benchmarks/actuator_lag.py                 # one JSON object on stdout
    python benchmarks/actuator_lag.py --launches 100 --board-launches 20   # shorter

The conditions are the virtual robot's: Model 2 with m_c 0.05, l_6 0.10, theta_c 1.18
and Model 1 (m_c 0). Launch i is ``trial_rng(0, i)``'s draw from ``SPREADS["nominal"]``
around ``launch_centre`` (the predictions' launches), 8 steps asked for.

(a) success probability at inf, 80 and 40 Hz (``WalkerParams.actuator_bandwidth_hz``,
    the continuous lag of ``hybrid.walk_outcomes``), the forces starting at the command
    (the default) and at zero (what the virtual board does at its launch);
(b) speed: launches per CPU second of this process with and without the lag;
(c) the continuous lag against the board's own discrete form (``board_form_walk``:
    eqs. 14-20 at each 1 ms tick, u[k+1] = clip((1 - a) u[k] + a c[k]), the forces held
    over the tick, RK4 under held forces as the virtual plant integrates), launch by
    launch: steps reached and the first heel strike's time;
(d) convergence: steps and end times at high bandwidths against inf.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from sim_model.dynamics import N_Q, N_Y, accelerations, impact, relabel
from sim_model.events import EV_FOOT_DOWN
from sim_model.hybrid import (
    OUTCOME_FAILURES,
    _failure_code,
    _full_state_into,
    new_stance_rate,
    walk_outcomes,
)
from sim_model.integrators import fast
from sim_model.integrators.held import integrate_held
from sim_model.launch import SPREADS
from sim_model.montecarlo import launch_centre, trial_rng
from sim_model.params import (
    MODEL1,
    MODEL2,
    P_HOLD,
    P_LHOLD,
    P_TAU0,
    P_TAU_ACT,
    P_U1,
    P_U2,
    P_UEXT,
    P_UMAX,
    WalkerParams,
)

CONDITIONS = {
    "model2_mc0.05_l6_0.10": MODEL2.replace(m_c=0.05, l_6=0.10, theta_c=1.18),
    "model1": MODEL1,
}
N_STEPS = 8


def launches(params: WalkerParams, n: int):
    centre = launch_centre(params.replace(actuator_bandwidth_hz=math.inf))
    return [SPREADS["nominal"].sample(centre, trial_rng(0, i)) for i in range(n)]


def board_form_walk(params: WalkerParams, start, n_steps: int, dt_s: float = 1e-3, u0=None):
    """The hybrid walk of ``hybrid._walk`` with the board's discrete actuator instead of the
    continuous lag: (steps, failure, first heel strike's time, ticks). Ticks run on one
    global 1 ms grid across heel strikes (the board's clock); the command of eqs. 14-20 is
    taken at each tick's state, on the step's own clock."""
    p = params.to_array()
    p[P_TAU_ACT] = 0.0
    f = params.actuator_bandwidth_hz
    a = 1.0 if math.isinf(f) else 1.0 - math.exp(-2.0 * math.pi * f * dt_s)
    umax = p[P_UMAX]
    finish = p[P_HOLD] < 0.5
    x = start.to_vector()
    y16 = np.empty(2 * N_Q)

    def enter(x):
        p[P_TAU0] = x[5]
        p[P_LHOLD] = x[1]
        _full_state_into(x, p, y16)
        y = np.zeros(N_Y)
        y[: 2 * N_Q] = y16
        return y

    y = enter(x)
    u = accelerations(0.0, y[:N_Q], y[N_Q : 2 * N_Q], p)[1].copy() if u0 is None else np.array(u0)
    t0 = 0.0  # global time of the step's start
    t = 0.0  # global time
    tick = 0
    first = math.nan
    steps = 0
    pe = p.copy()
    while True:
        c = accelerations(t - t0, y[:N_Q], y[N_Q : 2 * N_Q], p)[1]
        u = np.clip(u + a * (c - u), -umax, umax)
        tick += 1
        t_tick = tick * dt_s
        while t < t_tick - 1e-15:
            pe[:] = p
            pe[P_UEXT] = 1.0
            pe[P_U1], pe[P_U2] = u
            status, t_loc, y = integrate_held(t - t0, y, pe, t_tick - t0)
            if status == fast.STATUS_TIME_UP:
                t = t_tick
                if t - t0 >= params.step_timeout_s:
                    return steps, "step_timeout", first, tick
                break
            if status != EV_FOOT_DOWN:
                return steps, OUTCOME_FAILURES[_failure_code(status)], first, tick
            if not y[4] > y[0]:
                return steps, "scuff", first, tick
            q = y[:N_Q].copy()
            qd_plus = impact(q, y[N_Q : 2 * N_Q].copy(), p, new_stance_rate(p, t_loc))
            if qd_plus[1] < -1e-9:
                return steps, "no_liftoff", first, tick
            q_new, qd_new = relabel(q), relabel(qd_plus)
            x = np.array([q_new[2], q_new[3], q_new[7], qd_new[2], qd_new[6], 0.0])
            x[5] = t_loc if finish else 0.0
            steps += 1
            if steps == 1:
                first = t_loc
            if steps == n_steps:
                return steps, "", first, tick
            t0 = t = t0 + t_loc
            y = enter(x)
            u = u[::-1].copy()  # the swing leg's actuator is the new stance leg's


def timed(params, starts, **kw):
    walk_outcomes(params, starts[:1], N_STEPS, **kw)  # compiled already; warm
    c0 = time.process_time()
    r = walk_outcomes(params, starts, N_STEPS, **kw)
    return r, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--launches", type=int, default=500)
    ap.add_argument("--board-launches", type=int, default=100)
    ap.add_argument("--convergence-launches", type=int, default=20)
    args = ap.parse_args()
    out: dict = {"launches": args.launches, "min_steps": N_STEPS}
    for name, base in CONDITIONS.items():
        starts = launches(base, args.launches)
        res: dict = {}
        for bw in (math.inf, 80.0, 40.0):
            params = base.replace(actuator_bandwidth_hz=bw)
            for launch in ("command", "zero") if math.isfinite(bw) else ("command",):
                kw = {} if launch == "command" else {"launch_force_n": (0.0, 0.0)}
                r, cpu = timed(params, starts, **kw)
                ok = int(np.sum(r.steps >= N_STEPS))
                fails: dict[str, int] = {}
                for s, fl in zip(r.steps, r.failures, strict=True):
                    if s < N_STEPS:
                        fails[f"{fl}@{s}"] = fails.get(f"{fl}@{s}", 0) + 1
                res[f"{bw:g}Hz/{launch}"] = {
                    "p_success": ok / len(starts),
                    "successes": ok,
                    "launches_per_cpu_s": len(starts) / cpu,
                    "nfev_per_launch": float(r.nfev.mean()),
                    "falls (failure@steps)": dict(sorted(fails.items(), key=lambda kv: -kv[1])),
                }
                print(name, bw, launch, ok, f"{len(starts) / cpu:.1f}/s", file=sys.stderr)
        res["speed_ratio_80Hz"] = (
            res["infHz/command"]["launches_per_cpu_s"] / res["80Hz/command"]["launches_per_cpu_s"]
        )
        res["speed_ratio_40Hz"] = (
            res["infHz/command"]["launches_per_cpu_s"] / res["40Hz/command"]["launches_per_cpu_s"]
        )
        # (c) continuous lag against the board's discrete form, launch by launch
        nb = args.board_launches
        for bw in (80.0, 40.0):
            params = base.replace(actuator_bandwidth_hz=bw)
            cont = walk_outcomes(params, starts[:nb], 1)
            cont8 = walk_outcomes(params, starts[:nb], N_STEPS)
            rows = [board_form_walk(params, s, N_STEPS) for s in starts[:nb]]
            disc_steps = np.array([r[0] for r in rows])
            dt_first = [
                r[2] - cont.t_end_s[i]
                for i, r in enumerate(rows)
                if r[0] >= 1 and cont.steps[i] >= 1
            ]
            res[f"board_form_{bw:g}Hz"] = {
                "launches": nb,
                "continuous_successes": int(np.sum(cont8.steps >= N_STEPS)),
                "board_form_successes": int(np.sum(disc_steps >= N_STEPS)),
                "same_steps": int(np.sum(disc_steps == cont8.steps)),
                "first_strike_dt_ms (board - continuous) median, max abs": [
                    1e3 * float(np.median(dt_first)) if dt_first else math.nan,
                    1e3 * float(np.max(np.abs(dt_first))) if dt_first else math.nan,
                ],
            }
            print(name, "board form", bw, res[f"board_form_{bw:g}Hz"], file=sys.stderr)
        # (d) convergence towards the ideal actuator
        nc = args.convergence_launches
        ref = walk_outcomes(base, starts[:nc], N_STEPS)
        conv = {}
        for bw in (250.0, 500.0, 1000.0, 2000.0):
            r = walk_outcomes(base.replace(actuator_bandwidth_hz=bw), starts[:nc], N_STEPS)
            both = (r.steps == N_STEPS) & (ref.steps == N_STEPS)
            conv[f"{bw:g}Hz"] = {
                "same_steps": int(np.sum(r.steps == ref.steps)),
                "max_dt_end_ms_where_both_walk": 1e3
                * float(np.max(np.abs(r.t_end_s - ref.t_end_s)[both], initial=0.0)),
                "nfev_per_launch": float(r.nfev.mean()),
            }
            print(name, "convergence", bw, conv[f"{bw:g}Hz"], file=sys.stderr)
        res["convergence"] = conv
        res["convergence_launches"] = nc
        out[name] = res
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
