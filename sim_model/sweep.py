"""Parameter sweeps of the limit cycle: the paper's Figs. 5-8.

For each counterweight mass the gait branch is followed by continuation from
Model 1: the mass is ramped in with a zero-length arm (where it only adds to
the hip), then the arm is lengthened step by step, each fixed point seeding the
next Newton solve. A point where the branch is lost is recorded with its
failure reason, and the branch is not followed further (heavier or longer
counterweights "end the gait", as the paper says).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sim_model.executor import Executor, local_executor
from sim_model.gait import (  # noqa: F401 (continue_cycle: where the sweeps' users find it)
    LimitCycle,
    NoGaitError,
    continue_cycle,
    find_limit_cycle,
    reach_limit_cycle,
)
from sim_model.params import MODEL1, WalkerParams


@dataclass(frozen=True)
class SweepPoint:
    m_c_kg: float
    l_6_m: float
    theta_c_rad: float
    walks: bool
    failure: str
    """Empty when the gait exists; else why the branch was lost."""
    speed_m_s: float = math.nan
    restored_energy_j: float = math.nan
    restored_energy_abs_j: float = math.nan
    specific_resistance: float = math.nan
    specific_resistance_abs: float = math.nan
    step_period_s: float = math.nan
    step_length_m: float = math.nan
    max_eig_abs: float = math.nan
    stable: bool = False

    @staticmethod
    def from_cycle(p: WalkerParams, lc: LimitCycle) -> SweepPoint:
        g = lc.gait
        return SweepPoint(
            p.m_c_kg,
            p.l_6_m,
            p.theta_c_rad,
            True,
            "",
            g.speed_m_s,
            g.restored_energy_j,
            g.restored_energy_abs_j,
            g.specific_resistance,
            g.specific_resistance_abs,
            g.step_period_s,
            g.step_length_m,
            float(lc.eigenvalues_abs[0]),
            lc.stable,
        )


def sweep_branch(
    base: WalkerParams,
    m_c_kg: float,
    theta_c_rad: float,
    l_6_values_m: Sequence[float],
    step_m: float = 0.01,
) -> list[SweepPoint]:
    """One curve of Figs. 5-8: the gait against l_6 at fixed m_c and theta_c, the arm
    lengthened ``step_m`` at most per Newton solve (coarser: faster, but a sharp fold of
    the branch may be jumped over)."""
    points: list[SweepPoint] = []
    ls = sorted(l_6_values_m)
    p_start = base.replace(m_c_kg=0.0, l_6_m=0.0, theta_c_rad=theta_c_rad)
    try:
        lc = reach_limit_cycle(p_start)
        # ramp the mass in with a zero-length arm (0.05 kg per continuation step)
        lc = continue_cycle(p_start, {"m_c_kg": m_c_kg}, lc, max(1, math.ceil(m_c_kg / 0.05)))
    except NoGaitError as e:
        return [SweepPoint(m_c_kg, l6, theta_c_rad, False, e.reason) for l6 in ls]
    lost = ""
    for l6 in ls:
        p = lc.params.replace(l_6_m=l6)
        if lost:
            points.append(SweepPoint(m_c_kg, l6, theta_c_rad, False, lost))
            continue
        try:
            if l6 != lc.params.l_6_m:  # the ramp's own fixed point needs no second solve
                n = max(1, math.ceil(abs(l6 - lc.params.l_6_m) / step_m))
                lc = continue_cycle(lc.params, {"l_6_m": l6}, lc, n)
            points.append(SweepPoint.from_cycle(p, lc))
        except NoGaitError as e:
            lost = e.reason
            points.append(SweepPoint(m_c_kg, l6, theta_c_rad, False, lost))
    return points


def _branch_job(args):
    return sweep_branch(*args)


def sweep_l6(
    m_c_values_kg: Sequence[float],
    l_6_values_m: Sequence[float],
    theta_c_rad: float,
    base: WalkerParams = MODEL1,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    executor: Executor | None = None,
) -> list[SweepPoint]:
    """The gait over an (m_c, l_6) grid at one theta_c (``sweep_grid`` of one angle)."""
    return sweep_grid(
        m_c_values_kg, l_6_values_m, [theta_c_rad], base, workers, progress, executor
    )[0]


def sweep_grid(
    m_c_values_kg: Sequence[float],
    l_6_values_m: Sequence[float],
    theta_c_values_rad: Sequence[float],
    base: WalkerParams = MODEL1,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    executor: Executor | None = None,
) -> list[list[SweepPoint]]:
    """The gait over an (m_c, l_6) grid at each theta_c (one list per angle, masses in
    order), one task per (angle, mass): a branch, each point continued from the last. Run
    by ``executor`` (default: the local pool of ``workers`` processes; ``workers=1`` or a
    single branch: here), all angles as one batch."""
    jobs = [
        (base, float(m), float(th), list(l_6_values_m))
        for th in theta_c_values_rad
        for m in m_c_values_kg
    ]
    own = executor is None
    ex = local_executor(workers=1 if len(jobs) == 1 else workers) if own else executor
    try:
        branches = ex.map(_branch_job, jobs, progress=progress)
    finally:
        if own:
            ex.close()
    k = len(m_c_values_kg)
    return [
        [p for branch in branches[a * k : (a + 1) * k] for p in branch]
        for a in range(len(theta_c_values_rad))
    ]


def trend_sign(points: Sequence[SweepPoint], field: str) -> str:
    """'+', '-' or '0' for the slope of ``field`` against l_6 over a walking branch."""
    xs = np.array([p.l_6_m for p in points if p.walks])
    ys = np.array([getattr(p, field) for p in points if p.walks])
    if xs.size < 2:
        return "n/a"
    slope = np.polyfit(xs, ys, 1)[0]
    scale = max(1e-12, np.abs(ys).max())
    if abs(slope) * (xs.max() - xs.min()) < 1e-3 * scale:
        return "0"
    return "+" if slope > 0 else "-"
