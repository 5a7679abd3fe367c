"""The model's prediction for each condition of a session, cached on disk.

For one condition (walker parameters, success criterion ``min_steps``, launch distribution)
the prediction is the Monte Carlo success probability of ``sim_model.montecarlo.survival``
(seeded per trial, so reproducible whatever the number of workers) with its Wilson interval,
and the condition's steady gait from ``sim_model.gait.find_limit_cycle``.

Launches scatter around the rig's launch state, ``sim_model.montecarlo.launch_centre`` (the
state the virtual robot launches from too). Conditions without a limit cycle: the Monte Carlo
still runs, around the default guess. That is the honest prediction for the experiment,
which counts ``min_steps`` heel strikes, not a steady gait: a walker with no periodic gait
can still walk a few steps on its transient (and usually falls, which the Monte Carlo then
says). ``walks`` is False, ``no_gait_reason`` gives the limit-cycle search's failure, and the
gait fields are nan.

The Monte Carlo takes seconds per condition, so predictions are cached: one JSON file per key,
the sha256 of a canonical JSON of the parameters, criterion, launch, number of trials, seed and
the installed walker-rig version and a format number (bumped when the prediction changes).
The worker count and the executor are not in the key: they do not change the result.

Several conditions are computed as one batch on a ``sim_model.executor.Executor`` (the local
process pool by default, or a Dask cluster): first every condition's limit cycle (one task
each), then every condition's Monte Carlo chunks together, so the workers stay busy across
conditions.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rig.atomic import atomic_write_text
from rig.stats import wilson_interval
from rig.version import software_version
from sim_model.executor import Executor, local_executor, model_fingerprint
from sim_model.launch import NO_DISTURBANCE, LaunchDistribution, StepDisturbance
from sim_model.montecarlo import ConditionGait, SurvivalJob, condition_gait, survival_many
from sim_model.params import WalkerParams

#: Bumped when the cached JSON's layout changes.
CACHE_FORMAT = 3  # 2: launches around launch_centre; 3: eigenvalues_abs

ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True)
class Prediction:
    """The model's success probability for one condition, and its steady gait."""

    p_success: float
    """Fraction of the Monte Carlo launches that walked ``min_steps`` heel strikes."""
    ci_low: float
    ci_high: float
    """Wilson 95 % interval of p_success (Monte Carlo sampling error only)."""
    n_trials: int
    successes: int
    failures: dict[str, int]
    """How the launches that fell, fell (hybrid simulator reasons) -> count."""
    min_steps: int
    seed: int
    steps_reached: tuple[int, ...]
    """Heel strikes each launch reached, capped at min_steps (for the model's step survival:
    launches at min_steps are censored, the others fell)."""
    walks: bool
    """True if the condition has a limit cycle (stable or not)."""
    no_gait_reason: str
    """Why the limit-cycle search failed ('' if it walks)."""
    speed_m_s: float
    stride_m: float
    """Step length: the contact point's advance over one step (rolling included)."""
    period_s: float
    energy_per_step_j: float
    """Restored mechanical energy: net actuator work per step (= heel-strike loss)."""
    specific_resistance: float
    """energy_per_step_j / (M g stride)."""
    max_abs_eigenvalue: float
    stable: bool
    """All step-map eigenvalues inside the unit circle (False without a gait)."""
    eigenvalues_abs: tuple[float, ...] = ()
    """|eigenvalues| of the step map at the limit cycle, largest first (empty without a gait)."""
    cache_key: str = ""
    from_cache: bool = field(default=False, compare=False)
    """True if this came from the cache (not part of the prediction itself)."""


@dataclass(frozen=True)
class PredictionRequest:
    """One condition to predict (``predict_many`` also takes plain 3-tuples)."""

    params: WalkerParams
    min_steps: int
    launch: LaunchDistribution
    label: str = ""
    disturbance: StepDisturbance = NO_DISTURBANCE
    """Per-step disturbances the model walks with (none: only the launch can fell it)."""


