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
The worker count is not in the key: it does not change the result.
"""

from __future__ import annotations

import dataclasses
import functools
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
from sim_model.gait import NoGaitError, find_limit_cycle
from sim_model.launch import LaunchDistribution
from sim_model.montecarlo import launch_centre, survival
from sim_model.params import WalkerParams

#: Bumped when the cached JSON's layout changes.
CACHE_FORMAT = 2  # 2: launches around launch_centre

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


@functools.cache
def model_source_hash() -> str:
    """sha256 of the model's source files: an edit to sim_model/ (which an editable
    install does not turn into a new version) makes new predictions."""
    import sim_model

    root = Path(sim_model.__file__).parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def cache_key(
    params: WalkerParams,
    min_steps: int,
    launch: LaunchDistribution,
    n_trials: int,
    seed: int,
    version: str | None = None,
) -> str:
    """sha256 of the canonical JSON of everything the prediction depends on."""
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
        return Prediction(**data, cache_key=key, from_cache=True)
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None


def _store(path: Path, pred: Prediction) -> None:
    """Write atomically (``rig.atomic``); a cache that cannot be written is a warning."""
    data = dataclasses.asdict(pred)
    data.pop("from_cache")
    data["steps_reached"] = list(pred.steps_reached)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(data, indent=1, sort_keys=True))
    except OSError as e:
        warnings.warn(f"could not cache the prediction in {path}: {e}", stacklevel=3)


def _compute(
    params: WalkerParams,
    min_steps: int,
    launch: LaunchDistribution,
    n_trials: int,
    seed: int,
    workers: int | None,
    progress: ProgressFn | None,
    key: str,
) -> Prediction:
    nan = math.nan
    try:
        lc = find_limit_cycle(params)
    except NoGaitError as e:
        lc, reason = None, e.reason
    else:
        reason = ""
    centre = launch_centre(params)  # the rig's launch: straight stance leg, cycle's rates
    mc = survival(
        params,
        min_steps=min_steps,
        n_trials=n_trials,
        launch=launch,
        seed=seed,
        workers=workers,
        centre=centre,
        progress=progress,
    )
    lo, hi = wilson_interval(mc.successes, mc.n_trials)
    gait = lc.gait if lc is not None else None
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
        walks=lc is not None,
        no_gait_reason=reason,
        speed_m_s=float(gait.speed_m_s) if gait else nan,
        stride_m=float(gait.step_length_m) if gait else nan,
        period_s=float(gait.step_period_s) if gait else nan,
        energy_per_step_j=float(gait.restored_energy_j) if gait else nan,
        specific_resistance=float(gait.specific_resistance) if gait else nan,
        max_abs_eigenvalue=float(lc.eigenvalues_abs[0]) if lc is not None else nan,
        stable=bool(lc.stable) if lc is not None else False,
        cache_key=key,
    )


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
) -> Prediction:
    """The prediction for one condition, from the cache if it holds it.

    ``progress(done, total)`` is called as Monte Carlo launches finish (once, with
    (n_trials, n_trials), on a cache hit). A corrupt or unreadable cache file is ignored and
    rewritten; a cache that cannot be written only warns.
    """
    key = cache_key(params, min_steps, launch, n_trials, seed)
    path = Path(cache_dir or default_cache_dir()) / f"{key}.json"
    if use_cache:
        hit = _load(path, key)
        if hit is not None:
            if progress:
                progress(n_trials, n_trials)
            return hit
    pred = _compute(params, min_steps, launch, n_trials, seed, workers, progress, key)
    if use_cache:
        _store(path, pred)
    return pred


def predict_many(
    items: Sequence[PredictionRequest | tuple],
    n_trials: int,
    seed: int,
    workers: int | None = None,
    cache_dir: Path | None = None,
    show_progress: bool = True,
    use_cache: bool = True,
) -> list[Prediction]:
    """Predictions for several conditions, in order, with a rich progress bar on stderr.

    Items are PredictionRequests or (params, min_steps, launch) tuples. Every condition uses
    the same seed: common random numbers, so differences between conditions are not launch
    noise.
    """
    reqs = [it if isinstance(it, PredictionRequest) else PredictionRequest(*it) for it in items]
    if not show_progress:
        return [
            predict(
                r.params, r.min_steps, r.launch, n_trials, seed, workers, cache_dir, None, use_cache
            )
            for r in reqs
        ]
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    out: list[Prediction] = []
    columns = (
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("model predictions", total=max(1, len(reqs) * n_trials))
        for i, r in enumerate(reqs):
            offset = i * n_trials
            name = r.label or f"condition {i + 1}"
            bar.update(task, description=f"model: {name} ({i + 1}/{len(reqs)})")

            def tick(done: int, total: int, offset: int = offset) -> None:
                bar.update(task, completed=offset + done)

            out.append(
                predict(
                    r.params,
                    r.min_steps,
                    r.launch,
                    n_trials,
                    seed,
                    workers,
                    cache_dir,
                    tick,
                    use_cache,
                )
            )
            bar.update(task, completed=offset + n_trials)
    return out
