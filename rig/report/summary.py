"""The report's header facts (session, protocol, model settings), shared by both pages."""

from __future__ import annotations

from rig.report.build import Report


def header_facts(report: Report) -> list[tuple[str, str]]:
    """(name, value) pairs for the top of the pages."""
    m, p = report.session.meta, report.protocol
    if report.options.model:
        preds = [c.prediction for c in report.conditions if c.prediction is not None]
        cached = sum(q.from_cache for q in preds)
        model = (
            f"{report.model_trials} Monte Carlo launches per condition, seed {p.seed}; "
            f"{cached} of {len(preds)} from the cache; test: {report.options.test}"
        )
    else:
        model = "not run (--no-model)"
    done = sum(t.finished for t in report.trials)
    facts = [
        ("session", report.name),
        ("protocol", f"{p.name}: {p.description}" if p.description else p.name),
        ("plan", p.summary()),
        ("success", f"≥ {p.success.min_steps} heel strikes (max_steps {p.success.max_steps})"),
        ("trials", f"{len(report.trials)} finished attempts, {done} walks (not aborted)"),
        ("backend", str(m.get("backend", "?"))),
        ("software", str(m.get("software_version", "?"))),
        ("created", str(m.get("created", "?"))),
        ("model", model),
        ("intervals", f"{report.ci_method.capitalize()} 95 %"),
    ]
    return facts
