"""The actuator's first-order lag and force limit, identified from a session's trial logs.

The board computes its commanded force by eqs. 14-20 at the state it measures, for the
setpoints the host sent (``sim_model.dynamics.board_force``), and its actuators deliver
it through a first-order lag, per control period ``dt`` and zero-order held,

    u[k+1] = clip((1 - a) u[k] + a c[k], +-U),     a = 1 - exp(-2 pi f dt)

(``drivers.virtual.plant.board_actuation``); BOARD_STATE reports ``u[k]``, the force
delivered when the state of sample k was measured. The host sees ``u``, but not ``c``:
``rebuild_commands`` recomputes it from what the log holds (the measured angles, rates
and lengths, the commanded setpoints as the board decodes and differentiates them, the
plant's stance from the board-timestamped heel strikes), except the telescopic rates,
which the board measures and does not send. Those come from a Savitzky-Golay derivative
of the 0.25 mm quantized lengths, whose error (about 10 N in the rebuilt force) is
correlated with the regressor: least squares on the lag equation is biased by it (errors
in variables; 80 Hz came out at 29 Hz one way and 147 Hz the other).

So the lag is estimated by bias-compensated least squares (``solve_alpha``). In

    y[k] = u[k+1] - u[k] = a (c_hat[k] - u[k]) + e[k]

the host's error h = c_hat - c (the lengths' rounding through dc/dl, the derivative's
error through dc/dl') adds to the regressor's sum of squares, and is correlated with
it, because the board's loop closes on its sensors' noise: the delivered force follows
the board's noisy command, the legs move under it, and both the board's next commands
and the host's non-causal rate filter see that motion. The force's 2 N rounding enters
both sides. Those shares are simulated (``_noise_moments``) through the same rebuild,
linearised, with the loop closed (``_closed_loop``): the lengths' noise from their
second differences, the rounding steps from the DBC, and the board's own rate noise,
which it never reports, from the lag equation's residual (``rate_noise_of``); they are
subtracted. Measured against the board's own commands on a default virtual robot
(80 Hz), the force's response alone over-corrected (83 Hz), the loop without the
board's rate noise under-corrected (77.6 Hz); with both, the simulated share is still
11-15 % below the realized one (77.0-78.8 Hz on 4-trial sessions, 78.4 on the lab's 54
trials), where the realized share gives 80.2. That remainder, which every trial shares,
is carried into the interval (``SHARE_SYSTEMATIC``). Exact data (no noise, no rounding)
give the lag to rounding error; the lag is a ratio of sums, so an actuator without lag
gives a = 1 to within its noise. Instrumental variables (the setpoints, or the
regressor lagged beyond the derivative's window) were tried first: the lagged values
barely predict the command-to-delivered gap (correlation 0.01), too weak to use. The
HOST_CMD-to-board delay is found by the least residual. A length sensor without noise
cannot be fitted this way (``_undithered``): its rounding is a staircase, not a random
error, and the fit says so.

The interval is a bootstrap over trials (trials are independent: a fresh virtual robot,
or a fresh launch by the operator, each): the trials are resampled with replacement and
the estimate recomputed; the share's systematic uncertainty is added in quadrature. The
bandwidth is pinned when the interval of ``a`` lies inside (0, 1) away from 1;
otherwise (an ideal actuator, or too little data) it is reported as a one-sided bound,
"above ``ci_low`` Hz".

The force limit shows only where the lagged command exceeded it: the delivered force
then sits at the limit while the lag predicts more. Otherwise it is "not reached", with
the largest delivered force as a lower bound.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from sim_model._jit import jit
from sim_model.dynamics import N_Q, board_force, length_accel_per_force
from sim_model.params import P_UMAX, WalkerParams

#: Half window and degree of the lengths' Savitzky-Golay derivative (samples: 71 at
#: 1 kHz). Measured on a default virtual robot (80 Hz, 4 trials): degree 2 over 21, 31,
#: 41, 61 samples gave 86, 84, 77, 68 Hz (noise over-corrected at short windows, the
#: rates' curvature biasing long ones low); degree 4 over 51 and 71: 82.9, 82.8 Hz.
SG_HALF = 35
SG_ORDER = 4
#: Samples after a heel strike and after the launch left out (the lengths' rate
#: estimate spans a strike there); before a strike, likewise.
EDGE_SAMPLES = SG_HALF
#: Delays (samples) between a HOST_CMD's send time and the board tick that uses it,
#: tried; the one whose rebuilt command best explains the delivered force is used.
DELAYS = tuple(range(0, 7))
#: BOARD_STATE's force resolution (N; the DBC's U1/U2 scale).
FORCE_STEP_N = 2.0
#: A delivered force within this of the largest one is "at it" (N).
AT_LIMIT_N = 2.0 * FORCE_STEP_N
#: Bootstrap resamples of the trials.
N_BOOT = 400


@dataclass(frozen=True)
class ForceLimit:
    reached: bool
    """Whether the delivered force saturated (the lag predicted more than it delivered)."""
    estimate_n: float
    """The limit (reached), or the largest delivered force (not reached: a lower bound)."""
    ci_low_n: float
    ci_high_n: float
    """inf when not reached."""
    n_saturated: int
    """Samples at the limit while the lag predicted beyond it."""


@dataclass(frozen=True)
class ActuatorFit:
    bandwidth_hz: float
    """The first-order lag's -3 dB frequency (inf when the estimate says no lag)."""
    ci_low_hz: float
    ci_high_hz: float
    """95 % bootstrap interval; ``ci_high_hz`` is inf when the data cannot bound it."""
    pinned: bool
    """False: the data do not pin the bandwidth down; read it as "above ci_low_hz"."""
    alpha: float
    """The lag per control period, 1 - exp(-2 pi f dt)."""
    alpha_ci: tuple[float, float]
    dt_s: float
    """The board's control period (the state samples' spacing)."""
    delay_samples: int
    """HOST_CMD send time to the board tick that used it."""
    n_samples: int
    n_trials: int
    force_limit: ForceLimit
    method: str
    rms_residual_n: float
    """Rms of the one-step equation's residual at the estimate."""
    rate_noise_m_s: float = 0.0
    """The board's own telescopic-rate noise (1 sigma) the residual shows."""
    reason: str = ""
    """Why the bandwidth is not pinned, when that is not just the interval's width."""

    def describe(self) -> str:
        if self.reason:
            return f"not pinned: {self.reason}"
        if self.pinned:
            return (
                f"{self.bandwidth_hz:.1f} Hz ({self.ci_low_hz:.1f}-{self.ci_high_hz:.1f}, "
                f"{self.n_trials} trials, {self.n_samples} samples)"
            )
        return f"above {self.ci_low_hz:.0f} Hz (not pinned; {self.n_trials} trials)"


