"""Run every benchmark script and write ``benchmarks/results.json``.

    python -m benchmarks                      # all scripts, with the arguments below
    python -m benchmarks scaling memory       # only these (file names without .py)

Each script in benchmarks/ (not the ``_`` helpers) runs as its own process with the
arguments in ``ARGS`` (the shorter settings that keep the whole run under 10 minutes on a
2-core machine; each script's JSON says what it measured) and under a timeout; its
stdout is one JSON object, kept whole in results.json beside the machine (cpu count and
model, load average and a plain Python loop's speed before and after), the package
versions, each script's wall time and exit status, and ``summary``: every target, met or
missed by how much. The model is compiled first, by two processes at once (``compile``,
inside the total; a fresh clone spends 1-2 minutes there). A script that fails or times
out is recorded as such with the tail of its stderr; the others still run.
``python -m benchmarks NAME ...`` reruns some scripts and merges them into an existing
results.json (``runs`` lists every run, its scripts, wall time and machine load).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: Per-script arguments: short settings, said in each script's own JSON.
ARGS: dict[str, list[str]] = {
    # 400 agreement launches per preset, not the script's 2000 (the README's figure): the
    # rtol 1e-9 path alone took over 7 minutes for 2 x 2000 on the shared 2 cores
    "mc_speed.py": ["--launches", "20", "--runs", "3", "--agreement-launches", "400"],
    # a quarter of the 1k / 4k / 16k (the script's default), the same 16x range;
    # one report per session size after the warm-up
    "growth.py": ["--launches", "250,1000,4000", "--repeats", "1"],
    # Tables II-III (both readings) only: the sweeps and variants took 250 s of the 10 minutes
    "paper_comparison.py": ["--quick", "--markdown", str(ROOT / "out" / "paper_comparison.md")],
    "can_loop.py": ["--seconds", "4"],
    "dashboard_jitter.py": ["--seconds", "3"],
    "recording_cost.py": ["--messages", "10000"],
}
#: Seconds a script may take before it is stopped (and recorded as timed out).
TIMEOUT_S = {"mc_speed.py": 420, "scaling.py": 600, "growth.py": 420}
DEFAULT_TIMEOUT_S = 240

PACKAGES = ("walker-rig", "numpy", "scipy", "numba", "llvmlite", "dask", "distributed",
            "rerun-sdk", "mcap", "python-can", "cantools", "statsmodels", "rich")  # fmt: skip


def python_loop_s(n: int = 10**7) -> float:
    """Seconds for an empty ``for`` loop of ``n``: how fast this (shared, virtual) machine
    runs plain Python right now, so figures taken against real time can be compared
    between runs (the lockstep's 13.5x and 5.2x came from days 3x apart on this loop)."""
    start = time.perf_counter()
    for _ in range(n):
        pass
    return round(time.perf_counter() - start, 3)


def machine() -> dict:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        model = platform.processor()
    return {
        "cpu_count": os.cpu_count(),
        "cpu_model": model,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_average": list(os.getloadavg()),
        "python_loop_10M_s": python_loop_s(),
    }


def versions() -> dict:
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


#: The whole run's own target (the issue's): under 10 minutes on this 2-core machine.
TOTAL_TARGET_S = 600.0


def _get(doc: dict, script: str, *path):
    """A figure of a script's JSON, or None if the script (or the figure) is missing."""
    x = doc["scripts"].get(script, {}).get("result")
    for key in path:
        if not isinstance(x, dict) or key not in x:
            return None
        x = x[key]
    return x


def summary(doc: dict) -> list[dict]:
    """One row per target: what was measured against what, met or missed (and by how
    much: the factor the figure has to improve by)."""
    rows = []

    def add(what: str, measured, goal: float, higher_is_better: bool, unit: str = "",
            note: str = "") -> None:  # fmt: skip
        if measured is None:
            return
        met = measured >= goal if higher_is_better else measured <= goal
        missed = None if met else round(goal / measured if higher_is_better else measured / goal, 2)
        rows.append({"target": what, "measured": round(float(measured), 3), "goal": goal,
                     "unit": unit, "met": met, "missed_by_factor": missed,
                     **({"note": note} if note and not met else {})})  # fmt: skip

    add("Monte Carlo per core, outcome path / rtol 1e-9 path (worst preset)",
        _get(doc, "mc_speed", "speedup", "min_over_presets"), 4.0, True, "x")  # fmt: skip
    add("same steps reached as the rtol 1e-9 path (worst preset)",
        _get(doc, "mc_speed", "agreement", "min_over_presets"), 0.995, True)  # fmt: skip
    add("peak resident memory, 10,000-launch prediction",
        _get(doc, "memory", "peak_rss_mib"), 1024.0, False, "MiB")  # fmt: skip
    add("prediction time against launches, log-log exponent",
        _get(doc, "growth", "prediction_vs_launches", "exponent"), 1.1, False)  # fmt: skip
    add("report time against session size, log-log exponent",
        _get(doc, "growth", "report_vs_trials", "exponent"), 1.1, False)  # fmt: skip
    add("lockstep virtual robot against real time",
        _get(doc, "can_loop", "lockstep", "speedup"), 20.0, True, "x",
        "a flat profile (scripts.can_loop.result.lockstep.profile_top): per-frame Python "
        "work in the codec, the board's sensing and actuation and the client's period, no "
        "single hot spot; machine.python_loop_10M_s says how fast this machine ran")  # fmt: skip
    add("bus load at the DBC's rates", _get(doc, "can_loop", "bus_load", "fraction"), 0.5, False)
    add("the whole python -m benchmarks", doc.get("total_wall_s"), TOTAL_TARGET_S, False, "s")
    return rows


def summary_markdown(rows: list[dict]) -> str:
    lines = ["| target | measured | goal | met |", "|---|---|---|---|"]
    for r in rows:
        verdict = "yes" if r["met"] else f"no (missed by {r['missed_by_factor']}x)"
        unit = f" {r['unit']}" if r["unit"] else ""
        lines.append(
            f"| {r['target']} | {r['measured']:g}{unit} | {r['goal']:g}{unit} | {verdict} |"
        )
    return "\n".join(lines)


def scripts(only: list[str]) -> list[Path]:
    found = sorted(p for p in HERE.glob("*.py") if not p.name.startswith("_"))
    if only:
        wanted = {n if n.endswith(".py") else f"{n}.py" for n in only}
        found = [p for p in found if p.name in wanted]
    return found


#: What each compile process calls once: numba compiles (or loads from its cache) the
#: model's hot paths, split so that the two processes share little work: the rtol 1e-9
#: path (the limit cycle, ``exact=True``) and then the virtual robot (its launch centre
#: reused, so it adds only the plant), against the Monte Carlo's outcome path alone
#: (launched from the default guess, which needs no limit cycle).
WARM_UP = (
    "from sim_model.montecarlo import survival, launch_centre; from sim_model.params import "
    "MODEL2; c = launch_centre(MODEL2); survival(MODEL2, 2, 2, seed=0, workers=1, centre=c, "
    "exact=True); import drivers.virtual.board as b; b.launch_centre = lambda p: c; "
    "from benchmarks.can_loop import lockstep_walk; lockstep_walk(0.3, 0)",
    "import dataclasses; from sim_model.gait import DEFAULT_GUESS; from sim_model.montecarlo "
    "import survival; from sim_model.params import MODEL2 as P; c = dataclasses.replace("
    "DEFAULT_GUESS, l_1_m=P.l_2max_m, tau0_s=P.T_set_s); survival(P, 2, 4, seed=0, workers=1, "
    "centre=c)",
)


def compile_model() -> dict:
    """The model's compiled code, built (or loaded) once, by two processes at once: a
    fresh clone spends 1-2 minutes here that the scripts would otherwise spend one by
    one, inside their timings."""
    start = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True) for code in WARM_UP]  # fmt: skip
    errors = [p.communicate()[1][-500:] for p in procs if p.wait() != 0]
    return {"wall_s": round(time.perf_counter() - start, 1), "ok": not errors, "errors": errors}