def default_cache_dir() -> Path:
    """``$WALKER_RIG_CACHE`` if set (used as the predictions directory itself), else
    ``~/.cache/walker-rig/predictions``."""
    env = os.environ.get("WALKER_RIG_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "walker-rig" / "predictions"


def _floats(d: dict) -> dict:
    """Numbers as floats, so m_c=0 and m_c=0.0 give the same key."""
    return {
        k: float(v) if isinstance(v, int | float) and not isinstance(v, bool) else v
        for k, v in d.items()
    }


def model_source_hash() -> str:
    """sha256 of the model's source files: an edit to sim_model/ (which an editable
    install does not turn into a new version) makes new predictions
    (``sim_model.executor.model_fingerprint``, which Dask workers are checked against)."""
    return model_fingerprint()


def cache_key(
    params: WalkerParams,
    min_steps: int,
    launch: LaunchDistribution,
    n_trials: int,
    seed: int,
    version: str | None = None,
    disturbance: StepDisturbance = NO_DISTURBANCE,
) -> str:
    """sha256 of the canonical JSON of everything the prediction depends on (a
    disturbance only when there is one, so that the keys of undisturbed predictions stay
    what they were)."""
    doc = {
        "format": CACHE_FORMAT,
        "params": _floats(dataclasses.asdict(params)),
        "min_steps": int(min_steps),
        "launch": _floats(dataclasses.asdict(launch)),
        "n_trials": int(n_trials),
        "seed": int(seed),
        "version": software_version() if version is None else version,
        "model_source": model_source_hash(),
    }
    if disturbance.active:
        doc["disturbance"] = _floats(dataclasses.asdict(disturbance))
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _load(path: Path, key: str) -> Prediction | None:
    """The cached prediction, or None if missing, corrupt or for another key."""
    try:
        data = json.loads(path.read_text())
        if data.pop("cache_key") != key:
            return None
        data.pop("from_cache", None)
        data["steps_reached"] = tuple(int(v) for v in data["steps_reached"])
        data["failures"] = {str(k): int(v) for k, v in data["failures"].items()}
        data["eigenvalues_abs"] = tuple(float(v) for v in data["eigenvalues_abs"])
        return Prediction(**data, cache_key=key, from_cache=True)
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None


def _store(path: Path, pred: Prediction) -> None:
    """Write atomically (``rig.atomic``); a cache that cannot be written is a warning."""
    data = dataclasses.asdict(pred)
    data.pop("from_cache")
    data["steps_reached"] = list(pred.steps_reached)
    data["eigenvalues_abs"] = list(pred.eigenvalues_abs)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(data, indent=1, sort_keys=True))
    except OSError as e:
        warnings.warn(f"could not cache the prediction in {path}: {e}", stacklevel=3)


def _prediction(min_steps: int, seed: int, g: ConditionGait, mc, key: str) -> Prediction:
    nan = math.nan
    lo, hi = wilson_interval(mc.successes, mc.n_trials)
    gait = g.gait
    return Prediction(
        p_success=float(mc.p_success),
        ci_low=lo,
        ci_high=hi,
        n_trials=int(mc.n_trials),
        successes=int(mc.successes),
        failures=dict(sorted((str(k), int(v)) for k, v in mc.failures.items())),
        min_steps=int(min_steps),
        seed=int(seed),
        steps_reached=tuple(int(v) for v in mc.steps_reached),
        walks=g.walks,
        no_gait_reason=g.reason,
        speed_m_s=float(gait.speed_m_s) if gait else nan,
        stride_m=float(gait.step_length_m) if gait else nan,
        period_s=float(gait.step_period_s) if gait else nan,
        energy_per_step_j=float(gait.restored_energy_j) if gait else nan,
        specific_resistance=float(gait.specific_resistance) if gait else nan,
        max_abs_eigenvalue=float(g.eigenvalues_abs[0]) if g.eigenvalues_abs else nan,
        stable=g.stable,
        eigenvalues_abs=g.eigenvalues_abs,
        cache_key=key,
    )