def bandwidth_of_alpha(alpha: float, dt_s: float) -> float:
    """The -3 dB frequency of the lag ``alpha`` per period (inf at alpha >= 1)."""
    if alpha >= 1.0:
        return math.inf
    if alpha <= 0.0:
        return 0.0
    return -math.log1p(-alpha) / (2 * math.pi * dt_s)


def alpha_of_bandwidth(bandwidth_hz: float, dt_s: float) -> float:
    """The board's own discretisation (``drivers.virtual.board``)."""
    if math.isinf(bandwidth_hz):
        return 1.0
    return 1.0 - math.exp(-2 * math.pi * bandwidth_hz * dt_s)


def lag(c: np.ndarray, u0: np.ndarray, alpha: float, limit_n: float = math.inf) -> np.ndarray:
    """The board's actuator applied to commands ``c`` (n x 2) from ``u0``: u[0] = u0,
    u[k+1] = clip((1 - alpha) u[k] + alpha c[k])."""
    u = np.empty((len(c) + 1, 2))
    u[0] = u0
    for k in range(len(c)):
        u[k + 1] = np.clip(u[k] + alpha * (c[k] - u[k]), -limit_n, limit_n)
    return u


# --- the rebuilt command ---------------------------------------------------------------


#: Rate step of the sensitivity's difference (m/s); the force is affine in the rate
#: but for the velocity-product terms, so the step hardly matters.
_DL = 1e-4
_DX = 1e-5


