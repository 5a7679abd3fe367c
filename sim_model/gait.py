"""Gait analysis: descriptors of a step, the limit cycle and its stability.

Definitions (per step, on the limit cycle where every step is the same):

- walking speed v = S / T, with S the advance of the contact point over the step
  (rolling included) and T the step period;
- restored mechanical energy E = the actuators' net work over the step,
  integral of u . l' dt. On the limit cycle it equals the heel-strike loss, so
  it is the energy the parametric excitation restores each step;
- specific resistance SR = E / (M g S), M the whole robot's mass. The same with
  the absolute work (integral of |u_1 l_1'| + |u_2 l_2'|) is ``specific_resistance_abs``;
  it is what an actuator without regeneration would pay.

The paper's Table II values (0.5523 m/s, 0.2076 J, 0.1921 for Model 1) are not
consistent with SR = E/(MgS) for any plausible step (they imply S = 7 mm), so
both versions are reported and compared in the README.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from sim_model.hybrid import ATOL, RTOL, GaitState, Integrator, SimResult, StepRecord, simulate
from sim_model.params import FIELDS, MODEL1, WalkerParams

#: A launch that walks for the Table I walkers; the limit cycle is found from it.
DEFAULT_GUESS = GaitState(
    theta_1_rad=-0.43,
    l_1_m=0.415,
    l_2_m=0.42,
    dtheta_1_rad_s=2.0,
    dtheta_2_rad_s=0.5,
    tau0_s=0.48,
)


@dataclass(frozen=True)
class GaitDescriptors:
    speed_m_s: float
    step_period_s: float
    step_length_m: float
    restored_energy_j: float
    """Net actuator work per step (= heel-strike loss on the limit cycle)."""
    restored_energy_abs_j: float
    """Absolute actuator work per step."""
    impact_loss_j: float
    """Heel-strike loss: ``impact_loss_foot_j + impact_loss_lock_j``."""
    impact_loss_foot_j: float
    """The foot's share (the new stance leg's joint keeping its rate)."""
    impact_loss_lock_j: float
    """The joint's share: what eq. 12's lock adds (about zero under keep_stance_rate)."""
    specific_resistance: float
    """restored_energy_j / (M g S)."""
    specific_resistance_abs: float
    """restored_energy_abs_j / (M g S)."""
    peak_force_n: float


def descriptors(params: WalkerParams, step: StepRecord) -> GaitDescriptors:
    mgs = params.total_mass_kg * params.g_m_s2 * step.step_length_m
    return GaitDescriptors(
        speed_m_s=step.speed_m_s,
        step_period_s=step.period_s,
        step_length_m=step.step_length_m,
        restored_energy_j=step.work_net_j,
        restored_energy_abs_j=step.work_abs_j,
        impact_loss_j=step.impact_loss_j,
        impact_loss_foot_j=step.impact_loss_foot_j,
        impact_loss_lock_j=step.impact_loss_lock_j,
        specific_resistance=step.work_net_j / mgs,
        specific_resistance_abs=step.work_abs_j / mgs,
        peak_force_n=step.peak_force_n,
    )


class NoGaitError(Exception):
    """The walker did not settle into a gait; ``reason`` says how it failed."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True)
class LimitCycle:
    params: WalkerParams
    state: GaitState
    """The fixed point of the step map (post-impact state)."""
    step: StepRecord
    """The periodic step itself."""
    eigenvalues: np.ndarray
    """Eigenvalues of the step map's Jacobian at the fixed point."""
    residual: float
    """max |P(x*) - x*| at the returned fixed point."""

    @property
    def eigenvalues_abs(self) -> np.ndarray:
        return np.sort(np.abs(self.eigenvalues))[::-1]

    @property
    def stable(self) -> bool:
        return bool(np.all(np.abs(self.eigenvalues) < 1.0))

    @property
    def gait(self) -> GaitDescriptors:
        return descriptors(self.params, self.step)

    def summary(self) -> dict:
        """The fields ``rig sim`` prints."""
        return {
            **asdict(self.gait),
            "stable": self.stable,
            "eigenvalues_abs": [float(v) for v in self.eigenvalues_abs],
            "fixed_point": asdict(self.state),
            "residual": self.residual,
        }


