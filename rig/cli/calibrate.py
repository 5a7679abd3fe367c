"""``rig calibrate SESSION [SESSION ...]``: estimate what the model does not know, then
predict every condition with the nominal and the calibrated model side by side."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from rig.cli.common import Executing, console


def cmd_calibrate(args) -> int:
    from rig.calibrate import CalibrationError

    if args.targets and args.sessions:
        raise CalibrationError(
            "--targets fits a publication's outcomes, not sessions: give one or the other"
        )
    if args.targets:
        return _targets(args)
    if not args.sessions:
        raise CalibrationError("no SESSION: give session directories, or --targets paper")
    return _sessions(args)


def _targets(args) -> int:
    from rich.progress import Progress

    from rig.targets import check_size, fit_targets, load_targets

    targets = load_targets(args.targets)
    n = 200 if args.trials is None else args.trials
    check_size(targets, n)
    with Executing(args.scheduler, args.workers) as ex:
        with Progress(console=console(), transient=True) as bar:
            what = f"{len(targets.grid)} launch and disturbance models"
            task = bar.add_task(f"{targets.name}: {what} x {len(targets.readings)} readings")
            sweeps = bar.add_task("Figs. 5-8: gait branches along l_6 (cached)", total=None)
            doc = fit_targets(targets, n, args.seed, ex,
                              lambda d, t: bar.update(task, completed=d, total=t),
                              lambda d, t: bar.update(sweeps, completed=d, total=t))  # fmt: skip
        doc["executor"] = ex.describe()
    if args.json:
        print(json.dumps(doc, default=float))
        return 0
    _print_targets(doc)
    return 0


def _print_targets(doc: dict) -> None:
    from rich.table import Table

    out = console()
    for reading, r in doc["readings"].items():
        b = r["best"]
        t = Table(title=(
            f"reading {reading} ({' / '.join(r['presets'])}): best shared launch x"
            f"{b['launch_scale']:g} the nominal spread, stance-rate bias "
            f"{b['launch_bias_dtheta_1_rad_s']:+g} rad/s, kicks {b['kick_sigma_rad_s']:g} rad/s"
        ))  # fmt: skip
        for col in ("claim", "paper", "model", "tolerance", "met"):
            t.add_column(col)
        for c in [*r["claims"], *r["gait_claims"]]:
            t.add_row(c["what"] or c["id"], f"{c['paper']:g}", f"{c['model']:.3f}",
                      c["tolerance"], "yes" if c["met"] else "NO")  # fmt: skip
        for c in r.get("trend_claims", ()):  # Figs. 5-8: the slope's sign along l_6, per m
            t.add_row(c["what"] or c["id"], "+" if c["paper"] > 0 else "-",
                      f"{c['model']:+.3f}/m", c["tolerance"],
                      "yes" if c["met"] else "NO")  # fmt: skip
        out.print(t)
        if r.get("trend_claims"):
            out.print(f"Table II's ratios met: {r['gait_claims_met']} of {len(r['gait_claims'])}; "
                      f"Figs. 5-8's trend signs: {r['trend_claims_met']} of "
                      f"{len(r['trend_claims'])}")  # fmt: skip
        n = r["points_meeting_every_claim"]
        none = "" if n else ": none does; the best fit is above"
        out.print(f"{n} of {doc['grid_points']} launch and disturbance models meet every "
                  f"outcome claim{none}")  # fmt: skip
        sep = r["max_separation"]
        if sep:
            out.print(f"the most Model 2's claim rises above Model 1's on this grid: "
                      f"{sep['model2_minus_model1']:+.3f} ({sep['model2']:.3f} against "
                      f"{sep['model1']:.3f}; the paper: {sep['paper']:+.3f})")  # fmt: skip
    per = f"{doc['n_trials']} launches per model and grid point, seed {doc['seed']}"
    out.print(f"the paper's claims favour reading {doc['favoured_reading']} ({per})")


def _sessions(args) -> int:
    from rig.calibrate import (
        TOLD_APART_LL,
        apply_calibration,
        calibrate,
        estimate_disturbance,
        log_likelihood,
        observed,
        with_impact_rule,
        write_calibration,
    )
    from rig.report.model import predictions
    from rig.stats import wilson_interval
    from sim_model.params import IMPACT_RULES

    fit = tuple(f.strip() for f in args.fit.split(",") if f.strip())
    with console().status("reading the sessions' launches and heel strikes") as status:
        cal, protocol, sessions = calibrate(args.sessions, fit, args.holdout or (), status.update)
    n = protocol.model_trials if args.trials is None else args.trials
    # the impact law too, if the strikes told the laws apart
    calibrated_protocol = apply_calibration(
        protocol, cal.launch, cal.disturbance, cal.impact_rule, cal.walker,
        cal.actuator_bandwidth_hz,
    )  # fmt: skip
    obs = observed(sessions)
    fitted = {c.index for c in protocol.conditions if c.index not in cal.held_out}

    def ll_of(preds) -> float:
        return log_likelihood(obs, {c: p.p_success for c, p in preds.items()}, fitted)

    with Executing(args.scheduler, args.workers) as ex:
        nominal = predictions(protocol, n, show_progress=True, executor=ex)
        calibrated = predictions(calibrated_protocol, n, show_progress=True, executor=ex)
        # the impact laws compared by likelihood, each with the calibrated launch and
        # disturbance: the success rates', plus the heel strikes' where they were fitted
        by_rule = {cal.impact_rule: ll_of(calibrated)}
        for rule in IMPACT_RULES:
            if rule not in by_rule:
                other = with_impact_rule(calibrated_protocol, rule)
                by_rule[rule] = ll_of(predictions(other, n, show_progress=True, executor=ex))
    ll, ll_nominal = ll_of(calibrated), ll_of(nominal)
    outcomes_by_rule = dict(by_rule)
    for rule, v in cal.strike_log_likelihood.items():
        by_rule[rule] += v
    best = max(by_rule, key=by_rule.get)
    told_apart = by_rule[best] - min(by_rule.values()) >= TOLD_APART_LL
    if told_apart and best != cal.impact_rule:
        cal.impact_rule = best
        if cal.disturbance is not None:  # re-estimated under the law the evidence favours
            cal.disturbance, est = estimate_disturbance(cal.residuals[best])
            cal.parameters.update(est)
    rows = []
    for c in protocol.conditions:
        k, m = obs.get(c.index, (0, 0))
        lo, hi = wilson_interval(k, m)
        pn, pc = nominal[c.index], calibrated[c.index]
        rows.append({
            "condition": c.index, "label": c.label, "observed_successes": k, "trials": m,
            "observed_ci_low": lo, "observed_ci_high": hi,
            "nominal_p": pn.p_success, "calibrated_p": pc.p_success,
            "calibrated_ci_low": pc.ci_low, "calibrated_ci_high": pc.ci_high,
            "held_out": c.index in cal.held_out,
        })  # fmt: skip
    if args.output:
        write_calibration(Path(args.output), cal)
    if args.json:
        doc = {
            "parameters": {k: v.as_dict() for k, v in cal.parameters.items()},
            "impact_rule": cal.impact_rule,
            "impact_rule_log_likelihood": by_rule,
            "impact_rule_log_likelihood_outcomes": outcomes_by_rule,
            "impact_rule_log_likelihood_strikes": cal.strike_log_likelihood,
            "impact_rule_told_apart": told_apart,
            "method": cal.method,
            "n_launches": cal.n_launches,
            "n_strikes": cal.n_strikes,
            "disturbance": dataclasses.asdict(cal.disturbance) if cal.disturbance else None,
            "walker": cal.walker,
            "actuator_bandwidth_hz": cal.actuator_bandwidth_hz,
            "walker_log_likelihood": (
                dict(zip(("fitted", "nominal"), cal.walker_log_likelihood, strict=True))
                if cal.walker_log_likelihood
                else None
            ),
            "log_likelihood": ll,
            "log_likelihood_nominal": ll_nominal,
            "conditions": rows,
            "n_trials": n,
            "executor": ex.describe(),
        }
        print(json.dumps(doc, default=float))
        return 0
    _print(cal, rows, ll, ll_nominal, args.output, by_rule, told_apart)
    return 0


def _print(cal, rows, ll, ll_nominal, output, by_rule, told_apart) -> None:
    from rich.table import Table

    out = console()
    source = " and ".join(
        f"{n} {what}"
        for n, what in ((cal.n_launches, "launches"), (cal.n_strikes, "heel strikes"))
        if n
    )
    t = Table(title=f"estimated from {source} ({cal.method})")
    for col in ("quantity", "estimate", "95 % interval", "nominal", "pinned down"):
        t.add_column(col)
    for name, e in cal.parameters.items():
        more = ("launches" if name.startswith(("mean_", "sigma_"))
                else "trials" if name in ("actuator_bandwidth_hz", "force_limit_n")
                else "strikes")  # fmt: skip
        t.add_row(name, f"{e.estimate:+.4f}", f"{e.ci_low:+.4f} .. {e.ci_high:+.4f}",
                  f"{e.nominal:.4f}", "yes" if e.pinned else f"NO: more {more}")  # fmt: skip
    out.print(t)
    if cal.walker:
        used = ", ".join(f"{k} = {v:.4f}" for k, v in cal.walker.items())
        out.print(f"the calibrated model's walker: {used} (the pinned parameters)")
    if cal.actuator_bandwidth_hz is not None:
        out.print(f"the calibrated model's actuator: a {cal.actuator_bandwidth_hz:.1f} Hz lag "
                  "(its Monte Carlo walks; limit cycles stay the ideal actuator's)")  # fmt: skip
    t = Table(title="success rate: observed, nominal model, calibrated model")
    for col in ("condition", "observed", "nominal", "calibrated (95 %)", ""):
        t.add_column(col)
    for r in rows:
        t.add_row(
            r["label"],
            f"{r['observed_successes']}/{r['trials']}",
            f"{r['nominal_p']:.2f}",
            f"{r['calibrated_p']:.2f} ({r['calibrated_ci_low']:.2f}-{r['calibrated_ci_high']:.2f})",
            "held out" if r["held_out"] else "",
        )
    out.print(t)
    out.print(f"log-likelihood of the fitted conditions: {ll:.2f} calibrated, {ll_nominal:.2f} "
              "nominal")  # fmt: skip
    laws = ", ".join(f"{rule} {v:.2f}" for rule, v in by_rule.items())
    verdict = f"favour {cal.impact_rule}" if told_apart else "cannot tell them apart"
    what = "success rates and heel strikes" if cal.strike_log_likelihood else "success rates"
    out.print(f"impact laws, log-likelihood of the {what}: {laws}: the data {verdict}")
    if output:
        out.print(f"calibration: {output}")