@jit
def _commands(l, ld, th, w, plant_stance, sp_l, sp_v, sp_a, p):
    """Eqs. 14-20 per sample (physical legs in columns): what the board commanded, its
    sensitivities to the telescopic rates and lengths, dc/dl' and dc/dl (n x 2 x 2:
    force leg, rate leg), and eq. 16's F, the legs' l'' per unit force (n x 2 x 2:
    length leg, force leg)."""
    n = l.shape[0]
    out = np.empty((n, 2))
    sens = np.empty((n, 2, 2))
    sens_l = np.empty((n, 2, 2))
    accel = np.empty((n, 2, 2))
    q = np.zeros(N_Q)
    qd = np.zeros(N_Q)
    sp = np.empty(6)
    for k in range(n):
        st = plant_stance[k]
        for model_leg in range(2):
            phys = st if model_leg == 0 else 1 - st
            o = 4 * model_leg
            q[o + 2] = th[k, phys]
            q[o + 3] = l[k, phys]
            qd[o + 2] = w[k, phys]
            qd[o + 3] = ld[k, phys]
            sp[3 * model_leg] = sp_l[k, phys]
            sp[3 * model_leg + 1] = sp_v[k, phys]
            sp[3 * model_leg + 2] = sp_a[k, phys]
        u = board_force(q, qd, p, sp)
        out[k, st] = u[0]
        out[k, 1 - st] = u[1]
        F = length_accel_per_force(q, qd, p)
        for i in range(2):
            pi = st if i == 0 else 1 - st
            for j in range(2):
                accel[k, pi, st if j == 0 else 1 - st] = F[i, j]
        for model_leg in range(2):
            phys = st if model_leg == 0 else 1 - st
            o = 4 * model_leg
            qd[o + 3] += _DL
            du = board_force(q, qd, p, sp)
            qd[o + 3] -= _DL
            sens[k, st, phys] = (du[0] - u[0]) / _DL
            sens[k, 1 - st, phys] = (du[1] - u[1]) / _DL
            q[o + 3] += _DX
            du = board_force(q, qd, p, sp)
            q[o + 3] -= _DX
            sens_l[k, st, phys] = (du[0] - u[0]) / _DX
            sens_l[k, 1 - st, phys] = (du[1] - u[1]) / _DX
    return out, sens, sens_l, accel


def _quantize(x: np.ndarray, step: float) -> np.ndarray:
    return np.round(x / step) * step


@dataclass(frozen=True)
class Rebuilt:
    """One trial's samples, ready for the lag's equation: column per physical leg."""

    t_s: np.ndarray
    u_n: np.ndarray
    """Delivered (BOARD_STATE)."""
    c_n: np.ndarray
    """Rebuilt command."""
    sp_l: np.ndarray
    sp_v: np.ndarray
    sp_a: np.ndarray
    sens: np.ndarray
    """dc/dl' per sample (force leg, rate leg)."""
    sens_l: np.ndarray
    """dc/dl per sample."""
    accel: np.ndarray
    """Eq. 16's F per sample: the legs' l'' per unit force (m/s^2/N; length leg, force
    leg)."""
    l_m: np.ndarray
    cuts: np.ndarray
    usable: np.ndarray
    """Per sample: TRACK, walking, away from strikes and the launch, consecutive."""
    dt_s: float


def _setpoints(log, t: np.ndarray, delay: int, dt: float):
    """The setpoints the board used at each sample: the HOST_CMD sent ``delay`` periods
    before, decoded (1e-5 m, 1e-4 m/s), the stance leg's rate and the swing leg's
    smoothed acceleration differentiated as the board does. Also whether it was TRACK."""
    cmds = log.commands
    tc = np.array([c.t_trial_s for c in cmds])
    n = len(t)
    idx = np.searchsorted(tc, t - delay * dt + 1e-9, side="right") - 1
    sp_l = np.zeros((n, 2))
    sp_v = np.zeros((n, 2))
    sp_a = np.zeros((n, 2))
    track = np.zeros(n, bool)
    cl = _quantize(np.array([(c.l1_d_m, c.l2_d_m) for c in cmds]), 1e-5)
    cv = _quantize(np.array([c.swing_vel_ff_m_s for c in cmds]), 1e-4)
    cst = np.array([c.stance_leg - 1 for c in cmds])
    ctrack = np.array([c.mode == "TRACK" for c in cmds])
    a_ff = 0.0
    for k in range(n):
        i = idx[k]
        if i < 0 or not ctrack[i]:
            a_ff = 0.0
            continue
        track[k] = True
        st, sw = cst[i], 1 - cst[i]
        sp_l[k] = cl[i]
        sp_v[k, sw] = cv[i]
        if i > 0 and ctrack[i - 1] and cst[i - 1] == st:
            sp_v[k, st] = (cl[i, st] - cl[i - 1, st]) / dt
            a_ff += 0.5 * ((cv[i] - cv[i - 1]) / dt - a_ff)
        else:
            a_ff = 0.0
        sp_a[k, sw] = a_ff
    return sp_l, sp_v, sp_a, track


def _segmentwise(l: np.ndarray, cuts: np.ndarray, dt: float, deriv: int) -> np.ndarray:
    """The lengths' Savitzky-Golay fit (``deriv`` 0) or derivative (1), segment by segment
    (``cuts``: indices where a segment starts), so that no window spans a heel strike; a
    segment shorter than the window keeps ``l`` (fit) or 0 (derivative)."""
    from scipy.signal import savgol_filter

    out = l.copy() if deriv == 0 else np.zeros_like(l)
    bounds = [0, *cuts.tolist(), len(l)]
    win = 2 * SG_HALF + 1
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b - a >= win:
            out[a:b] = savgol_filter(l[a:b], win, SG_ORDER, deriv=deriv, delta=dt, axis=0)
    return out