def compute_many(
    reqs: Sequence[PredictionRequest],
    n_trials: int,
    seed: int,
    executor: Executor,
    keys: Sequence[str] | None = None,
    progress: ProgressFn | None = None,
    stage: Callable[[str], None] | None = None,
) -> list[Prediction]:
    """The predictions of ``reqs``, computed (no cache) as one batch on ``executor``: the
    limit cycles, one task per condition, then every Monte Carlo chunk. ``progress(done,
    total)`` counts launches; ``stage(text)`` names each phase."""
    if not reqs:
        return []
    keys = list(keys) if keys is not None else [""] * len(reqs)
    if stage:
        stage(f"limit cycles of {len(reqs)} condition{'s' if len(reqs) != 1 else ''}")
    gaits = executor.map(condition_gait, [r.params for r in reqs])
    jobs = [
        SurvivalJob(
            r.params, r.min_steps, n_trials, r.launch, seed, g.centre, disturbance=r.disturbance
        )  # fmt: skip
        for r, g in zip(reqs, gaits, strict=True)
    ]
    if stage:
        stage(f"{len(reqs)} x {n_trials} launches on {executor.describe()}")
    mcs = survival_many(jobs, executor, progress=progress)
    return [
        _prediction(r.min_steps, seed, g, mc, k)
        for r, g, mc, k in zip(reqs, gaits, mcs, keys, strict=True)
    ]


def predict(
    params: WalkerParams,
    min_steps: int,
    launch: LaunchDistribution,
    n_trials: int,
    seed: int,
    workers: int | None = None,
    cache_dir: Path | None = None,
    progress: ProgressFn | None = None,
    use_cache: bool = True,
    executor: Executor | None = None,
) -> Prediction:
    """The prediction for one condition, from the cache if it holds it.

    ``progress(done, total)`` is called as Monte Carlo launches finish (once, with
    (n_trials, n_trials), on a cache hit). A corrupt or unreadable cache file is ignored and
    rewritten; a cache that cannot be written only warns. ``executor`` runs the tasks
    (default: a local pool of ``workers`` processes, or in process with ``workers=1``).
    """
    req = PredictionRequest(params, min_steps, launch)
    return predict_many(
        [req], n_trials, seed, workers, cache_dir, False, use_cache, executor, progress
    )[0]


def predict_many(
    items: Sequence[PredictionRequest | tuple],
    n_trials: int,
    seed: int,
    workers: int | None = None,
    cache_dir: Path | None = None,
    show_progress: bool = True,
    use_cache: bool = True,
    executor: Executor | None = None,
    progress: ProgressFn | None = None,
) -> list[Prediction]:
    """Predictions for several conditions, in order: the cached ones from the cache, the
    others computed as one batch (``compute_many``) on ``executor`` (default: a local pool
    of ``workers`` processes, closed afterwards). A rich progress bar on stderr with
    ``show_progress``; else ``progress(done, total)`` in launches, cache hits included.

    Items are PredictionRequests or (params, min_steps, launch) tuples. Every condition uses
    the same seed: common random numbers, so differences between conditions are not launch
    noise.
    """
    reqs = [it if isinstance(it, PredictionRequest) else PredictionRequest(*it) for it in items]
    keys = [
        cache_key(r.params, r.min_steps, r.launch, n_trials, seed, disturbance=r.disturbance)
        for r in reqs
    ]
    root = Path(cache_dir or default_cache_dir())
    out: list[Prediction | None] = [None] * len(reqs)
    if use_cache:
        for i, k in enumerate(keys):
            out[i] = _load(root / f"{k}.json", k)
    todo = [i for i, p in enumerate(out) if p is None]
    total = max(1, len(reqs) * n_trials)
    cached = (len(reqs) - len(todo)) * n_trials

    def run(tick: ProgressFn | None, stage: Callable[[str], None] | None) -> None:
        if tick and cached:
            tick(cached, total)
        if not todo:
            return
        own = executor is None
        ex = local_executor(workers=workers) if own else executor
        try:
            done = compute_many(
                [reqs[i] for i in todo],
                n_trials,
                seed,
                ex,
                [keys[i] for i in todo],
                progress=(lambda d, t: tick(cached + d, total)) if tick else None,
                stage=stage,
            )
        finally:
            if own:
                ex.close()
        for i, p in zip(todo, done, strict=True):
            out[i] = p
            if use_cache:
                _store(root / f"{keys[i]}.json", p)

    if not show_progress:
        if progress is not None:
            run(lambda d, t: progress(min(d, total), total), None)
        else:
            run(None, None)
        return out  # type: ignore[return-value]
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("model predictions", total=total)
        run(
            lambda d, t: bar.update(task, completed=d),
            lambda text: bar.update(task, description=f"model: {text}"),
        )
        bar.update(task, completed=total)
    return out  # type: ignore[return-value]
