"""Scaling: the same 4000-launch prediction on each executor, and what Dask costs per task.

    python benchmarks/scaling.py [--launches 4000] [--repeats 1]    # one JSON object

The prediction's Monte Carlo (Model 2 with the demo's counterweight, m_c 0.05 kg, l_6
0.17 m, theta_c 1.18 rad; nominal launch spread, 8 steps, seed 0; chunks of
``CHUNK_LAUNCHES``) runs in process, on the local pool with 1 and 2 workers, and on a
2-worker Dask cluster on loopback (``benchmarks/_loopback.py``: real ``dask scheduler``
and ``dask worker`` processes). Every executor is warmed first (workers started, the
model loaded), and the condition's limit cycle (one task, the same everywhere) is
computed once beforehand, so the times are the Monte Carlo's. The results must be
identical on every executor (``identical``).

- time: the median of ``--repeats`` runs (default 1: a 4000-launch run takes ~30 s of
  one core, and ``python -m benchmarks`` must stay under 10 minutes; said in ``repeats``);
- speedup: the in-process time over the executor's; parallel efficiency: speedup / workers;
- Dask overhead per task: ``--noop-tasks`` tasks that do nothing (``int``) through the
  same executor, median of 3: per task of wall time (what the scheduler and client can
  sustain: a throughput limit) and per task per worker (``wall * workers / tasks``, what
  each task costs a worker); also from the prediction itself: (dask - pool 2) * 2 / chunks;
- the chunk size that keeps that overhead under 5 % of a chunk's compute time;
- the estimate for a 10 x 12 x 8 grid of conditions x 10,000 launches on 100 workers,
  with its arithmetic.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._loopback import LoopbackCluster  # noqa: E402
from sim_model.executor import DaskExecutor, InProcess, LocalPool  # noqa: E402
from sim_model.launch import SPREADS  # noqa: E402
from sim_model.montecarlo import (  # noqa: E402
    CHUNK_LAUNCHES,
    SurvivalJob,
    condition_gait,
    survival_many,
)
from sim_model.params import MODEL2  # noqa: E402

PARAMS = MODEL2.replace(m_c_kg=0.05, l_6_m=0.17, theta_c_rad=1.18)
GRID = (10, 12, 8)
GRID_LAUNCHES = 10_000
GRID_WORKERS = 100
OVERHEAD_TARGET = 0.05


def log(msg: str) -> None:
    print(f"scaling: {msg}", file=sys.stderr, flush=True)


def key(r) -> tuple:
    return (r.steps_reached.tobytes(), tuple(sorted(r.failures.items())))


def timed_runs(ex, job, repeats: int, workers: int) -> tuple[float, list[float], tuple]:
    warm = SurvivalJob(job.params, job.min_steps, CHUNK_LAUNCHES * 2 * workers,
                       job.launch, 99, job.centre)  # fmt: skip
    survival_many([warm], ex)  # start the workers, load the compiled model in each
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        r = survival_many([job], ex)[0]
        times.append(time.perf_counter() - t)
        result = key(r) if result is None else result
        assert key(r) == result
    return statistics.median(times), times, result


def noop_overhead(ex, n: int) -> dict:
    ex.map(int, list(range(8)))
    times = []
    for _ in range(3):
        t = time.perf_counter()
        ex.map(int, list(range(n)))
        times.append(time.perf_counter() - t)
    wall = statistics.median(times)
    return {"tasks": n, "runs_s": [round(x, 4) for x in times], "median_s": round(wall, 4),
            "per_task_wall_ms": round(wall / n * 1e3, 3),
            "per_task_per_worker_ms": round(wall * ex.workers / n * 1e3, 3)}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--launches", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--noop-tasks", type=int, default=300)
    args = ap.parse_args()
    n = args.launches
    gait = condition_gait(PARAMS)  # (loads the compiled model)
    t = time.perf_counter()
    condition_gait(PARAMS.replace(l_6_m=0.15))  # one more condition's limit cycle, timed
    gait_s = time.perf_counter() - t
    job = SurvivalJob(PARAMS, 8, n, SPREADS["nominal"], 0, gait.centre)
    chunks = math.ceil(n / CHUNK_LAUNCHES)
    rows, results = {}, {}
    runs = [("in-process", 1, InProcess), ("pool-1", 1, lambda: LocalPool(1)),
            ("pool-2", 2, lambda: LocalPool(2))]  # fmt: skip
    for name, w, make in runs:
        log(f"{name}: {n} launches")
        with make() as ex:
            med, times, res = timed_runs(ex, job, args.repeats, w)
            if name == "pool-2":
                rows["pool-2-noop"] = noop_overhead(ex, args.noop_tasks)
        rows[name] = {"workers": w, "time_s": round(med, 3), "runs_s": [round(x, 3) for x in times]}
        results[name] = res
    log("dask: starting a 2-worker cluster on loopback")
    with tempfile.TemporaryDirectory() as tmp, LoopbackCluster(2, Path(tmp)) as cluster:
        ex = DaskExecutor(cluster.address)
        try:
            log(f"dask-2: {n} launches")
            med, times, res = timed_runs(ex, job, args.repeats, 2)
            rows["dask-2"] = {"workers": 2, "time_s": round(med, 3),
                              "runs_s": [round(x, 3) for x in times]}  # fmt: skip
            results["dask-2"] = res
            rows["dask-2-noop"] = noop_overhead(ex, args.noop_tasks)
        finally:
            ex.close()
    base = rows["in-process"]["time_s"]
    table = []
    for name in ("in-process", "pool-1", "pool-2", "dask-2"):
        r = rows[name]
        speedup = base / r["time_s"]
        table.append({"executor": name, "workers": r["workers"], "time_s": r["time_s"],
                      "speedup": round(speedup, 3),
                      "efficiency": round(speedup / r["workers"], 3)})  # fmt: skip
    t_launch = base / n  # one core's seconds per launch
    chunk_s = t_launch * CHUNK_LAUNCHES
    dask_noop = rows["dask-2-noop"]
    o_worker = dask_noop["per_task_per_worker_ms"] / 1e3
    o_wall = dask_noop["per_task_wall_ms"] / 1e3
    o_from_run = (rows["dask-2"]["time_s"] - rows["pool-2"]["time_s"]) * 2 / chunks
    min_chunk = math.ceil(max(o_worker, o_from_run, 0) / (OVERHEAD_TARGET * t_launch))
    # the grid on 100 workers
    conditions = math.prod(GRID)
    launches = conditions * GRID_LAUNCHES
    core_s = launches * t_launch
    grid_chunk = max(CHUNK_LAUNCHES, min_chunk)
    # the scheduler hands out tasks at most 1/o_wall per second (measured on 2 workers;
    # taken as its limit); choose a chunk that keeps that under 5 % of the compute time
    compute_wall = core_s / GRID_WORKERS
    sched_chunk = math.ceil(launches * o_wall / (OVERHEAD_TARGET * compute_wall))
    grid_chunk = max(grid_chunk, sched_chunk)
    tasks = math.ceil(GRID_LAUNCHES / grid_chunk) * conditions
    eff = table[3]["efficiency"]
    wall = core_s / (GRID_WORKERS * eff) + conditions * gait_s / GRID_WORKERS
    estimate = {
        "grid": f"{GRID[0]} x {GRID[1]} x {GRID[2]} conditions x {GRID_LAUNCHES} launches",
        "launches": launches,
        "s_per_launch_one_core": round(t_launch, 5),
        "core_s": round(core_s),
        "limit_cycle_s_per_condition": round(gait_s, 2),
        "chunk_launches": grid_chunk,
        "tasks": tasks,
        "scheduler_s_at_that_chunk": round(tasks * o_wall, 1),
        "workers": GRID_WORKERS,
        "efficiency_assumed": eff,
        "wall_s": round(wall),
        "wall_min": round(wall / 60, 1),
        "arithmetic": (
            f"{launches:.3g} launches x {t_launch * 1e3:.2f} ms = {core_s:.0f} core-s; "
            f"/ ({GRID_WORKERS} workers x efficiency {eff:.2f}) = "
            f"{core_s / (GRID_WORKERS * eff):.0f} s; + {conditions} limit cycles x "
            f"{gait_s:.2f} s / {GRID_WORKERS} = {conditions * gait_s / GRID_WORKERS:.0f} s; "
            f"total {wall:.0f} s = {wall / 60:.1f} min, in {tasks} tasks of {grid_chunk} launches"
        ),
    }
    out = {
        "benchmark": "scaling",
        "condition": {
            "preset": "model2",
            "m_c_kg": 0.05,
            "l_6_m": 0.17,
            "theta_c_rad": 1.18,
            "launch": "nominal",
            "min_steps": 8,
            "seed": 0,
        },  # fmt: skip
        "launches": n,
        "chunk_launches": CHUNK_LAUNCHES,
        "chunks": chunks,
        "repeats": args.repeats,
        "repeats_note": "1 run per executor by default (a 4000-launch run is ~30 s of one "
        "core); the speedups are against the in-process run of this same script",
        "identical": len({results[k] for k in results}) == 1,
        "table": table,
        "dask_overhead": {
            "noop": dask_noop,
            "pool2_noop": rows["pool-2-noop"],
            "per_task_from_prediction_ms": round(o_from_run * 1e3, 2),
        },
        "chunk_s_at_default": round(chunk_s, 3),
        "overhead_at_default_chunk": round(max(o_worker, o_from_run, 0) / chunk_s, 4),
        "min_chunk_for_5pct": min_chunk,
        "grid_estimate": estimate,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
