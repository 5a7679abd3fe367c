"""The heel strikes as a robot's log shows them: each strike's measured change of the two
legs' angular rates against what the impact law predicts from the state just before it.

What is left over (the residual) is what happens at a real heel strike that eq. 10 does
not know: a foot that lands late or early, an actuator still tracking, a floor that
gives. ``rig calibrate --fit disturbance`` reads its scatter as the model's per-step
disturbance (``sim_model.launch.StepDisturbance``: Gaussian rate changes after each
impact), and its size under each impact law as evidence for the law.

How a strike is measured (``strike_samples``): the board streams the legs' angles and
rates at a fixed period; the impact is the largest jump of the rates between two
consecutive samples near the strike's time. The state just before it is the straight
line through the ``FIT_SAMPLES`` samples before the jump, extrapolated half a sample on;
the rates just after it, the line through the samples after, at the first of them
(``AFTER_X``: why there); lines in the sample index, not the host's receive times,
which jitter. The landing leg's telescopic rate is the host's
last feed-forward swing rate (eq. 13), which the board's length control tracks: from the
encoder alone, over a few samples, its noise would swamp the impact's dependence on it.

The sensor noise left in each residual (the mean of the samples after the impact, and
the before-line's intercept through the impact map's gain on the pre-impact rates) is
subtracted from the residual's variance (``noise_floor``), so a robot without
disturbances is estimated at about zero, not at the gyro's noise. The gyro's noise
itself comes from the rates' second differences between strikes (``rate_noise_var``: 6
sigma^2 for white noise; the motion's own curvature over a millisecond is far below it),
robustly (median absolute deviation).

The rates after the impact are not read off a line (``residuals``, for the disturbance
and the impact law, and ``rig.walker_fit``): they bend within a sample or two of it by an
amount that depends on the actuator (the board's new forces arrive through its lag),
and that bias is as large as a foot radius's interval, and showed as a mean kick (+0.008
and +0.017 rad/s, both intervals excluding zero, on 286 strikes of a virtual robot whose
kicks have none; predicted as below: +0.003 and -0.001, both covering it). Instead each
strike keeps the first ``FIT_SAMPLES`` samples
after the impact, their measured rates and the forces the board reported at them
(BOARD_STATE's U1, U2: the delivered forces, which the board held over the period that
ended at the sample: it reads and reports, then actuates), and the model predicts those
samples itself: the impact law at the state before the strike, then eq. 3 under the
recorded forces (``held_residual_matrix``). No actuator model is needed. The impact is
taken at the middle of the sample interval that holds the jump: its phase within a
period is uniform, so that is unbiased whatever the board's clock does, where the heel
switch's timestamp (its first closing edge, not delayed by the debounce) reaches the
trial clock through the clock fit late by the crystal's drift since the fit's anchor
(+0.02 to +0.16 ms over a virtual trial) and moves the foot radius by +0.001 m. Where the
board reports less often than its loop runs (``rig virtual-board``'s 500 Hz), one
sample's force stands for its whole interval: an approximation.

A fall trial's last strike is left out: what follows it is the fall, not an impact.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: Samples on each side of the impact that the curves are fitted to, and their degree.
FIT_SAMPLES = 5
FIT_DEGREE = 1
#: Where the impact jump is looked for: this long before and after the strike's time (s).
SEARCH_S = (0.004, 0.008)


def _design(x: np.ndarray) -> np.ndarray:
    return np.vander(x, FIT_DEGREE + 1, increasing=True)


#: Where the curves are read, in sample index: the one before the impact half a sample
#: past its last sample (the impact falls anywhere within a sample), the one after it at
#: its first sample. The rates after the impact bend within a sample or two of it (the
#: board's new forces act from its next period, through the actuator's lag), so a line
#: through them read back half a sample overshoots. Measured against the plant's true
#: post-impact rates (ideal virtual robot): the new swing leg's +0.026 rad/s read at -0.5,
#: +0.004 at 0; on the default virtual robot (80 Hz actuator), no disturbance, 96
#: strikes: its mean residual +0.028 -> +0.0125 rad/s, the disturbance's floor
#: 0.0027 / 0.0101 -> 0.0 / 0.0088 rad/s.
BEFORE_X = FIT_SAMPLES - 0.5
AFTER_X = 0.0


def _value_variance(x0: float) -> float:
    """The variance of a fitted curve's value at ``x0`` (samples at x = 0..n-1), in units
    of one sample's noise variance."""
    X = _design(np.arange(FIT_SAMPLES, dtype=float))
    a = _design(np.array([x0]))[0]
    return float(a @ np.linalg.solve(X.T @ X, a))


