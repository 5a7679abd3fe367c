"""Assemble the report's content: per-trial descriptors, per-condition statistics, the
model's predictions and the rig-versus-model tests. No output here, only data.

The rig-versus-model test is Fisher's exact test by default (``--test boschloo`` on request).
The question is two-sided (does the rig differ from the model?), and two-sided Boschloo's
test is not uniformly more powerful than Fisher's (scipy doubles its smaller one-sided p);
with 2000 model launches it also takes ~18 s per condition, Fisher's milliseconds. Holm's
correction runs over the conditions that have a p-value. Each condition then gets a verdict
(``rig.report.compare``): differs, equivalent within the protocol's margin (TOST),
or inconclusive, with the power the session had; ``agree`` (not rejected) is kept in the
CSV only. The conditions are also pooled, rig against model (``rig.stats.pooled_comparison``:
Mantel-Haenszel, CMH, Breslow-Day, a sign test), not Holm-corrected with the rows: a
different question, whether the rig sits off the model overall. Conditions are compared
with each other as the protocol's ``compare:`` says (by default Model 2 against Model 1),
Holm-corrected together.

The logistic trend of success with the arm length l_6 leaves out the trials without a
counterweight (m_c = 0): their l_6 is whatever the preset or the grid left there, and with
no mass on the arm it means nothing, so it must not pull the fitted slope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.errors import RigError
from rig.predict import Prediction
from rig.protocol import Protocol, protocol_from_resolved
from rig.report.claims import ClaimsResult
from rig.report.compare import (
    PairResult,
    compare_conditions,
    planned_pairs,
    verdict,
    verdict_numbers,
)
from rig.report.descriptors import read_descriptors
from rig.report.labels import has_counterweight, shown_labels
from rig.report.model import predictions
from rig.report.results import ConditionResult, TrialEntry
from rig.session import SESSION_FILE, Session, load_session
from rig.stats import (
    PooledComparison,
    PredictiveCheck,
    TrendFit,
    compare_success,
    holm,
    logistic_trend,
    pooled_comparison,
    predictive_check,
    summarize_condition,
)
from rig.stats import TrialRow as StatsRow
from sim_model.executor import Executor

ALPHA = 0.05
TESTS = ("fisher", "boschloo")
MIN_POOLED = 2
"""Conditions with a prediction the pooled rig-against-model test needs (one is its row)."""


EXIT_BAD_INPUT = 2
"""``ReportError.status`` for input that is not a session (the CLI's usage-error status)."""


class ReportError(RigError):
    """The report cannot be made; the message is one line saying what to do. ``status`` is
    the exit status the CLI should return (1: the report failed, 2: bad input)."""

    def __init__(self, message: str, status: int = 1):
        super().__init__(message, status)
        self.status = status


def _check_session_dir(dir: Path) -> None:
    """ReportError (status 2) unless ``dir`` is a session directory."""
    hint = "give the directory rig run printed (logs/<session>)"
    if not dir.is_dir():
        raise ReportError(f"{dir}: no such session directory: {hint}", status=EXIT_BAD_INPUT)
    if not (dir / SESSION_FILE).is_file():
        raise ReportError(
            f"{dir}: not a session directory (no {SESSION_FILE}): {hint}", status=EXIT_BAD_INPUT
        )


@dataclass(frozen=True)
class ReportOptions:
    """What ``rig report`` was asked for."""

    out: Path | None = None
    """Output folder (default: SESSION_DIR/report)."""
    model_trials: int | None = None
    """Monte Carlo launches per condition (default: the protocol's model_trials)."""
    cache_dir: Path | None = None
    test: str = "fisher"
    jeffreys: bool = False
    """Jeffreys instead of Wilson intervals for the rig's success rates."""
    trial: int | None = None
    """The trial whose heel-strike periods are plotted (default: the longest success)."""
    model: bool = True
    show_progress: bool = True
    executor: Executor | None = None
    """Runs the model's predictions (default: the local pool, all cores)."""
    calibration: Path | None = None
    """A ``rig calibrate`` file: its model is predicted beside the nominal one."""
    claims: str = "paper"
    """The claims file tested against the session (``rig.report.claims``): a path, a name
    in targets/ (``paper``), or ``none``."""


@dataclass
class Report:
    """Everything the writers show."""

    session: Session
    protocol: Protocol
    options: ReportOptions
    trials: list[TrialEntry]
    """In trials.csv's order (the order they ran)."""
    conditions: list[ConditionResult]
    """In condition order (index 1, 2, ...): every per-condition table, plot and CSV."""
    trend: TrendFit
    chosen: TrialEntry | None
    model_trials: int
    warnings: list[str] = field(default_factory=list)
    calibration: str | None = None
    """The calibration file the calibrated predictions came from (None: none)."""
    comparisons: list[PairResult] = field(default_factory=list)
    """Conditions against each other (``compare:``, or Model 2 against Model 1)."""
    equivalence_margin: float = math.nan
    """The margin of the equivalence tests (the protocol's ``report.equivalence_margin``)."""
    claims: ClaimsResult | None = None
    """The claims file's claims tested on this session (None: ``--claims none``)."""
    pooled: PooledComparison | None = None
    """The rig against the model over the conditions with a prediction (None: fewer than
    ``MIN_POOLED`` of them)."""

    @property
    def ci_method(self) -> str:
        return "jeffreys" if self.options.jeffreys else "wilson"

    @property
    def name(self) -> str:
        return str(self.session.meta.get("session_id") or self.session.dir.name)

    def meta(self, key: str, default: Any = "") -> Any:
        return self.session.meta.get(key, default)


def _protocol(session: Session) -> Protocol:
    resolved = session.meta.get("protocol")
    if not isinstance(resolved, dict):
        raise ReportError(
            f"{session.dir}: session.yaml has no protocol; it was not written by `rig run`"
        )
    try:
        return protocol_from_resolved(resolved)
    except Exception as e:  # noqa: BLE001 - ProtocolError and friends: say which
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ReportError(f"{session.dir}: session.yaml's protocol is invalid ({first})") from None


def _stats_row(t: TrialEntry) -> StatsRow:
    e = t.desc.energy_per_step_j
    return StatsRow(
        outcome=t.row.outcome,
        reason=t.row.reason,
        steps=t.row.steps,
        mean_speed_m_s=t.row.mean_speed_m_s,
        mean_stride_m=t.row.mean_stride_m,
        step_periods_s=t.desc.periods_s,
        energy_per_step_j=e if math.isfinite(e) else None,
    )


def _step_check(observed: tuple[int, ...], pred: Prediction | None) -> PredictiveCheck | None:
    """The condition's step counts against a model's launches (capped at its min_steps)."""
    if pred is None or not pred.steps_reached or not observed:
        return None
    return predictive_check(observed, pred.steps_reached, pred.min_steps)


def _choose_trial(trials: list[TrialEntry], wanted: int | None) -> TrialEntry | None:
    with_data = [t for t in trials if t.desc.data == "ok" and t.desc.n_steps_logged > 0]
    if wanted is not None:
        same = [t for t in trials if t.row.trial == wanted]
        if not same:
            raise ReportError(f"--trial {wanted}: no such trial in trials.csv")
        usable = [t for t in same if t in with_data]
        if not usable:
            raise ReportError(f"--trial {wanted}: the trial has no per-step data to plot")
        return max(usable, key=lambda t: t.row.attempt)

    def key(t: TrialEntry) -> tuple[int, int]:
        return (t.row.steps, -t.row.trial)

    succ = [t for t in with_data if t.row.outcome == "success"]
    pool = succ or with_data
    return max(pool, key=key) if pool else None


def _compare(conds: list[ConditionResult], method: str) -> None:
    for c in conds:
        p = c.prediction
        if p is not None and c.summary.trials > 0:
            c.p_value = compare_success(
                c.summary.successes, c.summary.trials, p.successes, p.n_trials, method
            )
    adjusted, reject = holm([c.p_value for c in conds], ALPHA)
    for c, adj, rej in zip(conds, adjusted, reject, strict=True):
        c.p_holm = float(adj)
        c.agree = None if math.isnan(c.p_value) else not bool(rej)


def _judge_against_model(conds: list[ConditionResult], margin: float, alpha: float) -> None:
    """Fill each condition's difference, TOST, power and verdict (``agree`` must be set: the
    exact test's Holm-corrected decision). Holm's correction of the TOST p-values runs over the
    conditions that have one, as the exact test's does."""
    for c in conds:
        p = c.prediction
        if p is None or c.summary.trials == 0:
            continue
        v = verdict_numbers(c.summary.successes, c.summary.trials, p.successes, p.n_trials, margin)
        c.difference, c.diff_ci_low, c.diff_ci_high = v.difference, v.diff_ci_low, v.diff_ci_high
        c.tost_p, c.power = v.tost_p, v.power
    adjusted, reject = holm([c.tost_p for c in conds], alpha)
    for c, adj, eq in zip(conds, adjusted, reject, strict=True):
        c.tost_p_holm = float(adj)
        if not math.isnan(c.p_value):
            c.verdict = verdict(c.agree is False, bool(eq), margin)


def _pooled(conds: list[ConditionResult]) -> PooledComparison | None:
    """Every condition with a prediction and a finished trial, as one stratum each: a bias
    shared by all of them shows here where each row alone is inconclusive."""
    strata = [
        (c.summary.successes, c.summary.trials, c.prediction.successes, c.prediction.n_trials)
        for c in conds
        if c.prediction is not None and c.summary.trials > 0 and c.prediction.n_trials > 0
    ]
    return pooled_comparison(strata) if len(strata) >= MIN_POOLED else None


def build_report(session_dir: Path, options: ReportOptions | None = None) -> Report:
    """Read the session, run (or fetch) the model and compute every statistic."""
    options = options or ReportOptions()
    if options.test not in TESTS:
        raise ReportError(f"--test {options.test}: use one of {', '.join(TESTS)}")
    _check_session_dir(Path(session_dir))
    session = load_session(Path(session_dir))
    if not session.trials:
        raise ReportError(f"{session.dir}: no finished trials yet: run `rig run` first")
    protocol = _protocol(session)
    warnings: list[str] = []
    trials = []
    for row in session.trials:
        desc, warning = read_descriptors(session, row)
        if warning:
            warnings.append(warning)
        trials.append(TrialEntry(row, desc))
    chosen = _choose_trial(trials, options.trial)
    if all(not t.finished for t in trials):
        warnings.append("every trial was aborted: there is no success rate to report")

    n_model = protocol.model_trials if options.model_trials is None else options.model_trials
    if options.model and n_model < 1:
        raise ReportError(f"--model-trials {n_model}: need at least 1 (or --no-model)")
    preds = (
        predictions(
            protocol, n_model, options.cache_dir, options.show_progress, executor=options.executor
        )
        if options.model
        else {}
    )
    cal_preds, held_out, cal_protocol = {}, (), None
    calibration = options.calibration or protocol.model_calibration
    if calibration is not None and options.model:
        from rig.calibrate import calibrated_protocol

        cal_protocol, held_out = calibrated_protocol(protocol, Path(calibration))
        cal_preds = predictions(
            cal_protocol, n_model, options.cache_dir, options.show_progress,
            executor=options.executor,
        )  # fmt: skip
    known = {c.index for c in protocol.conditions}
    extra = sorted({t.row.condition for t in trials} - known)
    for i in extra:
        warnings.append(f"condition {i} is in trials.csv but not in the protocol: no model")
    conds = []
    for c in [*protocol.conditions, *extra]:
        index = c if isinstance(c, int) else c.index
        mine = [t for t in trials if t.row.condition == index]
        first = mine[0].row if mine else None
        conds.append(
            ConditionResult(
                index=index,
                label=first.condition_label if isinstance(c, int) else c.label,
                m_c_kg=first.m_c_kg if isinstance(c, int) else c.m_c_kg,
                l_6_m=first.l_6_m if isinstance(c, int) else c.l_6_m,
                theta_c_rad=first.theta_c_rad if isinstance(c, int) else c.theta_c_rad,
                summary=summarize_condition(
                    [_stats_row(t) for t in mine], jeffreys=options.jeffreys
                ),
                prediction=preds.get(index),
                calibrated=cal_preds.get(index),
                held_out=index in held_out,
                total_mass_kg=(
                    math.nan if isinstance(c, int) else protocol.params_for(c).total_mass_kg
                ),
                max_steps_reached=max((t.row.steps for t in mine if t.finished), default=None),
                steps_observed=tuple(t.row.steps for t in mine if t.finished),
            )
        )
    for c in conds:
        c.check_nominal = _step_check(c.steps_observed, c.prediction)
        c.check_calibrated = _step_check(c.steps_observed, c.calibrated)
    conds.sort(key=lambda c: c.index)  # condition order, whatever order the trials ran in
    shown = shown_labels((c.index, c.label, c.m_c_kg) for c in conds)
    for c in conds:
        c.shown_label = shown[c.index]
    _compare(conds, options.test)
    margin = protocol.report_settings.equivalence_margin
    _judge_against_model(conds, margin, ALPHA)
    comparisons = compare_conditions(planned_pairs(protocol), conds, options.test, ALPHA)
    claims = _claims(options, protocol, conds, trials, n_model, cal_protocol)
    done = [t.row for t in trials if t.finished and has_counterweight(t.row.m_c_kg)]
    trend = logistic_trend(
        [r.outcome == "success" for r in done],
        [r.l_6_m for r in done],
        [r.m_c_kg for r in done],
    )
    return Report(
        session=session,
        protocol=protocol,
        options=options,
        trials=trials,
        conditions=conds,
        trend=trend,
        chosen=chosen,
        model_trials=n_model if options.model else 0,
        warnings=warnings,
        calibration=str(calibration) if cal_preds else None,
        comparisons=comparisons,
        equivalence_margin=margin,
        claims=claims,
        pooled=_pooled(conds),
    )


def _claims(options: ReportOptions, protocol: Protocol, conds, trials, n_model: int,
            cal_protocol: Protocol | None) -> ClaimsResult | None:  # fmt: skip
    """The claims file's claims on this session; the model walked past min_steps for the
    steps claims that count further (cached like every prediction)."""
    from rig.report.claims import capped_protocol, evaluate_claims, step_caps
    from rig.targets import TargetsError, load_targets

    if options.claims == "none":
        return None
    try:
        targets = load_targets(options.claims, for_fit=False)
    except TargetsError as e:
        msg = str(e).replace("--targets", "--claims")
        raise ReportError(msg if msg.startswith("--claims") else f"--claims: {msg}",
                          status=EXIT_BAD_INPUT) from None  # fmt: skip
    capped: dict[str, dict] = {"nominal": {}, "calibrated": {}}
    caps = step_caps(targets, protocol) if options.model else {}
    for which, base in (("nominal", protocol), ("calibrated", cal_protocol)):
        cut = capped_protocol(base, caps) if base is not None else None
        if cut is not None:
            capped[which] = predictions(cut, n_model, options.cache_dir, options.show_progress,
                                        executor=options.executor)  # fmt: skip
    return evaluate_claims(targets, protocol, conds, trials, options.jeffreys,
                           capped["nominal"], capped["calibrated"])  # fmt: skip
