"""Peak resident memory of a 10,000-launch prediction, measured in a child process.

    python benchmarks/memory.py [--launches 10000] [--workers 2]    # one JSON object

A fresh child process (``--child``) computes one condition's prediction
(``rig.predict.compute_many``: the limit cycle, then the Monte Carlo) of ``--launches``
launches on a local pool of ``--workers`` processes, closes the pool, and reports its
own peak RSS (``ru_maxrss`` of RUSAGE_SELF) and its largest worker's (RUSAGE_CHILDREN,
the largest of the waited-for children). The baseline is another fresh child that
imports the same modules and computes nothing. Target: the prediction's process under
1 GiB; ``total_peak_mib`` (the process plus every worker at its peak, an upper bound)
is given too.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

TARGET_MIB = 1024


def child(launches: int, workers: int) -> None:
    from rig.predict import PredictionRequest, compute_many
    from sim_model.executor import LocalPool
    from sim_model.launch import SPREADS
    from sim_model.params import MODEL2

    t = time.perf_counter()
    p = None
    if launches:
        req = PredictionRequest(MODEL2.replace(m_c_kg=0.05, l_6_m=0.17, theta_c_rad=1.18), 8,
                                SPREADS["nominal"])  # fmt: skip
        with LocalPool(workers) as ex:
            p = compute_many([req], launches, 0, ex)[0]
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(json.dumps({"self_peak_mib": round(own, 1), "worker_peak_mib": round(kids, 1),
                      "seconds": round(time.perf_counter() - t, 1),
                      "p_success": p.p_success if p else None,
                      "n_trials": p.n_trials if p else 0}))  # fmt: skip


def run_child(launches: int, workers: int) -> dict:
    argv = [sys.executable, str(Path(__file__).resolve()), "--child",
            "--launches", str(launches), "--workers", str(workers)]  # fmt: skip
    out = subprocess.run(argv, capture_output=True, text=True, check=True).stdout
    return json.loads(out)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--launches", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--child", action="store_true")
    args = ap.parse_args()
    if args.child:
        child(args.launches, args.workers)
        return 0
    base = run_child(0, args.workers)
    pred = run_child(args.launches, args.workers)
    total = pred["self_peak_mib"] + args.workers * pred["worker_peak_mib"]
    print(json.dumps({
        "benchmark": "memory",
        "launches": args.launches,
        "workers": args.workers,
        "baseline_imports_only": base,
        "prediction": pred,
        "peak_rss_mib": pred["self_peak_mib"],
        "above_baseline_mib": round(pred["self_peak_mib"] - base["self_peak_mib"], 1),
        "total_peak_mib": round(total, 1),
        "target_mib": TARGET_MIB,
        "met": pred["self_peak_mib"] < TARGET_MIB and total < TARGET_MIB,
        "repeats": 1,
        "repeats_note": "one run each: peak memory does not depend on the machine's load",
    }))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