def _length_rates(l: np.ndarray, cuts: np.ndarray, dt: float) -> np.ndarray:
    """The host's telescopic rates: the lengths' Savitzky-Golay derivative by segment."""
    return _segmentwise(l, cuts, dt, 1)


def rebuild_commands(log, params: WalkerParams, delay: int = 3) -> Rebuilt | None:
    """What the board commanded at each state sample of one trial (see the module
    docstring), or None without samples of a walk."""
    st = log.states
    if len(st) < 4 * (2 * SG_HALF + 1) or not log.commands:
        return None
    t = np.array([s.t_trial_s for s in st])
    dt = float(np.median(np.diff(t)))
    l = np.array([(s.l1_m, s.l2_m) for s in st])
    th = np.array([(s.theta1_rad, s.theta2_rad) for s in st])
    w = np.array([(s.theta1_dot_rad_s, s.theta2_dot_rad_s) for s in st])
    u = np.array([(s.u1_n, s.u2_n) for s in st])
    launch = next((e.t_trial_s for e in log.events if e.kind == "launch"), None)
    if launch is None:
        return None
    # the plant's stance: leg 1 from the launch, the struck foot from each strike on
    strikes = sorted((h.t_trial_s, h.foot - 1) for h in log.heel_strikes)
    plant_stance = np.zeros(len(t), np.int64)
    for ts, foot in strikes:
        plant_stance[t >= ts] = foot
    t_cuts = [launch] + [ts for ts, _ in strikes]
    cuts = np.unique(np.searchsorted(t, np.array(t_cuts) - 1e-9))
    ld = _length_rates(l, cuts, dt)
    sp_l, sp_v, sp_a, track = _setpoints(log, t, delay, dt)
    p = params.to_array()
    p[P_UMAX] = 1e300
    c, sens, sens_l, accel = _commands(l, ld, th, w, plant_stance, sp_l, sp_v, sp_a, p)
    usable = track & (t > launch) & (np.abs(np.diff(t, append=np.inf) - dt) < 0.25 * dt)
    for i in cuts:
        usable[max(i - EDGE_SAMPLES, 0) : i + EDGE_SAMPLES + 1] = False
    end = _end_of_walk(log, t, u, launch)
    usable &= t < end
    return Rebuilt(t, u, c, sp_l, sp_v, sp_a, sens, sens_l, accel, l, cuts, usable, dt)


def _end_of_walk(log, t: np.ndarray, u: np.ndarray, launch: float) -> float:
    """The last time the walk is the model's: the trial's end event (the host then holds
    or disarms); in a fall, its last strike, or the launch if it fell before striking
    (the robot went down somewhere after it, and the host sees the fall later: the
    legs at their stops, or no strike for the step timeout); and the start of a last
    run of zero delivered force on both legs (the actuators off: a board stops driving
    once the robot is down, while the host may still send TRACK for a second).

    Without the launch rule a fall before the first strike kept its whole trial: the
    host's rebuilt command there is hundreds of N while nothing is delivered, and those
    rows' sum of squares (1e8 N^2 against 5e5 for a whole 8-step walk) drove the lag
    to a ~ 0 (1.4 Hz on a 60-trial lab session with an 80 Hz actuator)."""
    ends = [e.t_trial_s for e in log.events if e.kind in ("success", "fall", "abort", "fault")]
    end = min(ends) if ends else float(t[-1])
    if log.result is not None and log.result.outcome == "fall":
        end = min(end, max((h.t_trial_s for h in log.heel_strikes), default=launch))
    on = np.flatnonzero(np.any(u != 0.0, axis=1))
    if not len(on):
        end = min(end, launch)
    elif on[-1] + 1 < len(t):
        end = min(end, float(t[on[-1] + 1]))
    return end - EDGE_SAMPLES * float(np.median(np.diff(t)))


# --- the lag's equation, its noise, and the estimate -------------------------------------

#: BOARD_STATE's length resolution (m; the DBC's L1/L2 scale): the host's lengths are the
#: board's, rounded to it.
LENGTH_STEP_M = 0.00025
#: Replicates of the simulated sensor noise per trial (``_noise_moments``).
NOISE_REPLICATES = 4


