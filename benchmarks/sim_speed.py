"""How fast the hybrid simulator walks, against two baselines.

    python benchmarks/sim_speed.py            # prints one JSON object on stdout

All three walk MODEL2 from the same near-periodic state with the same rtol/atol
(``sim_model.hybrid.RTOL``/``ATOL``) and the same events:

(a) fast: ``hybrid.simulate(integrator="fast")``, the compiled DOP853 port
    driving the compiled ``rhs``;
(b) plain baseline: the paper-formulation ``rhs_paper`` as plain numpy (numba's
    jit disabled) under scipy's ``solve_ivp`` DOP853 with ``step_events``. Numba
    cannot be switched off inside a process that has imported it, so this part
    runs in a subprocess (``--baseline-worker``) with NUMBA_DISABLE_JIT=1 and
    reports its own JSON; it walks only a few steps (per-step figures);
(c) compiled-rhs solve_ivp: ``hybrid.simulate(integrator="reference")``.

Progress goes to stderr. ``us_per_nfev`` is wall time divided by right-hand-side
evaluations (integrator overhead included); ``rhs_call_us`` is one isolated call
from Python (for the compiled functions this includes numba's dispatch cost).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

from sim_model import hybrid
from sim_model.dynamics import N_Q, N_Y, rhs, rhs_paper
from sim_model.events import EV_FOOT_DOWN
from sim_model.hybrid import GaitState, heel_strike, simulate
from sim_model.integrators import reference
from sim_model.params import MODEL1, MODEL2

N_FAST = 20
N_REF = 20
N_PLAIN = 5
FAST_REPEATS = 7
REF_REPEATS = 2
RHS_CALLS = 2000
TARGET_SPEEDUP = 50.0

#: A walking start for MODEL1 (it converges onto the limit cycle).
GUESS = GaitState(-0.43, 0.415, 0.42, 2.0, 0.5, 0.48)


def log(msg: str) -> None:
    print(f"[sim_speed] {msg}", file=sys.stderr, flush=True)


def near_periodic_state() -> GaitState:
    """40 MODEL1 steps from the guess, then 40 MODEL2 steps: close to MODEL2's cycle."""
    state = GUESS
    for params in (MODEL1, MODEL2):
        result = simulate(params, state, 40)
        if result.failure is not None:
            raise RuntimeError(f"settling walk failed: {result.failure}")
        state = result.final
    return state


# --- the plain baseline: rhs_paper under solve_ivp -------------------------------------


def paper_step(params, state: GaitState, rtol: float, atol: float):
    """One swing phase with ``rhs_paper`` under solve_ivp DOP853. Returns (t, y, nfev, p)."""
    p = params.to_array(tau0_s=state.tau0_s, l_hold_m=state.l_1_m)
    q, qd = state.full_state(params)
    y0 = np.zeros(N_Y)
    y0[:N_Q] = q
    y0[N_Q : 2 * N_Q] = qd
    status, t_ev, y, nfev, _, _ = reference.integrate_step(
        0.0, y0, p, params.step_timeout_s, rtol, atol, rhs_fn=rhs_paper, peak_force=False
    )
    if status != EV_FOOT_DOWN:
        raise RuntimeError(f"baseline step did not end in a heel strike (status {status})")
    if not y[4] > y[0]:
        raise RuntimeError("baseline step ended in a scuff")
    return float(t_ev), y, nfev, p


def walk_paper(params, start: GaitState, n_steps: int, rtol: float, atol: float):
    """``hybrid.simulate`` with the baseline swing phase: periods and nfev of each step."""
    state = start
    periods, nfevs = [], []
    for _ in range(n_steps):
        t, y, nfev, p = paper_step(params, state, rtol, atol)
        _, q_new, qd_new = heel_strike(y[:N_Q].copy(), y[N_Q : 2 * N_Q].copy(), p, t)
        state = GaitState.from_full_state(q_new, qd_new, t if params.stance_rule == "finish" else 0)
        periods.append(t)
        nfevs.append(nfev)
    return periods, nfevs


def rhs_call_us(fn, params, state: GaitState, n: int = RHS_CALLS) -> float:
    """Microseconds per isolated call of ``fn(t, y, p, dy)`` from Python."""
    p = params.to_array(tau0_s=state.tau0_s, l_hold_m=state.l_1_m)
    q, qd = state.full_state(params)
    y = np.zeros(N_Y)
    y[:N_Q] = q
    y[N_Q : 2 * N_Q] = qd
    dy = np.empty(N_Y)
    fn(0.01, y, p, dy)
    t0 = time.perf_counter()
    for _ in range(n):
        fn(0.01, y, p, dy)
    return (time.perf_counter() - t0) / n * 1e6


def baseline_worker(args: argparse.Namespace) -> dict:
    """Runs under NUMBA_DISABLE_JIT=1: the plain-numpy paper formulation."""
    import numba

    if not numba.config.DISABLE_JIT or hasattr(rhs_paper, "py_func"):
        raise RuntimeError("the baseline worker must run with NUMBA_DISABLE_JIT=1")
    state = GaitState.from_vector([float(x) for x in args.state.split(",")])
    log(f"plain baseline: {args.steps} steps of rhs_paper (plain numpy) under solve_ivp")
    t0 = time.perf_counter()
    periods, nfevs = walk_paper(MODEL2, state, args.steps, args.rtol, args.atol)
    wall = time.perf_counter() - t0
    return {
        "jit_disabled": True,
        "steps": args.steps,
        "wall_s": wall,
        "steps_per_s": args.steps / wall,
        "s_per_step": wall / args.steps,
        "nfev_per_step": sum(nfevs) / len(nfevs),
        "us_per_nfev": wall / sum(nfevs) * 1e6,
        "periods_s": periods,
        "rhs_call_us": {
            "rhs_paper_plain": rhs_call_us(rhs_paper, MODEL2, state, 500),
            "rhs_plain": rhs_call_us(rhs, MODEL2, state, 500),
        },
    }