def step_map(
    params: WalkerParams,
    x: np.ndarray,
    integrator: Integrator = "fast",
    rtol: float = RTOL,
    atol: float = ATOL,
) -> tuple[np.ndarray, SimResult]:
    """P(x): the post-impact state one step after ``x`` (a GaitState vector)."""
    r = simulate(params, GaitState.from_vector(x), 1, integrator, rtol, atol)
    if r.failure is not None:
        raise NoGaitError(r.failure, f"step map failed at x = {np.array2string(x, precision=4)}")
    return r.final.to_vector(), r


def map_jacobian(params: WalkerParams, x: np.ndarray, rel_step: float = 1e-6) -> np.ndarray:
    """Central finite-difference Jacobian of the step map."""
    n = x.size
    Jm = np.empty((n, n))
    for j in range(n):
        h = rel_step * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        Jm[:, j] = (step_map(params, xp)[0] - step_map(params, xm)[0]) / (2 * h)
    return Jm


def find_limit_cycle(
    params: WalkerParams,
    guess: GaitState | None = None,
    walk_steps: int = 20,
    tol: float = 1e-10,
    max_iter: int = 12,
) -> LimitCycle:
    """The periodic gait: walk ``walk_steps`` from ``guess``, then Newton on P(x) - x = 0.

    Raises NoGaitError with the failure reason if the walk falls or Newton does not
    converge (the gait may not exist, or ``guess`` is outside its basin).
    """
    start = guess or DEFAULT_GUESS
    if walk_steps:
        walk = simulate(params, start, walk_steps)
        if walk.failure is not None:
            raise NoGaitError(walk.failure, f"fell after {walk.n_steps} of {walk_steps} steps")
        start = walk.final
    x = start.to_vector()
    Jm = None
    for _ in range(max_iter):
        fx, _ = step_map(params, x)
        r = fx - x
        if np.max(np.abs(r)) < tol:
            break
        Jm = map_jacobian(params, x)
        try:
            dx = np.linalg.solve(Jm - np.eye(x.size), -r)
        except np.linalg.LinAlgError:
            raise NoGaitError("newton", "singular step-map Jacobian") from None
        # damp large Newton steps (a bad guess can leave the basin)
        scale = min(1.0, 0.1 / max(1e-300, np.max(np.abs(dx))))
        x = x + scale * dx
    else:
        raise NoGaitError(
            "newton", f"no convergence in {max_iter} iterations (|r| = {np.max(np.abs(r)):.2e})"
        )
    fx, res = step_map(params, x)
    Jm = map_jacobian(params, x)
    return LimitCycle(
        params=params,
        state=GaitState.from_vector(x),
        step=res.steps[0],
        eigenvalues=np.linalg.eigvals(Jm),
        residual=float(np.max(np.abs(fx - x))),
    )


def continue_cycle(base: WalkerParams, target: dict[str, float], start: LimitCycle, n: int):
    """Walk the fixed point from ``start`` to ``base.replace(**target)`` in n even steps."""
    lc = start
    p0 = start.params
    for k in range(1, n + 1):
        f = k / n
        changes = {
            name: getattr(p0, name) + f * (v - getattr(p0, name)) for name, v in target.items()
        }
        lc = find_limit_cycle(base.replace(**changes), lc.state, walk_steps=0)
    return lc


#: Fields that are thresholds of the simulator, not of the walker, and the actuators' lag,
#: which ``simulate`` (so the limit cycle) does not see: set at once, never continued in
#: (a bandwidth continued from inf would be NaN on the way).
_THRESHOLDS = ("theta_fall_rad", "hip_min_m", "step_timeout_s", "actuator_bandwidth_hz")
#: The smallest continuation step, as a fraction of the way, before the gait counts as lost.
_MIN_FRACTION = 1.0 / 256