@dataclass(frozen=True)
class Moments:
    """One trial's sums for the lag's equation y = a x + e (both legs' rows)."""

    sxy: float
    sxx: float
    cxy: float
    cxx: float
    """The sensor noise's share of sxy and sxx (expected values, simulated)."""
    n: int
    syy: float
    chh: float = 0.0
    """The host's own error's simulated sum of squares (without the board's rate noise)."""
    sens_sq: float = 0.0
    """Sum of |dc/dl'|^2 over the rows (N^2 s^2/m^2)."""


def _rows(rb: Rebuilt, limit_n: float) -> np.ndarray:
    """Indices k whose (k, k+1) pair obeys the linear equation: both usable, and the
    delivered force at k+1 off the limit."""
    ok = rb.usable[:-1] & rb.usable[1:]
    if math.isfinite(limit_n):
        ok &= np.all(np.abs(rb.u_n[1:]) < limit_n - AT_LIMIT_N, axis=1)
    return np.flatnonzero(ok)


def _length_noise_var(rb: Rebuilt) -> np.ndarray:
    """Per leg: the variance of the lengths' white noise as the host sees it (with the
    rounding), from their second differences between strikes (6 sigma^2)."""
    ok = rb.usable[1:-1] & rb.usable[:-2] & rb.usable[2:]
    d2 = np.diff(rb.l_m, 2, axis=0)[ok]
    if len(d2) < 10:
        return np.zeros(2)
    return np.mean(d2**2, axis=0) / 6.0


@jit
def _closed_loop(sens_l, sens, accel, nz, nr, alpha, dt, reset):
    """The board's loop driven by its sensors' noise alone (lengths ``nz``, rates
    ``nr``), linearised about the walk: the command's response
    dc = dc/dl (n + dl) + dc/dl' (dl' + nr), the lag's delivered
    force du, and the legs' motion under it (dl'' = F du, held over each period, as the
    plant is). Returns (dl, dv, dx): the legs' length and rate response, and the lag
    equation's regressor response dx = dc - du at each sample. ``reset``: where a heel strike or
    the launch starts a new segment (the response restarts from rest)."""
    n = nz.shape[0]
    dl_out = np.zeros((n, 2))
    dv_out = np.zeros((n, 2))
    dx = np.zeros((n, 2))
    dl = np.zeros(2)
    dv = np.zeros(2)
    du = np.zeros(2)
    dc = np.zeros(2)
    for k in range(n):
        if reset[k]:
            dl[:] = 0.0
            dv[:] = 0.0
            du[:] = 0.0
        for i in range(2):
            dc[i] = 0.0
            for j in range(2):
                dc[i] += sens_l[k, i, j] * (nz[k, j] + dl[j]) + sens[k, i, j] * (dv[j] + nr[k, j])
        dl_out[k] = dl
        dv_out[k] = dv
        dx[k] = dc - du
        for i in range(2):
            du[i] += alpha * (dc[i] - du[i])
        for i in range(2):
            acc = accel[k, i, 0] * du[0] + accel[k, i, 1] * du[1]
            dl[i] += dt * dv[i] + 0.5 * dt * dt * acc
            dv[i] += dt * acc
    return dl_out, dv_out, dx


