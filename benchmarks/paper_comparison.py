"""The model against the paper: Tables II-III, the trends of Figs. 5-8, and variants.

Prints one JSON object (stdout) and writes the README's tables as Markdown to
``--markdown`` (default out/paper_comparison.md). Takes a few minutes on 2 cores.

    python benchmarks/paper_comparison.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from sim_model.gait import NoGaitError, find_limit_cycle
from sim_model.params import MODEL1, MODEL1_B, MODEL2, MODEL2_B, WalkerParams
from sim_model.sweep import continue_cycle, sweep_grid, trend_sign

PAPER = {
    ("Model 1", 0.08): (0.5523, 0.2076, 0.1921),
    ("Model 2", 0.08): (0.6100, 0.2960, 0.1723),
    ("Model 1", 0.10): (0.5523, 0.2076, 0.1921),
    ("Model 2", 0.10): (0.9358, 2.9977, 0.1260),
}
ANGLES = (-0.52, 0.0, 0.79, 1.18)
PAPER_SPEED_TREND = {-0.52: "-", 0.0: "-", 0.79: "+", 1.18: "+"}
PAPER_ENERGY_TREND = {-0.52: "-", 0.0: "-", 0.79: "+", 1.18: "+"}
PAPER_SR_TREND = {-0.52: "+", 0.0: "+", 0.79: "-", 1.18: "-"}


def gait_row(p: WalkerParams, base: WalkerParams | None = None) -> dict:
    """The gait of ``p``, reached by continuation from ``base``'s gait when given."""
    try:
        numeric = base is not None and p.stance_rule == base.stance_rule
        if numeric:
            changes = {
                k: getattr(p, k)
                for k in ("I_1_kg_m2", "I_2_kg_m2", "u_max_N", "l_4_m", "K_P_1_s2", "K_D_1_s")
                if getattr(p, k) != getattr(base, k)
            }
            if "u_max_N" in changes:  # continue from the unlimited value downwards
                base = base.replace(u_max_N=400.0)
            lc = continue_cycle(base, changes, find_limit_cycle(base), 10) if changes else None
        lc = lc if numeric and lc is not None else find_limit_cycle(p)
    except NoGaitError as e:
        return {"walks": False, "failure": e.reason}
    g = lc.gait
    return {
        "walks": True,
        "speed_m_s": g.speed_m_s,
        "restored_energy_j": g.restored_energy_j,
        "restored_energy_abs_j": g.restored_energy_abs_j,
        "specific_resistance": g.specific_resistance,
        "specific_resistance_abs": g.specific_resistance_abs,
        "step_period_s": g.step_period_s,
        "step_length_m": g.step_length_m,
        "max_eig_abs": float(lc.eigenvalues_abs[0]),
    }


def tables(base1: WalkerParams, base2: WalkerParams, reading: str = "") -> dict:
    """Tables II-III's rows for one reading of Table I (``reading``: "" for Table I's, or
    a suffix such as " (reading B)")."""
    out = {}
    for A in (0.08, 0.10):
        for name, p in (("Model 1", base1), ("Model 2", base2)):
            out[f"{name}{reading}, A={A}"] = gait_row(p.replace(A_m=A))
    return out


def trends(base: WalkerParams, masses, l6) -> dict:
    """Trend signs along l_6 for every (angle, mass): one batch of branches on the pool."""
    out = {}
    for th, pts in zip(ANGLES, sweep_grid(masses, l6, ANGLES, base=base), strict=True):
        out[th] = {}
        for m in masses:
            br = [p for p in pts if p.m_c_kg == m]
            out[th][m] = {
                "speed": trend_sign(br, "speed_m_s"),
                "energy": trend_sign(br, "restored_energy_j"),
                "sr": trend_sign(br, "specific_resistance"),
                "walks_to_m": max([p.l_6_m for p in br if p.walks], default=None),
                "lost": next((p.failure for p in br if not p.walks), ""),
            }
    return out


VARIANTS = {
    "reconstruction (default)": {},
    "rod inertias (uniform rods: I_1 0.146, I_2 0.023 kg m^2)": {
        "I_1_kg_m2": 5.60 * 0.56**2 / 12,
        "I_2_kg_m2": 1.55 * 0.42**2 / 12,
    },
    "actuator force limit 150 N": {"u_max_N": 150.0},
    "new stance leg held at impact length": {"stance_rule": "hold"},
    "m_1 at mid outer leg (l_4 = 0.28)": {"l_4_m": 0.28},
    "softer length tracking (K_P 400, K_D 40)": {"K_P_1_s2": 400.0, "K_D_1_s": 40.0},
}


def fmt(v, nd=4):
    return f"{v:.{nd}f}" if isinstance(v, float) else str(v)


