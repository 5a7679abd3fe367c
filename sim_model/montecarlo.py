"""Monte Carlo of launches: the probability of walking N steps.

In the experiment the walker is placed and pushed by hand, so its first state
scatters around the gait it should join. ``LaunchDistribution`` models that
scatter as independent Gaussian errors on the post-impact state's angle and
rates around the limit cycle. Each trial draws from its own generator, seeded
by (seed, trial index), so results do not depend on the number of workers.

A trial only has to decide how many steps a launch walks, so by default it runs
on the outcome path (``sim_model.hybrid.walk_outcomes``: the whole trial in one
compiled call, at ``OUTCOME_RTOL``); ``exact=True`` walks each trial with
``simulate`` at the model's rtol 1e-9, as the limit cycle and the gait do.
``tests/sim_model/test_montecarlo.py`` checks that the two give the same steps.
"""

from __future__ import annotations

import dataclasses
import functools
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import binomtest

from sim_model.gait import DEFAULT_GUESS, NoGaitError, find_limit_cycle
from sim_model.hybrid import GaitState, simulate, walk_outcomes
from sim_model.launch import SPREADS, LaunchDistribution
from sim_model.params import WalkerParams


@dataclass
class MonteCarloResult:
    n_trials: int
    min_steps: int
    steps_reached: np.ndarray
    """Steps walked by each trial (capped at min_steps)."""
    failures: Counter = field(default_factory=Counter)
    """How the trials that fell, fell."""

    @property
    def successes(self) -> int:
        return int(np.sum(self.steps_reached >= self.min_steps))

    @property
    def p_success(self) -> float:
        return self.successes / self.n_trials if self.n_trials else float("nan")

    def interval(self, confidence: float = 0.95) -> tuple[float, float]:
        """Wilson score interval of the success probability."""
        ci = binomtest(self.successes, self.n_trials).proportion_ci(confidence, method="wilson")
        return float(ci.low), float(ci.high)


@functools.cache
def launch_centre(params: WalkerParams) -> GaitState:
    """The state the rig launches from, around which launches scatter.

    The operator places the robot on a straight stance leg (full length l_2max, its
    trajectory finished: tau0 = T_set) with the limit cycle's angles and rates, and
    the host starts the swing trajectory at that moment. The first step then joins
    the cycle. The virtual robot and the model's predictions both use this centre.
    Without a gait, the default guess (stance straightened the same way).
    """
    try:
        cycle = find_limit_cycle(params).state
    except NoGaitError:
        cycle = DEFAULT_GUESS
    return dataclasses.replace(cycle, l_1_m=params.l_2max_m, tau0_s=params.T_set_s)


def trial_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def _run_chunk(args) -> list[tuple[int, str]]:
    params, centre, launch, min_steps, seed, indices, exact = args
    starts = [launch.sample(centre, trial_rng(seed, i)) for i in indices]
    if exact:
        out = []
        for start in starts:
            r = simulate(params, start, min_steps)
            out.append((r.n_steps, r.failure or ""))
        return out
    r = walk_outcomes(params, starts, min_steps)
    return [(int(n), f) for n, f in zip(r.steps, r.failures, strict=True)]


def survival(
    params: WalkerParams,
    min_steps: int = 8,
    n_trials: int = 2000,
    launch: LaunchDistribution | None = None,
    seed: int = 0,
    workers: int | None = None,
    centre: GaitState | None = None,
    progress: Callable[[int, int], None] | None = None,
    exact: bool = False,
) -> MonteCarloResult:
    """Launch ``n_trials`` times around the limit cycle; count who walks ``min_steps``.

    ``centre`` defaults to the condition's limit cycle; if the condition has no
    gait, every trial is launched around the default guess (and will most
    likely fall, which is the right prediction). ``exact``: walk every trial with
    ``simulate`` at rtol 1e-9 instead of the outcome path (same steps for all but
    a few launches on a basin's edge, several times slower).
    """
    launch = launch or SPREADS["nominal"]
    if centre is None:
        try:
            centre = find_limit_cycle(params).state
        except NoGaitError:
            centre = DEFAULT_GUESS
    chunk = 25
    jobs = [
        (params, centre, launch, min_steps, seed, range(i, min(i + chunk, n_trials)), exact)
        for i in range(0, n_trials, chunk)
    ]
    rows: list[tuple[int, str]] = []
    if workers == 1:
        for job in jobs:
            rows.extend(_run_chunk(job))
            if progress:
                progress(len(rows), n_trials)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for part in pool.map(_run_chunk, jobs):
                rows.extend(part)
                if progress:
                    progress(len(rows), n_trials)
    steps = np.array([n for n, _ in rows], dtype=int)
    fails = Counter(f for n, f in rows if f)
    return MonteCarloResult(n_trials, min_steps, steps, fails)