# --- the timed runs ----------------------------------------------------------------


def time_simulate(state: GaitState, n_steps: int, integrator: str, repeats: int) -> dict:
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = simulate(MODEL2, state, n_steps, integrator=integrator)
        walls.append(time.perf_counter() - t0)
        if result.failure is not None:
            raise RuntimeError(f"{integrator} walk failed: {result.failure}")
    best = min(walls)
    nfev = sum(s.nfev for s in result.steps)
    return {
        "steps": n_steps,
        "repeats": repeats,
        "wall_s_best": best,
        "wall_s_median": statistics.median(walls),
        "steps_per_s": n_steps / best,
        "ms_per_step": best / n_steps * 1e3,
        "nfev_per_step": nfev / n_steps,
        "us_per_nfev": best / nfev * 1e6,
        "periods_s": [s.period_s for s in result.steps],
    }


def run_worker(state: GaitState, rtol: float, atol: float) -> dict:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--baseline-worker",
        "--state=" + ",".join(repr(float(x)) for x in state.to_vector()),
        "--steps",
        str(N_PLAIN),
        "--rtol",
        repr(rtol),
        "--atol",
        repr(atol),
    ]
    proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True, check=True)
    return json.loads(proc.stdout)


def main() -> dict:
    import numba
    import scipy

    rtol, atol = hybrid.RTOL, hybrid.ATOL
    t_start = time.perf_counter()
    log("settling onto the MODEL2 cycle (also loads/compiles numba code)")
    state = near_periodic_state()
    log("warm-up: one untimed step of each compiled path")
    simulate(MODEL2, state, 1, integrator="fast")
    simulate(MODEL2, state, 1, integrator="reference")

    log(f"(a) fast path: {N_FAST} steps x {FAST_REPEATS}")
    fast = time_simulate(state, N_FAST, "fast", FAST_REPEATS)
    log(f"    {fast['steps_per_s']:.1f} steps/s, {fast['nfev_per_step']:.0f} nfev/step")

    log(f"(c) solve_ivp on the compiled rhs: {N_REF} steps x {REF_REPEATS}")
    ref = time_simulate(state, N_REF, "reference", REF_REPEATS)
    log(f"    {ref['steps_per_s']:.1f} steps/s, {ref['nfev_per_step']:.0f} nfev/step")

    log(f"(b) plain baseline in a NUMBA_DISABLE_JIT=1 subprocess: {N_PLAIN} steps")
    plain = run_worker(state, rtol, atol)
    log(f"    {plain['steps_per_s']:.2f} steps/s, {plain['nfev_per_step']:.0f} nfev/step")

    # the baseline must walk the same gait, or its speed means nothing
    n = len(plain["periods_s"])
    period_gap = float(np.max(np.abs(np.subtract(plain["periods_s"], fast["periods_s"][:n]))))
    ref_gap = float(np.max(np.abs(np.subtract(ref["periods_s"], fast["periods_s"]))))
    for d in (fast, ref, plain):
        d.pop("periods_s")

    speedup_plain = fast["steps_per_s"] / plain["steps_per_s"]
    return {
        "benchmark": "sim_speed",
        "preset": "model2",
        "rtol": rtol,
        "atol": atol,
        "start_state": state.to_vector().tolist(),
        "fast": fast,
        "plain_paper_solve_ivp": plain,
        "compiled_rhs_solve_ivp": ref,
        "rhs_call_us": {
            "rhs_compiled": rhs_call_us(rhs, MODEL2, state),
            "rhs_paper_compiled": rhs_call_us(rhs_paper, MODEL2, state),
            **plain.pop("rhs_call_us"),
        },
        "speedup": {
            "fast_over_plain_baseline": speedup_plain,
            "fast_over_compiled_rhs_solve_ivp": fast["steps_per_s"] / ref["steps_per_s"],
            "target_fast_over_plain": TARGET_SPEEDUP,
            "target_met": speedup_plain >= TARGET_SPEEDUP,
        },
        "agreement": {
            "max_period_diff_plain_vs_fast_s": period_gap,
            "max_period_diff_compiled_rhs_vs_fast_s": ref_gap,
        },
        "machine": {
            "python": platform.python_version(),
            "implementation": platform.python_implementation(),
            "numba": numba.__version__,
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "cpu_count": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "platform": platform.platform(),
        },
        "total_wall_s": time.perf_counter() - t_start,
    }


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--state", help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, default=N_PLAIN, help=argparse.SUPPRESS)
    ap.add_argument("--rtol", type=float, default=hybrid.RTOL, help=argparse.SUPPRESS)
    ap.add_argument("--atol", type=float, default=hybrid.ATOL, help=argparse.SUPPRESS)
    return ap.parse_args(argv)


if __name__ == "__main__":
    args = parse_args()
    report = baseline_worker(args) if args.baseline_worker else main()
    print(json.dumps(report, indent=2))
