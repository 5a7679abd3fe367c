"""How fast the Monte Carlo decides its trials: the outcome path against the rtol 1e-9 path.

    python benchmarks/mc_speed.py                # prints one JSON object on stdout
    python benchmarks/mc_speed.py --launches 50 --agreement-launches 500   # shorter

For each preset (MODEL1, MODEL2) the launches are those of the model's predictions:
around ``launch_centre(params)`` with ``SPREADS["nominal"]``, launch i drawn from
``trial_rng(0, i)``, 8 steps asked for, exactly as ``survival`` draws them.

(a) speed: the first ``--launches`` launches through ``survival(..., workers=1)``, once
    with ``exact=True`` (today's path: ``simulate`` step by step in Python at rtol 1e-9)
    and once by default (the outcome path, ``hybrid.walk_outcomes``), alternately,
    ``--runs`` times each, in this one process (one core). trials/s per core is the
    launches over the median run's time; the speedup is the ratio of the medians, by
    wall time and by CPU time of the process (``time.process_time``, which other jobs
    on a shared machine do not inflate).
(b) right-hand-side evaluations per step, over the timed launches that walked all their
    steps (complete steps only): ``StepRecord.nfev`` of ``simulate`` against the outcome
    path's own count.
(c) agreement: the steps reached (capped at 8) by ``--agreement-launches`` launches on
    both paths (``--workers`` processes each), every disagreement listed.

Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from functools import partial

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from sim_model import hybrid
from sim_model.hybrid import simulate, walk_outcomes
from sim_model.montecarlo import SPREADS, launch_centre, survival, trial_rng
from sim_model.params import MODEL1, MODEL2

PRESETS = {"model1": MODEL1, "model2": MODEL2}
MIN_STEPS = 8
SEED = 0
TARGET_SPEEDUP = 4.0
TARGET_AGREEMENT = 0.995

console = Console(stderr=True)


def launches(params, n: int):
    centre = launch_centre(params)
    return [SPREADS["nominal"].sample(centre, trial_rng(SEED, i)) for i in range(n)]


def run(params, n: int, exact: bool, workers: int = 1, progress=None):
    """One Monte Carlo of n launches as the predictions run it; (result, wall s, cpu s)."""
    wall, cpu = time.perf_counter(), time.process_time()
    r = survival(
        params,
        MIN_STEPS,
        n,
        SPREADS["nominal"],
        seed=SEED,
        workers=workers,
        centre=launch_centre(params),
        progress=progress,
        exact=exact,
    )
    return r, time.perf_counter() - wall, time.process_time() - cpu


def nfev_per_step(params, n: int) -> dict:
    """RHS evaluations per complete step, on the launches that walk all MIN_STEPS steps."""
    starts = launches(params, n)
    fast = walk_outcomes(params, starts, MIN_STEPS)
    old_nfev, new_nfev, steps = 0, 0, 0
    for i, start in enumerate(starts):
        r = simulate(params, start, MIN_STEPS)
        if r.n_steps == MIN_STEPS and fast.steps[i] == MIN_STEPS:
            old_nfev += sum(s.nfev for s in r.steps)
            new_nfev += int(fast.nfev[i])
            steps += MIN_STEPS
    return {
        "steps_counted": steps,
        "exact": old_nfev / steps if steps else float("nan"),
        "outcome": new_nfev / steps if steps else float("nan"),
    }


def timed(params, n: int, runs: int, bar) -> dict:
    rows = {"exact": [], "outcome": []}
    for _ in range(runs):
        for path in ("exact", "outcome"):
            _, wall, cpu = run(params, n, exact=path == "exact")
            rows[path].append((wall, cpu))
            bar()
    out = {}
    for path, v in rows.items():
        wall = statistics.median(w for w, _ in v)
        cpu = statistics.median(c for _, c in v)
        out[path] = {
            "wall_s_runs": [round(w, 4) for w, _ in v],
            "cpu_s_runs": [round(c, 4) for _, c in v],
            "trials_per_s_per_core": n / wall,
            "trials_per_s_per_core_cpu": n / cpu,
        }
    e, o = out["exact"], out["outcome"]
    out["speedup"] = o["trials_per_s_per_core"] / e["trials_per_s_per_core"]
    out["speedup_cpu"] = o["trials_per_s_per_core_cpu"] / e["trials_per_s_per_core_cpu"]
    return out


def agreement(params, n: int, workers: int, progress: Progress, name: str) -> dict:
    task = progress.add_task(f"{name}: agreement, exact path", total=n)
    exact, wall_exact, _ = run(
        params, n, True, workers, lambda d, t: progress.update(task, completed=d)
    )
    progress.update(task, description=f"{name}: agreement, outcome path", completed=0)
    fast, wall_fast, _ = run(
        params, n, False, workers, lambda d, t: progress.update(task, completed=d)
    )
    differ = np.flatnonzero(exact.steps_reached != fast.steps_reached)
    return {
        "launches": n,
        "fraction": 1.0 - differ.size / n,
        "disagreements": [
            {"index": int(i), "old_steps": int(exact.steps_reached[i]), "new_steps": int(s)}
            for i, s in zip(differ, fast.steps_reached[differ], strict=True)
        ],
        "p_success_exact": exact.p_success,
        "p_success_outcome": fast.p_success,
        "failures_exact": dict(sorted(exact.failures.items())),
        "failures_outcome": dict(sorted(fast.failures.items())),
        "wall_s": {"workers": workers, "exact": wall_exact, "outcome": wall_fast},
    }


def main(args: argparse.Namespace) -> dict:
    import numba

    t_start = time.perf_counter()
    console.log("loading the compiled model (and compiling it, on a cold cache)")
    for params in PRESETS.values():
        launch_centre(params)
        run(params, 4, True)
        run(params, 4, False)
    report: dict = {
        "benchmark": "mc_speed",
        "min_steps": MIN_STEPS,
        "spread": "nominal",
        "seed": SEED,
        "tolerances": {
            "exact": {"rtol": hybrid.RTOL, "atol": hybrid.ATOL},
            "outcome": {"rtol": hybrid.OUTCOME_RTOL, "atol": hybrid.OUTCOME_ATOL},
        },
        "launches_timed": args.launches,
        "runs": args.runs,
        "presets": {},
    }
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console) as progress:
        for name, params in PRESETS.items():
            task = progress.add_task(f"{name}: timing both paths", total=2 * args.runs)
            speed = timed(params, args.launches, args.runs, partial(progress.advance, task))
            progress.update(task, description=f"{name}: RHS evaluations per step")
            nfev = nfev_per_step(params, args.launches)
            agree = agreement(params, args.agreement_launches, args.workers, progress, name)
            report["presets"][name] = {**speed, "nfev_per_step": nfev, "agreement": agree}
            console.log(
                f"{name}: {speed['exact']['trials_per_s_per_core']:.1f} -> "
                f"{speed['outcome']['trials_per_s_per_core']:.1f} trials/s per core "
                f"(x{speed['speedup']:.2f}, CPU x{speed['speedup_cpu']:.2f}); "
                f"{nfev['exact']:.0f} -> {nfev['outcome']:.0f} RHS evaluations per step; "
                f"agreement {agree['fraction']:.4f} on {agree['launches']}"
            )
    presets = report["presets"].values()
    speedup = min(p["speedup"] for p in presets)
    report["speedup"] = {
        "min_over_presets": speedup,
        "min_over_presets_cpu": min(p["speedup_cpu"] for p in presets),
        "target": TARGET_SPEEDUP,
        "target_met": speedup >= TARGET_SPEEDUP,
    }
    report["agreement"] = {
        "min_over_presets": min(p["agreement"]["fraction"] for p in presets),
        "target": TARGET_AGREEMENT,
        "target_met": all(p["agreement"]["fraction"] >= TARGET_AGREEMENT for p in presets),
    }
    report["machine"] = {
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "cpu_count": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "load_average_1_5_15": list(os.getloadavg()),
    }
    report["total_wall_s"] = time.perf_counter() - t_start
    return report


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--launches", type=int, default=100, help="launches per timed run")
    ap.add_argument("--runs", type=int, default=3, help="timed runs of each path (median)")
    ap.add_argument("--agreement-launches", type=int, default=2000, help="per preset")
    ap.add_argument("--workers", type=int, default=2, help="processes for the exact path")
    return ap.parse_args(argv)


if __name__ == "__main__":
    print(json.dumps(main(parse_args()), indent=2))
    sys.stdout.flush()
