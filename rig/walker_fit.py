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

Not yet behind ``rig calibrate --fit``: the estimator is right (tests/rig/test_walker_fit.py:
the model's own strikes give back their foot radius), but the measured rates after a
strike are not yet good enough for it. They bend within a sample or two of the impact
by an amount that depends on the actuator's bandwidth, and that bias is as large as the
interval: on virtual robots with R = 0.46 m (96 strikes) the fit gives 0.465
(0.461-0.470) with an ideal actuator and 0.482 (0.476-0.487) with the default 80 Hz lag,
and where the rates are read (``rig.strikes.AFTER_X``) moves it by 0.015. Predicting the
first samples after the impact through the actuator's lag (identified first) is the way
on. The steady gait's period would add evidence too, but it also depends on the host's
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
    from rig.strikes import Residuals, residual_matrix, strike_arrays

    arrays = strike_arrays(samples)  # once: the fit evaluates thousands of walkers
    none = np.zeros(2)

    def ll(values: dict[str, float]) -> float:
        return Residuals("", residual_matrix(arrays, walkers(values)), none).log_likelihood

    return ll


def fit_walker(
    names: Sequence[str],
    nominal: dict[str, float],
    ll: Callable[[dict[str, float]], float],
) -> WalkerFit:
    """Maximum-likelihood values of ``names`` (``RANGES`` keys) with profile intervals;
    ``nominal``: field -> the protocol's value, where the search starts."""
    from scipy.optimize import brentq, minimize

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


def check_names(names: Sequence[str], varied: set[str]) -> str | None:
    """Why ``names`` cannot be fitted (one line), or None. ``varied``: the WalkerParams
    fields the protocol's conditions set (a condition's value is not a walker constant)."""
    for n in names:
        field = RANGES[n][0]
        if field in varied:
            return f"--fit {n}: the protocol's conditions set {field}; fit only what they share"
    return None
