"""The session plan: a protocol's conditions x repetitions, in the order they run.

``sequential`` runs every repetition of condition 1, then of condition 2, ...
(fewest counterweight changes); ``randomized-blocks`` runs R blocks, each a
random permutation of all conditions, so that slow drift (batteries, the
operator's launch, the floor) spreads evenly over the conditions.

Everything random comes from numpy ``SeedSequence(protocol.seed, spawn_key=...)``:
the same protocol and seed give the same plan and the same trial seeds on every
machine and Python version, and a resumed session re-derives exactly the plan
it started with. Spawn keys: ``(0, block)`` for block permutations, ``(trial,)``
(trial >= 1) for trial seeds, ``(trial, attempt)`` for repeats of aborted trials.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.protocol import MAX_TRIALS, Condition, Protocol


@dataclass(frozen=True)
class PlannedTrial:
    """One trial of the plan, before it runs."""

    trial: int
    """1-based position in the session."""
    condition: Condition
    repetition: int
    """1-based: the how-manieth run of this condition (randomized-blocks: the block)."""
    seed: int
    """The trial's own seed (the virtual robot's launch and noise), from trial_seed."""
    new_condition: bool = False
    """The condition differs from the previous trial's (True for the first trial)."""
    change_counterweights: bool = False
    """The operator must fit other counterweights before it (True for the first trial:
    fit them). False when only non-counterweight parameters (A, T_set, ...) change."""


def trial_seed(protocol_seed: int, trial: int, attempt: int = 1) -> int:
    """A 32-bit seed for one trial, stable across runs, machines and Python versions.

    ``attempt`` > 1 (a repeat of an aborted trial) gets a fresh, equally stable seed.
    """
    key = (trial,) if attempt == 1 else (trial, attempt)
    ss = np.random.SeedSequence(protocol_seed, spawn_key=key)
    return int(ss.generate_state(1, np.uint32)[0])


def block_order(protocol_seed: int, block: int, n_conditions: int) -> list[int]:
    """0-based condition positions of one randomized block (block is 1-based)."""
    rng = np.random.default_rng(np.random.SeedSequence(protocol_seed, spawn_key=(0, block)))
    return [int(i) for i in rng.permutation(n_conditions)]


def plan_trials(protocol: Protocol) -> list[PlannedTrial]:
    """Every trial of the session, in order; deterministic in the protocol and its seed.

    ValueError for more than MAX_TRIALS trials: validation refuses such a protocol, but a
    Protocol changed in Python (``dataclasses.replace``) is not validated again.
    """
    conds = protocol.conditions
    reps = protocol.repetitions
    if protocol.n_trials > MAX_TRIALS:
        raise ValueError(
            f"{len(conds)} conditions x {reps} repetitions = {protocol.n_trials} trials; "
            f"at most {MAX_TRIALS} in a session"
        )
    if protocol.order == "sequential":
        pairs = [(c, r) for c in conds for r in range(1, reps + 1)]
    elif protocol.order == "randomized-blocks":
        pairs = [
            (conds[i], b)
            for b in range(1, reps + 1)
            for i in block_order(protocol.seed, b, len(conds))
        ]
    else:
        raise ValueError(f"unknown order {protocol.order!r}")
    plan = []
    prev: Condition | None = None
    for n, (cond, rep) in enumerate(pairs, start=1):
        plan.append(
            PlannedTrial(
                trial=n,
                condition=cond,
                repetition=rep,
                seed=trial_seed(protocol.seed, n),
                new_condition=prev is None or cond.index != prev.index,
                change_counterweights=prev is None
                or cond.counterweight_key != prev.counterweight_key,
            )
        )
        prev = cond
    return plan
