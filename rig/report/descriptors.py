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

The measured lengths and forces are smoothed before differencing: a Savitzky-Golay filter
(quadratic, ``SMOOTH_WINDOW_S`` = 21 ms of samples, i.e. 21 samples at the board's 1 kHz).
At 1 kHz a sample's length change is a fraction of a millimetre, comparable to the length
sensor's noise (0.2 mm, quantised, on the virtual robot), so the raw trapezoidal sum mostly
integrates noise: |u dl| adds the noise's magnitude at every sample, and a force the
controller computes from the noisy lengths correlates with their differences, which biases
even the net work. On the virtual robot (3 trials, 14 covered steps) the raw sum gives a net
work per step of 1.01 J with 0.2 mm noise against 0.83 J without, and an absolute work of
16.3 J against 2.74 J. The differences of the smoothed lengths carry under 1 % of the
noise's variance (0.67 % for 21 samples), while a 21 ms window is short against a step
(~0.5 s) and a quadratic fit keeps lines and parabolas exact: the net work then reads
0.85 J with noise and 0.855 J without (2.6 % above the raw noise-free sum, from the corner
where a leg hits its stop). 15 ms lets more noise through (4.3 J absolute before the
power averaging below); 41 ms rounds that corner enough to shift the noise-free net work
by 10 %.

The absolute work needs one more step: while a leg holds its length against a large force
(~130 N at the stop) the true dl is zero and any residual noise still counts, |u dl| > 0
(3.8 J with noise after the smoothing above). So the absolute work integrates the power
averaged over ``ABS_POWER_WINDOW_S`` = 31 ms (a centred moving average of u dl, per leg)
before taking its magnitude: zero-mean noise averages out before |.| can rectify it, and
the gait's power changes sign only a few times per step. The virtual robot then reads
2.78 J with noise and 2.65 J without (raw, noise-free: 2.74 J). The windows assume
roughly uniform sampling (sample counts from the median interval); at slow sampling they
shrink to a few samples (100 Hz: 3, where the quadratic filter is the identity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.signal import savgol_filter

from rig.records import TrialLog
from rig.session import Session, TrialRow
from rig.trialfile import TrialFileError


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
    step_energies_j: tuple[float, ...] = field(default=(), repr=False)
    """Each step's net actuator work, aligned with ``periods_s`` (by step index); nan where
    the state samples do not cover the step, so the steady steps can be picked by index
    (``rig.report.steady``)."""


SMOOTH_WINDOW_S = 0.021
"""Span of the Savitzky-Golay window on the lengths and forces (see the module docstring)."""
SMOOTH_POLYORDER = 2
ABS_POWER_WINDOW_S = 0.031
"""Span of the moving average of the power before the absolute work takes its magnitude."""


def _window(t: np.ndarray, window_s: float) -> int:
    """Odd number of samples spanning ``window_s`` at the median sampling interval, at most
    the number of samples (1: no smoothing)."""
    if t.size < 2:
        return 1
    dt = float(np.median(np.diff(t)))
    if not (math.isfinite(dt) and dt > 0):
        return 1
    n = int(round(window_s / dt))
    return max(1, min(n if n % 2 else n + 1, t.size if t.size % 2 else t.size - 1))


def smooth(t: np.ndarray, x: np.ndarray, window_s: float | None = None) -> np.ndarray:
    """``x`` (samples by channel) smoothed along time by a quadratic Savitzky-Golay filter over
    ``window_s`` of samples (odd sample count from the median sampling interval). Gaps
    (non-finite values) are bridged linearly for the filter and stay non-finite; a channel
    with fewer than two finite samples, or a window under three samples, is left as it is."""
    x = np.asarray(x, dtype=float)
    n = _window(t, SMOOTH_WINDOW_S if window_s is None else window_s)
    if n <= SMOOTH_POLYORDER:
        return x
    out = x.copy()
    for j in range(x.shape[1]):
        col = x[:, j]
        ok = np.isfinite(col)
        if ok.sum() < 2:
            continue
        filled = np.where(ok, col, np.interp(t, t[ok], col[ok]))
        out[:, j] = np.where(ok, savgol_filter(filled, n, SMOOTH_POLYORDER, mode="interp"), col)
    return out


def _cumulative_work(log: TrialLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trial times and the cumulative net and absolute work at each state sample (on the
    smoothed lengths and forces; the absolute work of the averaged power)."""
    s = sorted(log.states, key=lambda x: x.t_trial_s)
    t = np.array([x.t_trial_s for x in s], dtype=float)
    u = np.array([[x.u1_n, x.u2_n] for x in s], dtype=float).reshape(-1, 2)
    ell = np.array([[x.l1_m, x.l2_m] for x in s], dtype=float).reshape(-1, 2)
    if t.size < 2:
        return t, np.zeros(t.size), np.zeros(t.size)
    u, ell = smooth(t, u), smooth(t, ell)
    du = 0.5 * (u[1:] + u[:-1]) * np.diff(ell, axis=0)  # per interval, per leg
    du = np.where(np.isfinite(du), du, 0.0)
    net = np.concatenate([[0.0], np.cumsum(du.sum(axis=1))])
    k = _window(t[1:], ABS_POWER_WINDOW_S)
    averaged = uniform_filter1d(du, k, axis=0, mode="nearest") if k > 1 else du
    absolute = np.concatenate([[0.0], np.cumsum(np.abs(averaged).sum(axis=1))])
    return t, net, absolute


def _works_by_step(log: TrialLog, steps) -> tuple[np.ndarray, np.ndarray]:
    """Net and absolute actuator work of each of ``steps`` (J), nan where the state samples
    do not cover the step entirely."""
    t, net, absolute = _cumulative_work(log)
    n = len(steps)
    if t.size < 2:
        return np.full(n, np.nan), np.full(n, np.nan)
    ends = np.array([s.t_trial_s for s in steps], dtype=float)
    starts = ends - np.array([s.period_s for s in steps], dtype=float)
    ok = np.isfinite(starts) & np.isfinite(ends) & (starts >= t[0]) & (ends <= t[-1])
    w_net = np.where(ok, np.interp(ends, t, net) - np.interp(starts, t, net), np.nan)
    w_abs = np.where(ok, np.interp(ends, t, absolute) - np.interp(starts, t, absolute), np.nan)
    return w_net, w_abs


def step_work(log: TrialLog) -> tuple[np.ndarray, np.ndarray]:
    """Net and absolute actuator work of every step the state samples cover (J)."""
    w_net, w_abs = _works_by_step(log, log.steps)
    ok = np.isfinite(w_net)
    return w_net[ok], w_abs[ok]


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
    by_step, abs_by_step = _works_by_step(log, steps)
    covered = np.isfinite(by_step)
    w_net, w_abs = by_step[covered], abs_by_step[covered]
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
        step_energies_j=tuple(float(w) for w in by_step),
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
    except TrialFileError as e:
        return TrialDescriptors(data="unreadable"), f"{where}: {e}; {skip}"
    if log.result is None:
        msg = f"{where}: {row.mcap} is unfinished (no result record); {skip}"
        return TrialDescriptors(data="unfinished"), msg
    return describe(log), ""