def _noise_moments(
    rb: Rebuilt, k: np.ndarray, alpha: float, rate_noise_m_s: float, seed: int
) -> tuple[float, float, float]:
    """The host's errors' share of sum xy and sum xx, by simulation.

    With x = x' + h - q_u[k] and y = a x' + q_u[k+1] - q_u[k], where x' is what the
    board's own command gives and h = c_hat - c: sum xy = a (X + E[h x']) + N var(q_u)
    and sum xx = X + 2 E[h x'] + E[h^2] + N var(q_u). The host's error h is the lengths'
    rounding q through dc/dl, and through dc/dl' its rate filter's error against the
    board's rate, which carries the board's own rate noise. h is correlated with x'
    because the board's loop closes on the noise: the delivered force follows the
    board's command at its noisy lengths and rates, and the legs move under it, which
    the board's next commands and the host's (non-causal) rate filter both see
    (``_closed_loop``). On a default virtual robot (80 Hz) the share left without the
    legs' motion over-corrected (83 Hz), and without the board's rate noise, which
    moves the legs within the host filter's window, under-corrected (78 Hz). The
    rounding is laid on the smoothed lengths with the simulated noise, not drawn as
    independent uniform errors: at little noise it is a slow staircase.
    Returned: (N var(q_u), E[h x'] + E[h^2] + N var(q_u), E[h_host^2]) with h_host the
    host's error without the board's rate noise (for ``rate_noise_m_s``' estimate), so
    that a = (sum xy - first) / (sum xx - second). Linear in the noise: exact to first
    order.
    """
    rng = np.random.default_rng(seed)
    var_q = LENGTH_STEP_M**2 / 12.0
    var_n = np.maximum(_length_noise_var(rb) - var_q, 0.0)
    var_qu = FORCE_STEP_N**2 / 12.0
    n_s = len(rb.u_n)
    # the signal the simulated noise and rounding are laid on: the filter's own fit
    smooth = _segmentwise(rb.l_m, rb.cuts, rb.dt_s, 0)
    reset = np.zeros(n_s, np.bool_)
    reset[rb.cuts[rb.cuts < n_s]] = True
    cxx = chh = 0.0
    for _ in range(NOISE_REPLICATES):
        nz = rng.standard_normal((n_s, 2)) * np.sqrt(var_n)
        nr = rng.standard_normal((n_s, 2)) * rate_noise_m_s
        dl, dv, dx = _closed_loop(rb.sens_l, rb.sens, rb.accel, nz, nr, alpha, rb.dt_s, reset)
        seen = smooth + dl + nz
        q = _quantize(seen, LENGTH_STEP_M) - seen
        # the host's rate error: its filter on what it sees (the future lengths within
        # its window have moved under the noise's force) less the legs' true rate
        e = _length_rates(dl + nz + q, rb.cuts, rb.dt_s) - dv
        h_host = np.einsum("kij,kj->ki", rb.sens_l, q) + np.einsum("kij,kj->ki", rb.sens, e)
        h = h_host - np.einsum("kij,kj->ki", rb.sens, nr)
        cxx += float(np.sum(h[k] * h[k]) + np.sum(h[k] * dx[k]))
        chh += float(np.sum(h_host[k] * h_host[k]))
    n = 2 * len(k)
    return n * var_qu, cxx / NOISE_REPLICATES + n * var_qu, chh / NOISE_REPLICATES


def trial_moments(
    rb: Rebuilt,
    alpha: float,
    limit_n: float = math.inf,
    seed: int = 0,
    noise: bool = True,
    rate_noise_m_s: float = 0.0,
) -> Moments:
    """The sums of one trial's rows, with the sensor noise's share at the lag ``alpha``
    and the board's rate noise ``rate_noise_m_s`` (``noise`` False: none, for exact
    data)."""
    k = _rows(rb, limit_n)
    y = (rb.u_n[k + 1] - rb.u_n[k]).ravel()
    x = (rb.c_n[k] - rb.u_n[k]).ravel()
    if noise and len(k):
        cxy, cxx, chh = _noise_moments(rb, k, alpha, rate_noise_m_s, seed)
    else:
        cxy = cxx = chh = 0.0
    ss = float(np.sum(rb.sens[k] ** 2))
    return Moments(float(x @ y), float(x @ x), cxy, cxx, int(x.size), float(y @ y), chh, ss)


def solve_alpha(ms: Sequence[Moments]) -> float:
    """Bias-compensated least squares: (sum xy - E[noise xy]) / (sum xx - E[noise xx])."""
    num = sum(m.sxy - m.cxy for m in ms)
    den = sum(m.sxx - m.cxx for m in ms)
    return num / den if den > 0 else math.nan


def rate_noise_of(ms: Sequence[Moments], alpha: float) -> float:
    """The board's own rate noise (m/s, 1 sigma), which it never reports, from what the
    lag equation leaves unexplained: its residual y - a x is a (dc/dl' n_r - h_host)
    plus the force's rounding, so a^2 |dc/dl'|^2 var(n_r) is the residual's sum of
    squares less a^2 E[h_host^2] and the rounding's."""
    n = sum(m.n for m in ms)
    ssr = sum(m.syy - 2 * alpha * m.sxy + alpha * alpha * m.sxx for m in ms)
    rounding = n * FORCE_STEP_N**2 / 12.0 * (1.0 + (1.0 - alpha) ** 2)
    rest = ssr - alpha * alpha * sum(m.chh for m in ms) - rounding
    gain = alpha * alpha * sum(m.sens_sq for m in ms)
    return math.sqrt(rest / gain) if rest > 0 and gain > 0 else 0.0


def _alpha_at(
    rbs: Sequence[Rebuilt], limit_n: float, seed: int, noise: bool = True
) -> tuple[float, list[Moments], float]:
    """The bias-compensated estimate, its noise share recomputed at the estimate and at
    the board's rate noise the residual then shows (the share depends on both through
    the loop's response to the noise); three rounds settle both to < 0.1 %. Returned:
    the estimate, its sums, and that rate noise (m/s; 0 without ``noise``)."""
    alpha, rate_noise = 0.5, 0.0
    ms: list[Moments] = []
    for _ in range(3):
        ms = [
            trial_moments(rb, alpha, limit_n, seed + i, noise, rate_noise)
            for i, rb in enumerate(rbs)
        ]
        a = solve_alpha(ms)
        alpha = min(max(a, 1e-3), 1.0) if math.isfinite(a) else 1.0
        if noise:
            rate_noise = rate_noise_of(ms, alpha)
    return solve_alpha(ms), ms, rate_noise