BEFORE_VARIANCE = _value_variance(BEFORE_X)


@dataclass(frozen=True)
class StrikeSample:
    """One heel strike as measured, in the model's labels: leg 1 the stance leg before
    the impact, leg 2 the landing one (the new stance leg)."""

    trial: int
    condition: int
    step_index: int
    theta_rad: tuple[float, float]
    """(stance, landing) leg angles at the impact."""
    length_m: tuple[float, float]
    """(stance, landing) telescopic lengths l_1, l_2 at the impact."""
    rate_before_rad_s: tuple[float, float]
    """(stance, landing) angular rates just before the impact."""
    landing_length_rate_m_s: float
    """The landing leg's telescopic rate at the impact (the host's feed-forward)."""
    rate_after_rad_s: tuple[float, float]
    """(new stance = landing leg, new swing = old stance leg) rates just after it."""
    noise_var: float
    """The trial's gyro noise variance ((rad/s)^2, ``rate_noise_var``)."""
    after_times_s: tuple[float, ...] = ()
    """The first ``FIT_SAMPLES`` samples after the impact: their times after it (s; the
    impact taken at the middle of the sample interval holding the jump)."""
    after_forces_n: tuple[tuple[float, float], ...] = ()
    """(new stance, new swing) actuator forces (N) the board reported at each: what the
    actuators delivered over the period that ended there (the module docstring)."""
    after_rates_rad_s: tuple[tuple[float, float], ...] = ()
    """(new stance, new swing) angular rates measured at each."""


def _line_at(y: np.ndarray, x0: float) -> np.ndarray:
    """Least-squares lines through the columns of ``y`` (rows at x = 0, 1, ...): their
    values at ``x0``."""
    A = _design(np.arange(len(y), dtype=float))
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return _design(np.array([x0]))[0] @ coef


#: Samples this close to a strike or the launch are left out of the noise estimate.
QUIET_S = 0.015


def rate_noise_var(t: np.ndarray, w: np.ndarray, busy: Sequence[float]) -> float:
    """The gyro noise variance of rates ``w`` (rows at times ``t``) from their second
    differences away from the times ``busy`` (strikes, the launch): 1.4826 MAD / sqrt(6),
    squared; 0 if there are too few quiet samples."""
    d2 = w[2:] - 2 * w[1:-1] + w[:-2]
    tm = t[1:-1]
    quiet = np.ones(len(tm), dtype=bool)
    for b in busy:
        quiet &= np.abs(tm - b) > QUIET_S
    d2 = d2[quiet]
    if d2.size < 20:
        return 0.0
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return float(np.mean((1.4826 * mad) ** 2 / 6.0))