def continue_adaptive(start: LimitCycle, target: WalkerParams) -> LimitCycle:
    """The fixed point of ``target``, followed from ``start`` (a gait of a walker with the
    same rules) along the straight line between their numeric parameters, with a step
    that halves where Newton loses the gait and grows where it holds. NoGaitError when
    even a 1/256 step fails, saying how far it got."""
    p0 = start.params
    names = [
        f
        for f in FIELDS
        if FIELDS[f].type != "str" and f not in _THRESHOLDS and getattr(p0, f) != getattr(target, f)
    ]
    fixed = {f: getattr(target, f) for f in _THRESHOLDS}
    lc, frac, df = start, 0.0, 1.0 / 8
    while frac < 1.0:
        df = min(df, 1.0 - frac)
        nxt = frac + df
        p = (
            target
            if nxt >= 1.0
            else p0.replace(
                **fixed,
                **{f: getattr(p0, f) + nxt * (getattr(target, f) - getattr(p0, f)) for f in names},
            )
        )
        try:
            lc = find_limit_cycle(p, lc.state, walk_steps=0)
        except NoGaitError as e:
            df /= 2.0
            if df < _MIN_FRACTION:
                raise NoGaitError(
                    e.reason,
                    f"continuation in {', '.join(names)} lost the gait {frac:.0%} of the way",
                ) from None
            continue
        frac, df = nxt, df * 1.5
    return lc


def reach_limit_cycle(params: WalkerParams, walk_steps: int = 20) -> LimitCycle:
    """``find_limit_cycle`` from the default guess, and where that fails (a small foot, a
    heavy leg: the guess is outside the gait's basin), by continuation from the nominal
    walker (Model 1 with ``params``' rules) to ``params`` (``continue_adaptive``).

    The direct failure is raised if the nominal walker has no gait either, or nothing
    numeric differs; the continuation's if it loses the gait on the way."""
    try:
        return find_limit_cycle(params, walk_steps=walk_steps)
    except NoGaitError as direct:
        failure = direct
    base = MODEL1.replace(stance_rule=params.stance_rule, impact_rule=params.impact_rule)
    if not math.isfinite(base.u_max_N) and math.isfinite(params.u_max_N):
        # from "no limit" to a limit: start where the limit does not bind yet
        base = base.replace(u_max_N=max(400.0, 4.0 * params.u_max_N))
    if base == params:
        raise failure
    try:
        start = find_limit_cycle(base)
    except NoGaitError:
        raise failure from None
    return continue_adaptive(start, params)


@dataclass(frozen=True)
class CycleTrajectory:
    """A limit cycle's swing phase, fixed point to heel strike, at sample times (model
    labels: leg 1 the stance leg, leg 2 the swing leg), for phase portraits."""

    t_s: np.ndarray
    """(n,) from 0 to the step's period."""
    q: np.ndarray
    """(n, 8) eq. 1 coordinates."""
    qd: np.ndarray
    """(n, 8) their rates."""

    def theta(self, leg: int) -> np.ndarray:
        return self.q[:, 2 if leg == 1 else 6]

    def dtheta(self, leg: int) -> np.ndarray:
        return self.qd[:, 2 if leg == 1 else 6]


def cycle_trajectory(lc: LimitCycle, n_points: int = 200) -> CycleTrajectory:
    """The step of ``lc`` from its fixed point, sampled at ``n_points`` even times over its
    period: the step map keeps only the section, a phase portrait needs the path between.
    scipy's DOP853 on the model's right-hand side at the step map's tolerances; no events,
    as the period is known."""
    from scipy.integrate import solve_ivp

    from sim_model.dynamics import N_Q, N_Y, rhs

    params, start = lc.params, lc.state
    p = params.to_array(tau0_s=start.tau0_s, l_hold_m=start.l_1_m)
    q0, qd0 = start.full_state(params)
    y0 = np.zeros(N_Y)
    y0[:N_Q], y0[N_Q : 2 * N_Q] = q0, qd0

    def f(t: float, y: np.ndarray) -> np.ndarray:
        dy = np.empty_like(y)
        rhs(t, y, p, dy)
        return dy

    t = np.linspace(0.0, lc.step.period_s, n_points)
    sol = solve_ivp(f, (0.0, t[-1]), y0, method="DOP853", t_eval=t, rtol=RTOL, atol=ATOL)
    if not sol.success:
        raise NoGaitError("integrator", sol.message)
    y = sol.y.T
    return CycleTrajectory(t, y[:, :N_Q].copy(), y[:, N_Q : 2 * N_Q].copy())