def _force_limit(rbs: Sequence[Rebuilt], alpha: float, rms_n: float) -> ForceLimit:
    """Saturation: delivered at its largest while the lag's one-step prediction from the
    delivered force and the rebuilt command goes beyond it by 3 rms residuals."""
    peak, hits = _peak(rbs), []
    for rb in rbs:
        k = np.flatnonzero(rb.usable[:-1] & rb.usable[1:])
        pred = rb.u_n[k] + alpha * (rb.c_n[k] - rb.u_n[k])
        got = np.abs(rb.u_n[k + 1])
        sat = (got >= peak - AT_LIMIT_N) & (np.abs(pred) > got + 3.0 * rms_n)
        hits.extend(got[sat].tolist())
    if len(hits) >= MIN_SATURATED:
        est = float(np.median(hits))
        return ForceLimit(True, est, est - FORCE_STEP_N, est + FORCE_STEP_N, len(hits))
    return ForceLimit(False, peak, peak, math.inf, len(hits))


def _peak(rbs: Sequence[Rebuilt]) -> float:
    """The largest delivered force (either sign) of the usable rows."""
    peak = 0.0
    for rb in rbs:
        ok = rb.usable[:-1] & rb.usable[1:]
        if ok.any():
            peak = max(peak, float(np.abs(rb.u_n[1:][ok]).max()))
    return peak


#: Samples at the limit with the lag predicting beyond it that make a limit "reached".
MIN_SATURATED = 5


def fit_rebuilt(
    rbs: Sequence[Rebuilt],
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    delay: int = 0,
    noise: bool = True,
) -> ActuatorFit:
    """The lag and the force limit from rebuilt trials (``rebuild_commands``); the
    interval a bootstrap over the trials (each trial's sums resampled whole). ``noise``
    False: exact data, no sensor noise or rounding to compensate."""
    rbs = [rb for rb in rbs if rb is not None and len(_rows(rb, math.inf))]
    if not rbs:
        raise ValueError("no trial with a recorded walk to fit the actuator to")
    dt = float(np.median([rb.dt_s for rb in rbs]))
    # rows at the largest delivered force are left out: at a limit they do not obey the
    # linear equation, and without one they are a few
    alpha, ms, rate_noise = _alpha_at(rbs, _peak(rbs), seed, noise)
    rms = _rms(ms, alpha)
    limit = _force_limit(rbs, alpha, rms)
    rng = np.random.default_rng(seed)
    boot = np.array(
        [solve_alpha([ms[i] for i in rng.integers(0, len(ms), len(ms))]) for _ in range(n_boot)]
    )
    boot = boot[np.isfinite(boot)]
    lo, hi = np.percentile(boot, [2.5, 97.5]) if len(boot) else (math.nan, math.nan)
    if noise:
        lo, hi = _with_share_systematic(ms, alpha, float(lo), float(hi))
    pinned = len(ms) >= 2 and lo > 0.0 and hi < 1.0 and alpha < 1.0
    reason = _undithered(rbs) if noise else ""
    pinned = pinned and not reason
    bw = bandwidth_of_alpha(alpha, dt)
    # not pinned: a one-sided bound; an interval wholly at or above a = 1 (no lag, the
    # estimate a few % high) bounds the lag by its own width: below 1 - width, told apart
    low_alpha = float(lo) if pinned else min(float(lo), 1.0 - float(hi - lo))
    return ActuatorFit(
        bandwidth_hz=bw,
        ci_low_hz=bandwidth_of_alpha(low_alpha, dt) if math.isfinite(lo) else 0.0,
        ci_high_hz=bandwidth_of_alpha(float(hi), dt) if pinned else math.inf,
        pinned=bool(pinned),
        alpha=float(alpha),
        alpha_ci=(float(lo), float(hi)),
        dt_s=dt,
        delay_samples=delay,
        n_samples=sum(m.n for m in ms),
        n_trials=len(ms),
        force_limit=limit,
        method=(
            "bias-compensated least squares on the board's lag equation (the host's "
            "rebuild noise simulated and removed); 95 % bootstrap over trials, with the "
            f"simulated noise share's +-{SHARE_SYSTEMATIC:.0%} added in quadrature"
        ),
        rms_residual_n=rms,
        rate_noise_m_s=rate_noise,
        reason=reason,
    )