def strike_samples(log, condition: int) -> list[StrikeSample]:
    """Every heel strike of a trial's log that has FIT_SAMPLES clean state samples on
    both sides (the launch's own jump, a gap in the stream or the end of the record
    excludes a strike), but a fall trial's last one."""
    states = log.states
    n = FIT_SAMPLES
    if len(states) < 2 * n + 1 or not log.heel_strikes:
        return []
    t = np.array([s.t_trial_s for s in states])
    w = np.array([(s.theta1_dot_rad_s, s.theta2_dot_rad_s) for s in states])
    th = np.array([(s.theta1_rad, s.theta2_rad) for s in states])
    ln = np.array([(s.l1_m, s.l2_m) for s in states])
    f = np.array([(s.u1_n, s.u2_n) for s in states])
    dt = float(np.median(np.diff(t)))
    t_launch = next((e.t_trial_s for e in log.events if e.kind == "launch"), -math.inf)
    cmd_t = np.array([c.t_trial_s for c in log.commands])
    strikes = list(log.heel_strikes)
    if log.result is not None and log.result.outcome == "fall":
        strikes = strikes[:-1]
    noise = rate_noise_var(t, w, [t_launch, *(h.t_trial_s for h in log.heel_strikes)])
    out = []
    for h in strikes:
        lo = np.searchsorted(t, h.t_trial_s - SEARCH_S[0])
        hi = np.searchsorted(t, h.t_trial_s + SEARCH_S[1])
        lo, hi = max(lo, n), min(hi, len(t) - n + 1)
        if hi <= lo:
            continue
        jumps = np.abs(np.diff(w, axis=0))[lo - 1 : hi - 1].sum(axis=1)
        k = lo + int(np.argmax(jumps))  # the first sample after the impact
        window = t[k - n : k + n]
        if window[0] <= t_launch + dt or window[-1] - window[0] > (2 * n - 1) * dt * 1.5:
            continue  # the launch inside the window, or samples missing
        i = np.searchsorted(cmd_t, t[k - 1], side="right") - 1
        if i < 0:
            continue
        cmd = log.commands[i]
        before_w = _line_at(w[k - n : k], BEFORE_X)
        after_w = _line_at(w[k : k + n], AFTER_X)
        angle = (_line_at(th[k - n : k], n - 0.5) + _line_at(th[k : k + n], -0.5)) / 2
        length = _line_at(ln[k - n : k], BEFORE_X)
        land = h.foot - 1  # physical leg index of the landing leg
        old = 1 - land
        vel = cmd.swing_vel_ff_m_s if cmd.stance_leg - 1 == old else 0.0
        held = slice(k, k + n)
        out.append(
            StrikeSample(
                after_times_s=tuple((j + 0.5) * dt for j in range(n)),
                after_forces_n=tuple((float(u[land]), float(u[old])) for u in f[held]),
                after_rates_rad_s=tuple((float(r[land]), float(r[old])) for r in w[held]),
                trial=log.info.trial,
                condition=condition,
                step_index=h.step_index,
                theta_rad=(float(angle[old]), float(angle[land])),
                length_m=(float(length[old]), float(length[land])),
                rate_before_rad_s=(float(before_w[old]), float(before_w[land])),
                landing_length_rate_m_s=float(vel),
                rate_after_rad_s=(float(after_w[land]), float(after_w[old])),
                noise_var=noise,
            )
        )
    return out


def strike_row(s: StrikeSample) -> np.ndarray:
    """``s`` as a row of ``sim_model.strike_map.STRIKE_COLUMNS``."""
    return np.array([*s.theta_rad, *s.length_m, *s.rate_before_rad_s, s.landing_length_rate_m_s])


def predicted_after(s: StrikeSample, params) -> np.ndarray:
    """(new stance, new swing) rates that the walker's impact law (``params.impact_rule``)
    gives for strike ``s``."""
    return _rates_after(strike_row(s)[None, :], params)[0]


def _rates_after(rows: np.ndarray, params) -> np.ndarray:
    from sim_model.strike_map import rates_after

    return rates_after(rows, params.to_array(), params.impact_rule == "keep_stance_rate")


def rate_gain(s: StrikeSample, params, h: float = 1e-4) -> np.ndarray:
    """d(rates after) / d(rates before) (2 x 2) of the impact law at strike ``s``."""
    base = predicted_after(s, params)
    G = np.empty((2, 2))
    for j in range(2):
        r = list(s.rate_before_rad_s)
        r[j] += h
        moved = dataclasses.replace(s, rate_before_rad_s=tuple(r))
        G[:, j] = (predicted_after(moved, params) - base) / h
    return G


