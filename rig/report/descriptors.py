"""Per-trial descriptors read from a trial's MCAP: step periods, strides, heel strikes and
the actuator energy per step.

Energy per step is the NET actuator work over each step, W = integral of u1 dl1 + u2 dl2
(trapezoidal rule on the /walker/state samples), the rig's counterpart of the model's
"restored mechanical energy" (``Prediction.energy_per_step_j``, net work per step, which a
steady gait loses again at the heel strike). The absolute work, integral of |u1 dl1| +
|u2 dl2| (the model's ``restored_energy_abs_j``), is given alongside. A step spans
``(t_trial_s - period_s, t_trial_s]`` of its /trial/step record; only steps that the state
samples cover entirely count. nan when a trial has no state data (e.g. a rig whose board does
not report the actuator force).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rig.records import TrialLog
from rig.session import Session, SessionError, TrialRow


@dataclass(frozen=True)
class TrialDescriptors:
    """What the report adds to one trials.csv row."""

    n_steps_logged: int = 0
    """/trial/step records in the MCAP."""
    n_heel_strikes: int = 0
    mean_period_s: float = math.nan
    period_std_s: float = math.nan
    stride_std_m: float = math.nan
    energy_per_step_j: float = math.nan
    """Mean net actuator work per covered step (see the module docstring)."""
    abs_work_per_step_j: float = math.nan
    n_energy_steps: int = 0
    """Steps the state samples cover (the energy's sample size)."""
    data: str = "ok"
    """``ok``, ``missing`` (no MCAP), ``unfinished`` (no result record) or ``unreadable``."""
    periods_s: tuple[float, ...] = field(default=(), repr=False)
    strides_m: tuple[float, ...] = field(default=(), repr=False)
    legs: tuple[int, ...] = field(default=(), repr=False)
    step_times_s: tuple[float, ...] = field(default=(), repr=False)


def _cumulative_work(log: TrialLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trial times and the cumulative net and absolute work at each state sample."""
    s = sorted(log.states, key=lambda x: x.t_trial_s)
    t = np.array([x.t_trial_s for x in s], dtype=float)
    u = np.array([[x.u1_n, x.u2_n] for x in s], dtype=float).reshape(-1, 2)
    ell = np.array([[x.l1_m, x.l2_m] for x in s], dtype=float).reshape(-1, 2)
    if t.size < 2:
        return t, np.zeros(t.size), np.zeros(t.size)
    du = 0.5 * (u[1:] + u[:-1]) * np.diff(ell, axis=0)  # per interval, per leg
    du = np.where(np.isfinite(du), du, 0.0)
    net = np.concatenate([[0.0], np.cumsum(du.sum(axis=1))])
    absolute = np.concatenate([[0.0], np.cumsum(np.abs(du).sum(axis=1))])
    return t, net, absolute


def step_work(log: TrialLog) -> tuple[np.ndarray, np.ndarray]:
    """Net and absolute actuator work of every step the state samples cover (J)."""
    t, net, absolute = _cumulative_work(log)
    if t.size < 2:
        return np.empty(0), np.empty(0)
    ends = np.array([s.t_trial_s for s in log.steps], dtype=float)
    starts = ends - np.array([s.period_s for s in log.steps], dtype=float)
    ok = np.isfinite(starts) & np.isfinite(ends) & (starts >= t[0]) & (ends <= t[-1])
    ends, starts = ends[ok], starts[ok]
    w_net = np.interp(ends, t, net) - np.interp(starts, t, net)
    w_abs = np.interp(ends, t, absolute) - np.interp(starts, t, absolute)
    return w_net, w_abs


def _mean(v) -> float:
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def _std(v) -> float:
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.std(ddof=1)) if v.size > 1 else math.nan


def describe(log: TrialLog, data: str = "ok") -> TrialDescriptors:
    """The descriptors of one trial log."""
    steps = sorted(log.steps, key=lambda s: s.index)
    periods = tuple(float(s.period_s) for s in steps)
    strides = tuple(float(s.stride_m) for s in steps)
    w_net, w_abs = step_work(log)
    return TrialDescriptors(
        n_steps_logged=len(steps),
        n_heel_strikes=len(log.heel_strikes),
        mean_period_s=_mean(periods),
        period_std_s=_std(periods),
        stride_std_m=_std(strides),
        energy_per_step_j=_mean(w_net),
        abs_work_per_step_j=_mean(w_abs),
        n_energy_steps=int(w_net.size),
        data=data,
        periods_s=periods,
        strides_m=strides,
        legs=tuple(int(s.leg) for s in steps),
        step_times_s=tuple(float(s.t_trial_s) for s in steps),
    )


def read_descriptors(session: Session, row: TrialRow) -> tuple[TrialDescriptors, str]:
    """Descriptors of one finished trial and a warning ('' if none). A missing, unreadable
    or unfinished MCAP keeps the row's trials.csv values but gives no per-step data."""
    where = f"trial {row.trial}" + (f" attempt {row.attempt}" if row.attempt > 1 else "")
    skip = "its per-step data are left out"
    path = session.mcap_path(row)
    if not path.is_file():
        return TrialDescriptors(data="missing"), f"{where}: {row.mcap} is missing; {skip}"
    try:
        log = session.read(row)
    except SessionError as e:
        return TrialDescriptors(data="unreadable"), f"{where}: {e}; {skip}"
    if log.result is None:
        msg = f"{where}: {row.mcap} is unfinished (no result record); {skip}"
        return TrialDescriptors(data="unfinished"), msg
    return describe(log), ""
