"""How the cost grows: prediction time against launches, report time against session size.

    python benchmarks/growth.py [--launches 1000,4000,16000] [--trials 10,40,160]
    python benchmarks/growth.py --launches 250,1000,4000       # python -m benchmarks' sizes

- prediction: one condition's Monte Carlo (Model 2, the demo's counterweight, nominal
  spread, 8 steps, seed 0) of each number of launches on a warm local pool (all cores),
  one run each (said in ``repeats``). The default sizes are the issue's 1k/4k/16k;
  ``python -m benchmarks`` passes a quarter of them (the same 16x range): on a shared
  2-core machine 16k launches alone took over 5 minutes, and the whole run must stay
  under 10;
- report: ``rig report`` (``make_report``, the model off: its predictions are cached in
  practice, and their cost is the other curve) of sessions of each number of trials,
  synthesized with the project's own writers (``SessionWriter``, ``TrialRecorder``:
  ``tests/rig/report_fixtures.make_session``, a trial's MCAP holds ~4 s of states at 100
  Hz, its heel strikes, steps and events), median of ``--repeats`` runs.

Each gets the exponent of a least-squares fit of log(time) on log(size); target <= 1.1
(linear). The smallest size is the baseline: the times are also given relative to it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rig.report import ReportOptions, make_report  # noqa: E402
from sim_model.executor import LocalPool  # noqa: E402
from sim_model.launch import SPREADS  # noqa: E402
from sim_model.montecarlo import SurvivalJob, condition_gait, survival_many  # noqa: E402
from sim_model.params import MODEL2  # noqa: E402
from tests.rig.report_fixtures import make_session  # noqa: E402

TARGET_EXPONENT = 1.1


def ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",")]


def exponent(sizes, times) -> float:
    return float(np.polyfit(np.log(sizes), np.log(times), 1)[0])


def curve(sizes, times, repeats, note) -> dict:
    k = exponent(sizes, times)
    return {"sizes": sizes, "time_s": [round(t, 4) for t in times],
            "relative_to_smallest": [round(t / times[0], 3) for t in times],
            "exponent": round(k, 3), "target": TARGET_EXPONENT, "met": k <= TARGET_EXPONENT,
            "repeats": repeats, "note": note}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--launches", type=ints, default=[1000, 4000, 16000])
    ap.add_argument("--trials", type=ints, default=[10, 40, 160])
    ap.add_argument("--repeats", type=int, default=3, help="report runs per size (median)")
    args = ap.parse_args()
    params = MODEL2.replace(m_c_kg=0.05, l_6_m=0.17, theta_c_rad=1.18)
    centre = condition_gait(params).centre
    times = []
    with LocalPool() as ex:
        survival_many([SurvivalJob(params, 8, 200, SPREADS["nominal"], 9, centre)], ex)  # warm
        for n in args.launches:
            print(f"growth: prediction of {n} launches", file=sys.stderr, flush=True)
            t = time.perf_counter()
            survival_many([SurvivalJob(params, 8, n, SPREADS["nominal"], 0, centre)], ex)
            times.append(time.perf_counter() - t)
        workers = ex.workers
    prediction = curve(args.launches, times, 1, f"one run per size, local pool of {workers}")
    rtimes = []
    with tempfile.TemporaryDirectory() as tmp:
        warm = make_session(Path(tmp) / "warm", {1: ["s", "f"], 2: ["s"]})
        # one warm-up for all sizes (imports, fonts, the first figure)
        make_report(warm, ReportOptions(out=Path(tmp) / "rw", model=False, show_progress=False))
        for n in args.trials:
            print(f"growth: report of {n} trials", file=sys.stderr, flush=True)
            first, second = n // 2, n - n // 2  # the demo's two conditions, 2/3 successes
            outcomes = {1: [("f" if i % 3 == 2 else "s") for i in range(first)],
                        2: [("f" if i % 3 == 1 else "s") for i in range(second)]}  # fmt: skip
            session = make_session(Path(tmp) / f"s{n}", outcomes)
            runs = []
            for i in range(args.repeats):
                t = time.perf_counter()
                make_report(session, ReportOptions(out=Path(tmp) / f"r{n}-{i}", model=False,
                                                   show_progress=False))  # fmt: skip
                runs.append(time.perf_counter() - t)
            rtimes.append(statistics.median(runs))
    report = curve(args.trials, rtimes, args.repeats, "median of the runs after one warm-up")
    print(json.dumps({"benchmark": "growth", "prediction_vs_launches": prediction,
                      "report_vs_trials": report}))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
