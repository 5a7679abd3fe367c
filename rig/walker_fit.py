"""The walker's poorly measured parameters, from the heel strikes (``rig calibrate --fit R``).

A lab weighs and measures its robot, but not perfectly: the feet wear, the telescopic
part's mass includes cabling, the masses sit a little off the drawing. The impact map
(eq. 10) turns the measured state just before a heel strike into the rates just after
it, and it depends on the walker's mass matrix and foot geometry, not on the controller
or its timing: so every recorded strike is evidence about them (``rig.strikes``).

The estimate is the maximum of the strikes' Gaussian log-likelihood
(``Residuals.log_likelihood``: each residual column with its own variance, profiled out,
so per-step disturbances widen the intervals instead of biasing them) over the requested
parameters inside their ranges (``RANGES``: what the paper's Table IV tolerances and a
lab's tape measure allow). Intervals: 95 % profile likelihood, each parameter's profile
maximised over the other requested ones. A parameter whose interval reaches an end of
its range is not pinned down by the data, and is reported so.

What is compared: the rates at the first samples after each strike, measured against
the model's prediction from the state before it (the impact law, then the walker's
dynamics under the forces the board reported: ``rig.strikes.held_residual_matrix``).
Comparing a line through those samples with the impact law alone, as the disturbance
estimate does, biases the foot radius by the actuator's lag (virtual robots with
R = 0.46 m, 96 strikes: 0.465 with an ideal actuator, 0.482 (0.476-0.487) at the default
80 Hz); predicting the samples through the recorded forces needs no actuator model and
gives 0.464 (0.460-0.468) at 80 Hz, 0.463 (0.458-0.468) at 40 Hz (55 strikes), 0.464
with an ideal actuator; with R = 0.50, 0.500 (0.496-0.504) and 0.497 (0.492-0.502). What
is left at 0.46 (+0.004, the same with every actuator) comes from the rates before the
impact, read off a line: the plant's true pre-impact rates in their place give 0.459.

The steady gait's period would add evidence too, but it also depends on the host's
reset timing (the heel switch's debounce and the bus: 3.5 ms from strike to the new
trajectory on the virtual robot, +1.5 ms on its period), which the model does not have;
the impact map does not.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: --fit name -> (WalkerParams field, range searched). The ranges: Table IV's tolerances
#: where the paper gives one (m_2: 1.6 +0 -0.5 kg), else what a drawing can be off by.
RANGES: dict[str, tuple[str, tuple[float, float]]] = {
    "R": ("R_m", (0.40, 0.60)),
    "l_4": ("l_4_m", (0.20, 0.40)),
    "l_5": ("l_5_m", (0.0, 0.08)),
    "m_2": ("m_2_kg", (1.1, 1.6)),
    "theta_c_offset": ("theta_c_offset_rad", (-0.3, 0.3)),
}
#: chi-square(1) at 95 %, halved: a profile's drop at the interval's ends.
_HALF_CUT = 3.841458820694124 / 2
#: Profile scan steps across a range (the interval's ends are then refined by bisection).
_SCAN = 40


@dataclass(frozen=True)
class ParameterFit:
    field: str
    estimate: float
    ci_low: float
    ci_high: float
    nominal: float
    pinned: bool
    """Both interval ends inside the range: the strikes pin it down."""


@dataclass(frozen=True)
class WalkerFit:
    parameters: dict[str, ParameterFit]
    """--fit name -> its fit."""
    log_likelihood: float
    """The strikes' log-likelihood at the estimate."""
    nominal_log_likelihood: float
    """... and at the nominal walker: how much the fit gained."""

    @property
    def values(self) -> dict[str, float]:
        """WalkerParams field -> estimate: what the calibrated model's walker gets."""
        return {p.field: p.estimate for p in self.parameters.values()}


def strike_log_likelihood(
    samples: Sequence, walkers: Callable[[dict[str, float]], Mapping[int, object]]
) -> Callable[[dict[str, float]], float]:
    """The strikes' log-likelihood as a function of walker values (field -> value);
    ``walkers(values)`` gives condition -> walker."""
    from rig.strikes import Residuals, held_arrays, held_residual_matrix

    arrays = held_arrays(samples)  # once: the fit evaluates hundreds of walkers
    none = np.zeros(2)

    def ll(values: dict[str, float]) -> float:
        r = held_residual_matrix(arrays, walkers(values))
        return Residuals("", r, none).log_likelihood

    return ll