def run(script: Path) -> dict:
    argv = [sys.executable, str(script), *ARGS.get(script.name, [])]
    timeout = TIMEOUT_S.get(script.name, DEFAULT_TIMEOUT_S)
    start = time.perf_counter()
    load = os.getloadavg()[0]
    try:
        p = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired as e:
        err = (e.stderr or b"").decode(errors="replace") if isinstance(e.stderr, bytes) else ""
        return {"status": "timeout", "timeout_s": timeout, "argv": argv[1:],
                "stderr_tail": err[-1500:]}  # fmt: skip
    wall = time.perf_counter() - start
    entry: dict = {"status": "ok" if p.returncode == 0 else f"exit {p.returncode}",
                   "argv": argv[1:], "wall_s": round(wall, 1),
                   "load_average_1min_at_start": load}  # fmt: skip
    try:
        entry["result"] = json.loads(p.stdout)
    except ValueError:
        entry["status"] = "no JSON" if p.returncode == 0 else entry["status"]
        entry["stdout_tail"] = p.stdout[-1500:]
    if p.returncode != 0:
        entry["stderr_tail"] = p.stderr[-1500:]
    return entry


def main(argv: list[str]) -> int:
    todo = scripts(argv)
    doc: dict = {"machine": machine(), "versions": versions(), "scripts": {}}
    start = time.perf_counter()
    print("benchmarks: compiling the model (two processes) ...", file=sys.stderr, flush=True)
    doc["compile"] = compile_model()
    print(f"benchmarks: compiled in {doc['compile']['wall_s']} s", file=sys.stderr, flush=True)
    for s in todo:
        print(f"benchmarks: {s.name} ...", file=sys.stderr, flush=True)
        entry = run(s)
        print(f"benchmarks: {s.name}: {entry['status']} ({entry.get('wall_s', '-')} s)",
              file=sys.stderr, flush=True)  # fmt: skip
        doc["scripts"][s.stem] = entry
    doc["total_wall_s"] = round(time.perf_counter() - start, 1)
    doc["machine"]["load_average_after"] = list(os.getloadavg())
    doc["machine"]["python_loop_10M_s_after"] = python_loop_s()
    out = HERE / "results.json"
    this_run = {"scripts": [s.stem for s in todo], "total_wall_s": doc["total_wall_s"],
                "machine": doc["machine"]}  # fmt: skip
    doc["runs"] = [this_run]
    if argv and out.exists():  # a partial run updates the scripts it ran, and says so
        try:
            old = json.loads(out.read_text())
            old["scripts"].update(doc["scripts"])
            doc["scripts"] = old["scripts"]
            first = {"scripts": sorted(old["scripts"]), "total_wall_s": old.get("total_wall_s"),
                     "machine": old.get("machine")}  # fmt: skip
            doc["runs"] = old.get("runs", [first]) + [this_run]
            doc["total_wall_s"] = sum(r["total_wall_s"] or 0 for r in doc["runs"])
        except (ValueError, KeyError):
            pass
    doc["summary"] = summary(doc)
    out.write_text(json.dumps(doc, indent=1, default=str) + "\n")
    print(summary_markdown(doc["summary"]), file=sys.stderr)
    print(f"benchmarks: wrote {out} in {doc['total_wall_s']} s", file=sys.stderr)
    return 0 if all(e["status"] == "ok" for e in doc["scripts"].values()) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
