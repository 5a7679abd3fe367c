"""The model's prediction for each condition of the session's protocol (``rig.predict``).

Same success criterion (``success.min_steps``), launch distribution and seed as the protocol,
``model_trials`` Monte Carlo launches (``--model-trials`` overrides it for a quick look),
parallel workers (``executor``: the local pool by default, or a Dask cluster with
``--scheduler``) and the on-disk cache, so a second report costs nothing.

Progress goes to stderr: rich's bar on a terminal; when stderr is not a terminal (piped,
redirected to a log, CI) one plain line per condition and a final "model: done in 12.3 s",
since the bar would stay silent there for the whole run.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TextIO

from rig.predict import Prediction, PredictionRequest, predict_many
from rig.protocol import Protocol
from rig.report.labels import shown_labels
from sim_model.executor import Executor


def requests(protocol: Protocol) -> list[PredictionRequest]:
    """One request per condition, in the protocol's order, labelled as the pages label
    the condition (the label is not part of the cache key)."""
    shown = shown_labels((c.index, c.label, c.m_c_kg) for c in protocol.conditions)
    return [
        PredictionRequest(
            params=protocol.params_for(c),
            min_steps=protocol.success.min_steps,
            launch=protocol.launch,
            label=shown[c.index],
            disturbance=protocol.model_disturbance,
        )
        for c in protocol.conditions
    ]


def predictions(
    protocol: Protocol,
    n_trials: int | None = None,
    cache_dir: Path | None = None,
    show_progress: bool = True,
    stream: TextIO | None = None,
    executor: Executor | None = None,
    use_cache: bool = True,
) -> dict[int, Prediction]:
    """Condition index -> prediction, with progress on ``stream`` (default stderr): a rich
    bar on a terminal, plain lines otherwise (see the module docstring). ``executor`` runs
    the model (default: the local pool, all cores)."""
    n = protocol.model_trials if n_trials is None else n_trials
    reqs = requests(protocol)
    stream = sys.stderr if stream is None else stream
    if show_progress and not _isatty(stream):
        preds = _with_plain_progress(reqs, n, protocol.seed, cache_dir, stream, executor, use_cache)
    else:
        preds = predict_many(
            reqs,
            n_trials=n,
            seed=protocol.seed,
            workers=None,
            cache_dir=cache_dir,
            show_progress=show_progress,
            executor=executor,
            use_cache=use_cache,
        )
    return {c.index: p for c, p in zip(protocol.conditions, preds, strict=True)}


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or closed
        return False


def _with_plain_progress(
    reqs: list[PredictionRequest],
    n: int,
    seed: int,
    cache_dir: Path | None,
    stream: TextIO,
    executor: Executor | None,
    use_cache: bool = True,
) -> list[Prediction]:
    """The predictions as one batch (the same seed for each condition, as predict_many
    does): a line per condition before, and one at the end."""
    start = time.monotonic()
    for i, r in enumerate(reqs, start=1):
        name = f" ({r.label})" if r.label else ""
        print(f"model: condition {i}/{len(reqs)}{name}: {n} launches ...", file=stream, flush=True)
    out = predict_many(
        reqs,
        n_trials=n,
        seed=seed,
        workers=None,
        cache_dir=cache_dir,
        show_progress=False,
        executor=executor,
        use_cache=use_cache,
    )
    print(f"model: done in {time.monotonic() - start:.1f} s", file=stream, flush=True)
    return out
