"""The model's prediction for each condition of the session's protocol (``rig.predict``).

Same success criterion (``success.min_steps``), launch distribution and seed as the protocol,
``model_trials`` Monte Carlo launches (``--model-trials`` overrides it for a quick look),
parallel workers and the on-disk cache, so a second report costs nothing.
"""

from __future__ import annotations

from pathlib import Path

from rig.predict import Prediction, PredictionRequest, predict_many
from rig.protocol import Protocol


def requests(protocol: Protocol) -> list[PredictionRequest]:
    """One request per condition, in the protocol's order."""
    return [
        PredictionRequest(
            params=protocol.params_for(c),
            min_steps=protocol.success.min_steps,
            launch=protocol.launch,
            label=c.label,
        )
        for c in protocol.conditions
    ]


def predictions(
    protocol: Protocol,
    n_trials: int | None = None,
    cache_dir: Path | None = None,
    show_progress: bool = True,
) -> dict[int, Prediction]:
    """Condition index -> prediction (progress bar on stderr)."""
    n = protocol.model_trials if n_trials is None else n_trials
    preds = predict_many(
        requests(protocol),
        n_trials=n,
        seed=protocol.seed,
        workers=None,
        cache_dir=cache_dir,
        show_progress=show_progress,
    )
    return {c.index: p for c, p in zip(protocol.conditions, preds, strict=True)}