@dataclass(frozen=True)
class Residuals:
    """Every strike's measured minus predicted rates under one impact law."""

    rule: str
    r: np.ndarray
    """(n, 2): new stance, new swing (rad/s)."""
    floor_var: np.ndarray
    """(2,): the sensor noise's share of each column's variance ((rad/s)^2)."""

    @property
    def log_likelihood(self) -> float:
        """Gaussian, centred on the law's prediction, each column with its own (maximum
        likelihood) variance: how well the law predicts the strikes, whatever their
        scatter."""
        n = len(self.r)
        var = np.maximum(np.mean(self.r**2, axis=0), 1e-300)
        return float(-0.5 * n * np.sum(np.log(2 * math.pi * var) + 1.0))


def residuals(samples: Sequence[StrikeSample], walkers: Mapping[int, object]) -> Residuals:
    """The residuals of ``samples`` (at least one) against ``walkers`` (condition -> the
    nominal walker, all under one impact law): the rates after each strike predicted
    through the forces the board reported (``held_residual_matrix``), as the walker's fit
    predicts them, so the actuator's lag does not read as a kick."""
    rule = walkers[samples[0].condition].impact_rule
    r = held_residual_matrix(held_arrays(samples), walkers)
    return Residuals(rule, r, noise_floor(samples, walkers))


def held_arrays(samples: Sequence[StrikeSample]) -> tuple[np.ndarray, ...]:
    """(rows (n, 7), sample times (n, m), forces (n, m, 2), measured rates (n, m, 2),
    conditions (n,)) of ``samples``, for ``held_residual_matrix``: built once."""
    rows = np.array([strike_row(s) for s in samples]).reshape(-1, 7)
    m = len(samples[0].after_times_s) if samples else 0
    times = np.array([s.after_times_s for s in samples]).reshape(-1, m)
    forces = np.array([s.after_forces_n for s in samples]).reshape(-1, m, 2)
    rates = np.array([s.after_rates_rad_s for s in samples]).reshape(-1, m, 2)
    return rows, times, forces, rates, np.array([s.condition for s in samples])


def held_residual_matrix(arrays: tuple[np.ndarray, ...], walkers) -> np.ndarray:
    """(n, 2): each strike's measured minus predicted rates after it, averaged over the
    samples of ``held_arrays``. The prediction: the impact law from the state before the
    strike, then the walker's own dynamics under the forces the board reported
    (``sim_model.strike_map.rates_after_held``), so the rates' bend after the impact (the
    new forces arriving through the actuator's lag) is the model's, not a bias."""
    from sim_model.strike_map import rates_after_held

    rows, times, forces, rates, cond = arrays
    r = np.empty((len(rows), 2))
    for c in np.unique(cond):
        mine = cond == c
        p = walkers[int(c)]
        keep = p.impact_rule == "keep_stance_rate"
        pred = rates_after_held(rows[mine], times[mine], forces[mine], p.to_array(), keep)
        r[mine] = (rates[mine] - pred).mean(axis=1)
    return r


def noise_floor(samples: Sequence[StrikeSample], walkers: Mapping[int, object]) -> np.ndarray:
    """The variance sensor noise alone adds to each residual column of ``residuals``: the
    mean of the samples after the strike, plus the before-line's carried through the
    impact map's rate gain."""
    if not samples:
        return np.zeros(2)
    noise = float(np.mean([s.noise_var for s in samples]))
    mid = samples[len(samples) // 2]
    G = rate_gain(mid, walkers[mid.condition])
    after = 1.0 / max(len(mid.after_times_s), 1)
    return noise * (after + BEFORE_VARIANCE * np.sum(G**2, axis=1))