def _undithered(rbs: Sequence[Rebuilt]) -> str:
    """Why the lengths' errors cannot be simulated, or "": lengths that show less scatter
    than their own rounding (a noise-free encoder) round to a slow staircase whose
    errors, with the rate filter's own curvature error, are as large as the command's
    gap to the delivered force, and neither is random enough to simulate. Measured on a
    virtual robot without sensor noise: 80 Hz read 25-28 Hz with a bootstrap interval
    that excluded 80."""
    var = float(np.median([np.mean(_length_noise_var(rb)) for rb in rbs]))
    if var < 2.0 * LENGTH_STEP_M**2 / 12.0:
        return (
            f"the leg lengths scatter by {math.sqrt(var) * 1e3:.3f} mm (1 sigma), no more "
            f"than their {LENGTH_STEP_M * 1e3:.2f} mm rounding alone makes: the host's rate "
            "estimate cannot be corrected; the fit needs a length sensor with some noise "
            "(or dither)"
        )
    return ""


#: Relative uncertainty (95 %) of the simulated noise share. The share is a linearised
#: simulation of what the host's rebuild gets wrong; measured against the board's own
#: commands on default virtual robots (tests/rig/test_actuator_fit.py), the realized
#: share came out 11 % and 15 % above the simulated one (80 Hz read 77.0 and 77.6 Hz
#: where the realized share gives 80.2 and 80.0), with about 4 % of realization
#: scatter between sessions of 4 trials. The bootstrap over trials does not see a
#: share wrong by the same factor in every trial; this does.
SHARE_SYSTEMATIC = 0.25


def _with_share_systematic(
    ms: Sequence[Moments], alpha: float, lo: float, hi: float
) -> tuple[float, float]:
    """The bootstrap interval (lo, hi) of ``alpha`` widened, in quadrature, by the
    estimate's shift when the simulated noise share is ``SHARE_SYSTEMATIC`` larger or
    smaller."""

    def at(scale: float) -> float:
        num = sum(m.sxy - m.cxy for m in ms)
        den = sum(m.sxx - m.cxy - scale * (m.cxx - m.cxy) for m in ms)
        return num / den if den > 0 else math.inf

    up, down = at(1.0 + SHARE_SYSTEMATIC) - alpha, alpha - at(1.0 - SHARE_SYSTEMATIC)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return lo, hi
    return alpha - math.hypot(alpha - lo, down), alpha + math.hypot(hi - alpha, up)


def _rms(ms: Sequence[Moments], alpha: float) -> float:
    n = sum(m.n for m in ms)
    ss = sum(m.syy - 2 * alpha * m.sxy + alpha * alpha * m.sxx for m in ms)
    return math.sqrt(max(ss, 0.0) / n) if n else math.nan


def choose_delay(logs: Sequence, params_of, trials: int = 1) -> int:
    """The HOST_CMD-to-board delay (samples) whose rebuilt command best explains the
    delivered force (least squares residual of the lag's equation), on a few trials."""
    best, best_ss = DELAYS[0], math.inf
    sample = [g for g in logs if g.states][:trials]
    for d in DELAYS:
        ss = 0.0
        for g in sample:
            rb = rebuild_commands(g, params_of(g), d)
            if rb is None:
                continue
            k = _rows(rb, math.inf)
            y = (rb.u_n[k + 1] - rb.u_n[k]).ravel()
            x = (rb.c_n[k] - rb.u_n[k]).ravel()
            ss += float(y @ y - (x @ y) ** 2 / (x @ x)) if x @ x > 0 else 0.0
        if ss < best_ss:
            best, best_ss = d, ss
    return best


def fit_actuator(
    logs: Sequence,
    params: Mapping[int, WalkerParams] | None = None,
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    delay: int | None = None,
) -> ActuatorFit:
    """The actuator's lag and force limit from a session's trial logs (``TrialLog``s, as
    ``rig.calibrate.trial_logs`` yields them) and each condition's nominal walker
    (``{condition: protocol.params_for(c)}``; default: the walker each trial recorded):
    what the board's firmware computes with. Never reads a virtual robot's truth, nor
    the protocol's ``virtual:`` settings."""

    def params_of(log) -> WalkerParams:
        if params is not None and log.info.condition in params:
            return params[log.info.condition]
        if log.params is None:
            raise ValueError(f"trial {log.info.trial}: no walker parameters recorded")
        return log.params

    logs = list(logs)
    if delay is None:
        delay = choose_delay(logs, params_of)
    rbs = [rebuild_commands(g, params_of(g), delay) for g in logs]
    return fit_rebuilt(rbs, n_boot=n_boot, seed=seed, delay=delay)
