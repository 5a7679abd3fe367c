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

The trials run in chunks of ``CHUNK_LAUNCHES`` launches, the coarse tasks handed to a
``sim_model.executor.Executor`` (in process, the local pool, or Dask); the chunks'
results are put back in launch order, so the result is the same whatever ran them.
``survival_many`` runs several conditions' chunks as one batch (the workers stay busy
across conditions); ``condition_gait`` is the other task kind: one condition's limit
cycle, eigenvalues and launch centre.
"""

from __future__ import annotations

import dataclasses
import functools
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import binomtest

from sim_model.executor import Executor, local_executor
from sim_model.gait import DEFAULT_GUESS, GaitDescriptors, NoGaitError, reach_limit_cycle
from sim_model.hybrid import GaitState, simulate, walk_outcomes
from sim_model.launch import NO_DISTURBANCE, SPREADS, LaunchDistribution, StepDisturbance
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
        cycle = reach_limit_cycle(params).state
    except NoGaitError:
        cycle = DEFAULT_GUESS
    return dataclasses.replace(cycle, l_1_m=params.l_2max_m, tau0_s=params.T_set_s)


def trial_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def _run_chunk(args) -> list[tuple[int, str]]:
    params, centre, launch, min_steps, seed, indices, exact, disturbance = args
    starts, kicks = [], []
    for i in indices:  # launch i's numbers, then its disturbances, from its own generator
        rng = trial_rng(seed, i)
        starts.append(launch.sample(centre, rng))
        if disturbance.active:
            kicks.append(disturbance.draw(rng, min_steps))
    if exact:
        out = []
        for j, start in enumerate(starts):
            r = simulate(params, start, min_steps, kicks=kicks[j] if kicks else None)
            out.append((r.n_steps, r.failure or ""))
        return out
    r = walk_outcomes(params, starts, min_steps, kicks=np.array(kicks) if kicks else None)
    return [(int(n), f) for n, f in zip(r.steps, r.failures, strict=True)]


#: Launches per task. Measured by ``benchmarks/scaling.py``: a chunk takes ~0.1-0.3 s on
#: the outcome path, against a Dask overhead of a few ms per task (under 5 %).
CHUNK_LAUNCHES = 50


@dataclass(frozen=True)
class SurvivalJob:
    """One condition's Monte Carlo: what ``survival`` is asked."""

    params: WalkerParams
    min_steps: int
    n_trials: int
    launch: LaunchDistribution
    seed: int
    centre: GaitState
    exact: bool = False
    disturbance: StepDisturbance = NO_DISTURBANCE
    """Per-step disturbances after the launch (none: only the launch can fell a walk)."""


def _centre(params: WalkerParams) -> GaitState:
    try:
        return reach_limit_cycle(params).state
    except NoGaitError:
        return DEFAULT_GUESS


def survival_many(
    jobs: Sequence[SurvivalJob],
    executor: Executor | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    chunk: int = CHUNK_LAUNCHES,
) -> list[MonteCarloResult]:
    """The Monte Carlo of every job, their chunks submitted as one batch to ``executor``
    (default: ``local_executor(workers=workers)``, closed afterwards). ``progress(done,
    total)`` counts launches over all jobs."""
    tasks, owners = [], []
    for j, job in enumerate(jobs):
        for i in range(0, job.n_trials, chunk):
            rng = range(i, min(i + chunk, job.n_trials))
            tasks.append(
                (
                    job.params,
                    job.centre,
                    job.launch,
                    job.min_steps,
                    job.seed,
                    rng,
                    job.exact,
                    job.disturbance,
                )  # fmt: skip
            )
            owners.append(j)
    own = executor is None
    ex = local_executor(workers=workers) if own else executor
    try:
        parts = ex.map(_run_chunk, tasks, progress=progress, sizes=[len(t[5]) for t in tasks])
    finally:
        if own:
            ex.close()
    rows: list[list[tuple[int, str]]] = [[] for _ in jobs]
    for j, part in zip(owners, parts, strict=True):
        rows[j].extend(part)
    out = []
    for job, r in zip(jobs, rows, strict=True):
        steps = np.array([n for n, _ in r], dtype=int)
        fails = Counter(f for n, f in r if f)
        out.append(MonteCarloResult(job.n_trials, job.min_steps, steps, fails))
    return out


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
    executor: Executor | None = None,
    disturbance: StepDisturbance = NO_DISTURBANCE,
) -> MonteCarloResult:
    """Launch ``n_trials`` times around the limit cycle; count who walks ``min_steps``.

    ``centre`` defaults to the condition's limit cycle; if the condition has no
    gait, every trial is launched around the default guess (and will most
    likely fall, which is the right prediction). ``exact``: walk every trial with
    ``simulate`` at rtol 1e-9 instead of the outcome path (same steps for all but
    a few launches on a basin's edge, several times slower). ``executor`` runs the
    chunks (default: the local pool of ``workers`` processes; ``workers=1``: here).
    """
    launch = launch or SPREADS["nominal"]
    if centre is None:
        centre = _centre(params)
    job = SurvivalJob(params, min_steps, n_trials, launch, seed, centre, exact, disturbance)
    return survival_many([job], executor, workers, progress)[0]


@dataclass(frozen=True)
class ConditionGait:
    """A condition's steady gait as the predictions report it (a picklable task result)."""

    walks: bool
    reason: str
    """Why the limit-cycle search failed ('' if it walks)."""
    gait: GaitDescriptors | None
    eigenvalues_abs: tuple[float, ...]
    """|eigenvalues| of the step map, largest first (empty without a gait)."""
    stable: bool
    centre: GaitState
    """``launch_centre(params)``: where the launches scatter around."""


def condition_gait(params: WalkerParams) -> ConditionGait:
    """One condition's limit cycle (rtol 1e-9), eigenvalues and launch centre: a task."""
    try:
        lc = reach_limit_cycle(params)
    except NoGaitError as e:
        return ConditionGait(False, e.reason, None, (), False, launch_centre(params))
    return ConditionGait(
        True,
        "",
        lc.gait,
        tuple(float(v) for v in lc.eigenvalues_abs),
        bool(lc.stable),
        launch_centre(params),
    )