def markdown(res: dict) -> str:
    lines = ["### Tables II and III: the paper against this model", ""]
    lines.append(
        "| walker | A [m] | paper speed [m/s] | model speed | paper E [J] | model E net / abs [J] "
        "| paper SR | model SR net / abs | max abs eig |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for key, row in res["tables"].items():
        name, A = key.split(", A=")
        ps, pe, psr = PAPER[(name.replace(" (reading B)", ""), float(A))]
        if row["walks"]:
            lines.append(
                f"| {name} | {A} | {ps} | {fmt(row['speed_m_s'])} | {pe} | "
                f"{fmt(row['restored_energy_j'])} / {fmt(row['restored_energy_abs_j'])} | {psr} | "
                f"{fmt(row['specific_resistance'])} / {fmt(row['specific_resistance_abs'])} | "
                f"{fmt(row['max_eig_abs'], 3)} |"
            )
        else:
            lines.append(
                f"| {name} | {A} | {ps} | no gait ({row['failure']}) | {pe} | | {psr} | | |"
            )
    lines += [
        "",
        "### Trend signs against l_6 (speed / restored energy / SR), paper in brackets",
        "",
    ]
    if not res["trends"]:
        lines.append("Not run (`--quick`); `python benchmarks/paper_comparison.py` runs them.")
    else:
        masses = list(next(iter(res["trends"].values())).keys())
        lines.append("| theta_c | " + " | ".join(f"m_c {m} kg" for m in masses) + " |")
        lines.append("|---|" + "---|" * len(masses))
    for th, row in res["trends"].items():
        th = float(th)
        paper = f"({PAPER_SPEED_TREND[th]} {PAPER_ENERGY_TREND[th]} {PAPER_SR_TREND[th]})"
        cells = []
        for m in masses:
            c = row[m]
            cells.append(
                f"{c['speed']} {c['energy']} {c['sr']}"
                + (f", lost at >{c['walks_to_m']} m" if c["lost"] else "")
            )
        lines.append(f"| {th} {paper} | " + " | ".join(cells) + " |")
    lines += ["", "### What the unmodelled effects change (A = 0.08, T_set = 0.55)", ""]
    lines.append(
        "| variant | Model 1 speed | Model 2 speed | Model 2 faster? | M2 E net vs M1 | "
        "speed trend at theta_c 0.79 / 1.18 (m_c 0.2) |"
    )
    lines.append("|---|---|---|---|---|---|")
    if not res["variants"]:
        lines.append("| not run (`--quick`) | | | | | |")
    for name, v in res["variants"].items():
        m1, m2 = v["model1"], v["model2"]
        if not (m1["walks"] and m2["walks"]):
            lines.append(
                f"| {name} | {fmt(m1.get('speed_m_s', m1.get('failure')))} | "
                f"{fmt(m2.get('speed_m_s', m2.get('failure')))} | n/a | n/a | {v['trend']} |"
            )
            continue
        faster = "yes" if m2["speed_m_s"] > m1["speed_m_s"] else "no"
        de = m2["restored_energy_j"] - m1["restored_energy_j"]
        lines.append(
            f"| {name} | {fmt(m1['speed_m_s'])} | {fmt(m2['speed_m_s'])} | {faster} "
            f"| {de:+.4f} J | {v['trend']} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--quick",
        action="store_true",
        help="Tables II-III only, no sweeps or variants (python -m benchmarks)",
    )
    ap.add_argument("--markdown", default="out/paper_comparison.md")
    args = ap.parse_args()
    t0 = time.perf_counter()
    # the sweeps (trend signs) are most of the time: 5 s a point on 2 cores; the README's
    # trend table comes from the full run
    masses = [0.05, 0.1, 0.2, 0.3]
    l6 = [0.0, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2, 0.225, 0.25]
    both = {**tables(MODEL1, MODEL2), **tables(MODEL1_B, MODEL2_B, " (reading B)")}
    res = {"quick": args.quick, "tables": both}
    res["section_seconds"] = {"tables": round(time.perf_counter() - t0, 1)}
    print("tables done", file=sys.stderr)
    res["trends"] = {} if args.quick else trends(MODEL1, masses, l6)
    res["section_seconds"]["trends"] = round(time.perf_counter() - t0, 1)
    print("trends done", file=sys.stderr)
    res["variants"] = {}
    for name, change in () if args.quick else VARIANTS.items():
        b1, b2 = MODEL1.replace(**change), MODEL2.replace(**change)
        branches = sweep_grid([0.2], [0.0, 0.05, 0.1, 0.15], (0.79, 1.18), base=b1)
        signs = [trend_sign(br, "speed_m_s") for br in branches]
        res["variants"][name] = {
            "model1": gait_row(b1, MODEL1),
            "model2": gait_row(b2, MODEL2),
            "trend": " / ".join(signs),
        }
        print(f"variant done: {name}", file=sys.stderr)
    res["seconds"] = time.perf_counter() - t0
    res["section_seconds"]["variants"] = round(res["seconds"], 1)  # cumulative, like the others
    md = markdown(res)
    Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
    Path(args.markdown).write_text(md)
    print(json.dumps(res, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
