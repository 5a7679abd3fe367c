"""What recording costs the control loop: per-message cost of the MCAP recorder.

The rig records about five messages per millisecond (three CAN frames, a state, a
command). The baseline, in the same process, is the cheapest way to keep the same
information: ``json.dumps`` of the same dicts into a list. Prints JSON.

    python benchmarks/recording_cost.py [--messages 20000]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from rig.records import CanFrame, CommandSample, StateSample, TrialInfo
from rig.trialfile import TrialRecorder


def records(n: int) -> list:
    out = []
    for i in range(n // 5):
        t = 100.0 + i * 1e-3
        out.append(CanFrame(t, "rx", 0x160, bytes(range(8))))
        out.append(CanFrame(t, "rx", 0x170, bytes(range(8))))
        out.append(CanFrame(t, "tx", 0x140, bytes(range(8))))
        out.append(StateSample(t, t - 100, 0.41, 0.39, 0.2, 120.0, -80.0, -0.1, 0.1, 1.2, 0.4, 1))
        out.append(CommandSample(t, t - 100, "TRACK", 0.42, 0.38, -0.2, 1))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=20000)
    args = ap.parse_args(argv)
    recs = records(args.messages)
    info = TrialInfo(1, 1, "bench", {}, 0.05, 0.17, 1.18, 1, 0)
    t0 = time.perf_counter()
    sink = [json.dumps({k: (v.hex() if isinstance(v, bytes) else v) for k, v in asdict(r).items()})
            for r in recs]  # fmt: skip
    baseline = (time.perf_counter() - t0) / len(recs)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        with TrialRecorder.open(path, info, {"benchmark": "recording_cost"}) as rec:
            t0 = time.perf_counter()
            for r in recs:
                if isinstance(r, CanFrame):
                    rec.frame(r)
                elif isinstance(r, StateSample):
                    rec.state(r)
                else:
                    rec.command(r)
            cost = (time.perf_counter() - t0) / len(recs)
        size = path.stat().st_size
    out = {
        "benchmark": "recording_cost",
        "messages": len(recs),
        "recorder_us_per_message": round(cost * 1e6, 2),
        "json_dumps_baseline_us_per_message": round(baseline * 1e6, 2),
        "ratio_to_baseline": round(cost / baseline, 2),
        "share_of_1ms_at_5_messages": round(5 * cost / 1e-3, 3),
        "bytes_per_message": round(size / len(recs), 1),
        "kept": len(sink),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