def fit_walker(
    names: Sequence[str],
    nominal: dict[str, float],
    ll: Callable[[dict[str, float]], float],
    progress: Callable[[str], None] | None = None,
) -> WalkerFit:
    """Maximum-likelihood values of ``names`` (``RANGES`` keys) with profile intervals;
    ``nominal``: field -> the protocol's value, where the search starts; ``progress``:
    told what is being done, now and then (a fit takes tens of seconds)."""
    from scipy.optimize import brentq, minimize

    if progress is not None:
        ll = _counted(ll, progress, ", ".join(names))

    fields = [RANGES[n][0] for n in names]
    bounds = [RANGES[n][1] for n in names]
    scale = np.array([hi - lo for lo, hi in bounds])

    def values_of(x: np.ndarray) -> dict[str, float]:
        return dict(zip(fields, (float(v) for v in x), strict=True))

    def best(fixed: dict[int, float], start: np.ndarray) -> tuple[float, np.ndarray]:
        """max ll over the coordinates not in ``fixed``, from ``start``."""
        free = [i for i in range(len(fields)) if i not in fixed]
        x = start.copy()
        for i, v in fixed.items():
            x[i] = v
        if not free:
            return ll(values_of(x)), x

        def neg(z: np.ndarray) -> float:
            y = x.copy()
            y[free] = z * scale[free]
            return -ll(values_of(y))

        r = minimize(
            neg,
            x[free] / scale[free],
            method="L-BFGS-B",
            bounds=[(bounds[i][0] / scale[i], bounds[i][1] / scale[i]) for i in free],
            options={"eps": 1e-4},
        )
        y = x.copy()
        y[free] = r.x * scale[free]
        return -float(r.fun), y

    pairs = zip(fields, bounds, strict=True)
    x0 = np.array([min(max(nominal[f], lo), hi) for f, (lo, hi) in pairs])
    top, x_hat = best({}, x0)
    out: dict[str, ParameterFit] = {}
    for i, name in enumerate(names):
        lo_b, hi_b = bounds[i]
        ends = []
        for sign, bound in ((-1, lo_b), (1, hi_b)):
            step = sign * (hi_b - lo_b) / _SCAN
            inside, at = float(x_hat[i]), x_hat
            end = bound
            while True:
                v = inside + step
                if (v - bound) * sign >= 0:
                    break  # the profile never dropped enough within the range
                prof, at_v = best({i: v}, at)
                if top - prof > _HALF_CUT:

                    def drop(u: float, at: np.ndarray = at, i: int = i) -> float:
                        return top - best({i: u}, at)[0] - _HALF_CUT

                    end = brentq(drop, inside, v, xtol=1e-4 * (hi_b - lo_b))
                    break
                inside, at = v, at_v
            ends.append(float(end))
        lo, hi = ends
        pinned = lo > lo_b and hi < hi_b
        out[name] = ParameterFit(fields[i], float(x_hat[i]), lo, hi, nominal[fields[i]], pinned)
    return WalkerFit(out, top, ll({f: nominal[f] for f in fields}))


def _counted(ll, progress: Callable[[str], None], what: str):
    """``ll``, telling ``progress`` how many walkers it has evaluated, every 10th."""
    n = 0

    def counted(values: dict[str, float]) -> float:
        nonlocal n
        n += 1
        if n % 10 == 0:
            progress(f"fitting {what} to the heel strikes: {n} walkers evaluated")
        return ll(values)

    return counted


def model_values(fit: WalkerFit, ll: Callable[[dict[str, float]], float]) -> dict[str, float]:
    """WalkerParams field -> value for the calibrated model: the pinned parameters only,
    re-maximised with the others at their nominal values. An unpinned estimate sits
    anywhere along a flat likelihood; the lab's own measurement is the better value
    there, and the pinned ones are then the best given it."""
    from scipy.optimize import minimize

    pinned = [n for n, p in fit.parameters.items() if p.pinned]
    if len(pinned) == len(fit.parameters):
        return fit.values
    if not pinned:
        return {}
    fields = [RANGES[n][0] for n in pinned]
    bounds = [RANGES[n][1] for n in pinned]
    scale = np.array([hi - lo for lo, hi in bounds])
    fixed = {p.field: p.nominal for p in fit.parameters.values() if not p.pinned}

    def neg(z: np.ndarray) -> float:
        return -ll({**fixed, **dict(zip(fields, (float(v) for v in z * scale), strict=True))})

    x0 = np.array([fit.parameters[n].estimate for n in pinned]) / scale
    box = [(lo / s, hi / s) for (lo, hi), s in zip(bounds, scale, strict=True)]
    r = minimize(neg, x0, method="L-BFGS-B", bounds=box, options={"eps": 1e-4})
    return dict(zip(fields, (float(v) for v in r.x * scale), strict=True))


def check_names(names: Sequence[str], varied: set[str]) -> str | None:
    """Why ``names`` cannot be fitted (one line), or None. ``varied``: the WalkerParams
    fields the protocol's conditions set (a condition's value is not a walker constant)."""
    for n in names:
        field = RANGES[n][0]
        if field in varied:
            return f"--fit {n}: the protocol's conditions set {field}; fit only what they share"
    return None
