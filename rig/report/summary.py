"""The report's header facts (session, protocol, model settings), shared by both pages.

Every value is a sentence fragment, never Python's ``None``: no step limit reads "no
limit", a fact that session.yaml does not hold reads "not recorded".
"""

from __future__ import annotations

from typing import Any

from rig.report.build import Report

NOT_RECORDED = "not recorded"


def _recorded(value: Any) -> str:
    """A session.yaml value as text; "not recorded" where it is absent or empty."""
    return NOT_RECORDED if value is None or str(value).strip() == "" else str(value)


def success_text(report: Report) -> str:
    """``≥ 8 heel strikes (track 6 m, max_steps 12)``; ``max_steps no limit`` without one."""
    s = report.protocol.success
    limit = "no limit" if s.max_steps is None else str(s.max_steps)
    return f"≥ {s.min_steps} heel strikes (track {s.track_length_m:g} m, max_steps {limit})"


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
        ("success", success_text(report)),
        ("trials", f"{len(report.trials)} finished attempts, {done} walks (not aborted)"),
        ("backend", _recorded(m.get("backend"))),
        ("software", _recorded(m.get("software_version"))),
        ("created", _recorded(m.get("created"))),
        ("model", model),
        ("intervals", f"{report.ci_method.capitalize()} 95 %"),
    ]
    return facts
