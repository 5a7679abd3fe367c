"""``rig calibrate``: what the model does not know, estimated from recorded trials.

A lab has the robot's logs, not its true parameters. This reads only what a real
robot's session holds (session.yaml's protocol and trials.csv, and each trial's MCAP;
never a virtual robot's ``virtual_truth.yaml``) and estimates, with an interval, what
the model otherwise assumes:

- ``launch``: the operator's launch, from the state the board reports when the host
  starts the trajectory (``launch_sample``: the first BOARD_STATE/LEG_ANGLES after the
  trial's ``launch`` event that shows the release), as an offset from each condition's
  nominal launch centre (``sim_model.montecarlo.launch_centre``): mean offsets and
  standard deviations of the stance angle and the two rates, pooled over conditions
  (one operator, one hand). Intervals: 95 % profile likelihood of the Gaussian launch
  model the predictions use (``profile_intervals``; a bootstrap's percentile interval
  of a standard deviation under-covers at 20-40 launches). Sensor noise (IMU-grade,
  ~1e-3 rad, 1e-2 rad/s) is left in: it is two orders below the launch's scatter.

- ``disturbance``: the per-step disturbance, from every recorded heel strike: the
  measured change of the legs' rates against the impact law's (``rig.strikes``); the
  residuals' standard deviations, less the sensor noise's share, are the Gaussian rate
  changes ``sim_model.launch.StepDisturbance`` adds after each impact (profile-likelihood
  intervals of the residuals' sd, carried through the same subtraction). Their means are
  reported too (``strike_mean_*``): far from zero, the walker's parameters or the impact
  law are off, which the disturbance cannot absorb. The two impact laws are compared by
  how well each predicts the strikes (``Residuals.log_likelihood``), which with hundreds
  of strikes tells them apart where the success rates cannot.

- ``R``, ``l_4``, ``l_5``, ``m_2``, ``theta_c_offset`` (any of them,
  ``rig.walker_fit.RANGES``): the walker's poorly measured parameters (the last is the
  counterweight arms' mounting error, added to every condition's theta_c), from the
  same heel strikes: the rates at the first samples
  after each strike against the model's prediction from the state before it through the
  forces the board reported (``rig.strikes``). Intervals: 95 % profile likelihood within
  the parameter's range; one whose interval reaches its range's end is not pinned down.
  The calibrated model gets the pinned ones only, re-fitted with the others at their
  nominal values (``rig.walker_fit.model_values``); a parameter a condition sets cannot
  be fitted (its value is not one walker constant).

- ``actuator``: the actuator's first-order lag (``actuator_bandwidth_hz``) and force limit
  (``force_limit_n``), from BOARD_STATE's delivered forces against the eqs. 14-20 commands
  the host rebuilds from the measured state (``rig.actuator_fit``; 95 % bootstrap over
  trials). A pinned bandwidth reaches every condition's walker
  (``WalkerParams.actuator_bandwidth_hz``: the Monte Carlo walks with the lag; limit
  cycles stay the ideal actuator's). Not pinned: an actuator faster than the data can tell
  ("above ci_low Hz"; the model keeps its ideal actuator), or a limit the gait never
  reached (its largest force is a lower bound; reported only).

A quantity counts as pinned down when its 95 % interval is narrower than the launch's
estimated scatter in that coordinate (for a mean offset: about 16 launches or more; for
a sigma, its own estimate: about 8). Anything else is reported as not pinned down, with its
interval, rather than as a confident number.

The calibrated model predicts every condition with the estimated launch; held-out
conditions (``--holdout``) are left out of the estimate and marked, so the prediction for
them is a test of the calibration, not a fit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rig.atomic import atomic_write_text
from rig.errors import EXIT_USAGE, RigError
from rig.protocol import Protocol, protocol_from_resolved
from rig.session import Session, load_session
from rig.walker_fit import RANGES as WALKER_RANGES
from sim_model.launch import LaunchDistribution, StepDisturbance
from sim_model.params import IMPACT_RULES, resolve_name

#: What ``--fit`` can estimate today.
FITTABLE = ("launch", "disturbance", "actuator", *WALKER_RANGES)
#: The launch coordinates, as (GaitState field, LaunchDistribution mean, sigma).
LAUNCH_COORDS = (
    ("theta_1_rad", "mean_theta_1_rad", "sigma_theta_1_rad"),
    ("dtheta_1_rad_s", "mean_dtheta_1_rad_s", "sigma_dtheta_1_rad_s"),
    ("dtheta_2_rad_s", "mean_dtheta_2_rad_s", "sigma_dtheta_2_rad_s"),
)
#: Fewer launches than this give no launch estimate.
MIN_LAUNCHES = 5
#: Fewer heel strikes than this give no disturbance estimate.
MIN_STRIKES = 10
#: (StepDisturbance field, residual column): the new stance and the new swing leg.
KICK_COORDS = (("sigma_dtheta_1_rad_s", 0), ("sigma_dtheta_2_rad_s", 1))
#: The calibration file's format version.
FORMAT = 1


class CalibrationError(RigError):
    """A calibration that cannot be made (one line, what to do)."""

    def __init__(self, message: str) -> None:
        super().__init__(message, EXIT_USAGE)


@dataclass(frozen=True)
class Estimate:
    estimate: float
    ci_low: float
    ci_high: float
    nominal: float
    pinned: bool
    """Whether the data pin the quantity down (see the module docstring)."""

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class LaunchSample:
    """One trial's launch, as the board reported it."""

    trial: int
    condition: int
    offset: tuple[float, float, float]
    """(theta_1, dtheta_1, dtheta_2) minus the condition's nominal launch centre."""


@dataclass
class Calibration:
    """What ``rig calibrate`` found: the estimates and the launch the model now uses."""

    sessions: list[str]
    fit: tuple[str, ...]
    parameters: dict[str, Estimate] = field(default_factory=dict)
    launch: LaunchDistribution | None = None
    impact_rule: str = "lock"
    method: str = "profile likelihood, 95 %"
    held_out: tuple[int, ...] = ()
    n_launches: int = 0
    disturbance: StepDisturbance | None = None
    n_strikes: int = 0
    strike_log_likelihood: dict[str, float] = field(default_factory=dict)
    """Impact law -> how well it predicts the recorded strikes (``--fit disturbance``)."""
    residuals: dict[str, Any] = field(default_factory=dict, repr=False)
    """Impact law -> its ``rig.strikes.Residuals`` (not written to the file)."""
    walker: dict[str, float] = field(default_factory=dict)
    """WalkerParams field -> the value the calibrated model uses (the pinned ones of
    ``R``, ``l_4``, ``l_5``, ``m_2``; their estimates are in ``parameters``)."""
    walker_log_likelihood: tuple[float, float] | None = None
    """The strikes' log-likelihood (fitted, nominal walker) of the walker fit."""
    actuator_bandwidth_hz: float | None = None
    """The actuators' fitted lag (``rig.actuator_fit``; inf: none), which the calibrated
    model walks with (``WalkerParams.actuator_bandwidth_hz``); None: not fitted."""

    def to_doc(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "sessions": self.sessions,
            "fit": list(self.fit),
            "method": self.method,
            "held_out_conditions": list(self.held_out),
            "n_launches": self.n_launches,
            "impact_rule": self.impact_rule,
            "launch": dataclasses.asdict(self.launch) if self.launch else None,
            "n_strikes": self.n_strikes,
            "disturbance": dataclasses.asdict(self.disturbance) if self.disturbance else None,
            "strike_log_likelihood": self.strike_log_likelihood,
            "walker": dict(self.walker),
            "actuator_bandwidth_hz": self.actuator_bandwidth_hz,
            "parameters": {k: v.as_dict() for k, v in self.parameters.items()},
        }


def write_calibration(path: Path, cal: Calibration) -> None:
    atomic_write_text(Path(path), yaml.safe_dump(cal.to_doc(), sort_keys=False))


@dataclass(frozen=True)
class CalibratedModel:
    """What a calibration file changes in the model's predictions."""

    launch: LaunchDistribution | None
    disturbance: StepDisturbance | None
    held_out: tuple[int, ...]
    impact_rule: str
    walker: dict[str, float] = field(default_factory=dict)
    """WalkerParams field -> fitted value (``Calibration.walker``)."""
    actuator_bandwidth_hz: float | None = None
    """The walker's actuator lag (Hz; inf: none), or None: the protocol's."""


def calibrated_protocol(protocol: Protocol, path: Path) -> tuple[Protocol, tuple[int, ...]]:
    """``protocol`` with a calibration file's launch, disturbance, impact law, walker
    parameters and actuator lag (what ``--calibration`` predicts with), and the conditions
    it held out."""
    m = read_calibration(path)
    out = apply_calibration(
        protocol, m.launch, m.disturbance, m.impact_rule, m.walker, m.actuator_bandwidth_hz
    )
    return out, m.held_out


def apply_calibration(
    protocol: Protocol,
    launch: LaunchDistribution | None,
    disturbance: StepDisturbance | None,
    impact_rule: str,
    walker: dict[str, float],
    actuator_bandwidth_hz: float | None = None,
) -> Protocol:
    """``protocol`` predicting with what a calibration found (None, {}: unchanged)."""
    out = protocol
    if launch is not None:
        out = dataclasses.replace(out, launch=launch)
    if disturbance is not None:
        out = dataclasses.replace(out, model_disturbance=disturbance)
    if impact_rule != out.base_params().impact_rule:
        out = with_impact_rule(out, impact_rule)
    if walker:
        clash = varied_fields(out) & set(walker)
        if clash:
            raise CalibrationError(
                f"the calibration fits {', '.join(sorted(clash))}, which this protocol's "
                "conditions set; calibrate a protocol whose conditions share them"
            )
        kept = {k: v for k, v in out.robot_overrides.items() if resolve_name(k) not in walker}
        out = dataclasses.replace(out, robot_overrides={**kept, **walker})
    if actuator_bandwidth_hz is not None:
        out = with_robot(out, actuator_bandwidth_hz=actuator_bandwidth_hz)
    return out


def varied_fields(protocol: Protocol) -> set[str]:
    """The WalkerParams fields the protocol's conditions set."""
    return {resolve_name(k) for c in protocol.conditions for k in c.overrides}


def read_calibration(path: Path) -> CalibratedModel:
    """A calibration file's model; CalibrationError (one line) if the file is not one."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        why = e.__class__.__name__
        raise CalibrationError(
            f"{path}: cannot read the calibration ({why}); write one with rig calibrate -o FILE"
        ) from None
    if (
        not isinstance(doc, dict)
        or doc.get("format") != FORMAT
        or not (
            doc.get("launch")
            or doc.get("disturbance")
            or doc.get("walker")
            or doc.get("actuator_bandwidth_hz") is not None
        )
    ):
        raise CalibrationError(
            f"{path}: not a calibration with a launch, a disturbance, walker parameters or an "
            "actuator lag; "
            "write one with rig calibrate SESSION -o FILE"
        )
    try:
        held = tuple(int(c) for c in doc.get("held_out_conditions") or ())
        rule = str(doc.get("impact_rule", "lock"))
        if rule not in IMPACT_RULES:
            raise ValueError(f"impact_rule {rule!r}")
        launch = LaunchDistribution(**doc["launch"]) if doc.get("launch") else None
        kick = doc.get("disturbance")
        disturbance = StepDisturbance(**kick) if kick else None
        if disturbance and min(dataclasses.astuple(disturbance)) < 0:
            raise ValueError("a negative disturbance sigma")
        walker = {str(k): float(v) for k, v in (doc.get("walker") or {}).items()}
        fields = {f for f, _ in WALKER_RANGES.values()}
        for k, v in walker.items():
            if k not in fields or not math.isfinite(v) or v < 0:
                raise ValueError(f"walker {k}: {v}")
        bw = doc.get("actuator_bandwidth_hz")
        if bw is not None:
            bw = float(bw)
            if not bw > 0:  # NaN too
                raise ValueError(f"actuator_bandwidth_hz {bw}")
        return CalibratedModel(launch, disturbance, held, rule, walker, bw)
    except (TypeError, ValueError, AttributeError) as e:
        raise CalibrationError(
            f"{path}: bad launch, disturbance, walker or actuator lag ({e}); rewrite it with "
            "rig calibrate"
        ) from None


def session_protocol(session: Session) -> Protocol:
    if "protocol" not in session.meta:
        raise CalibrationError(f"{session.dir}: session.yaml has no protocol; not a rig session")
    return protocol_from_resolved(session.meta["protocol"])


#: A change between two state samples this large (rad, rad/s) is the launch itself: the
#: virtual robot is held upright and set into its launch state at once, a few ms after
#: the host's launch event (the command's way to the board and the next state frame).
LAUNCH_JUMP = (0.05, 0.2)
#: How long after the launch event a jump is looked for (s).
LAUNCH_WINDOW_S = 0.05


def _legs(s) -> tuple[float, float, float]:
    """(stance angle, stance rate, swing rate) of a state sample."""
    if s.stance_leg == 1:
        return s.theta1_rad, s.theta1_dot_rad_s, s.theta2_dot_rad_s
    return s.theta2_rad, s.theta2_dot_rad_s, s.theta1_dot_rad_s


def launch_sample(log, centre) -> tuple[float, float, float] | None:
    """(theta_1, dtheta_1, dtheta_2) of the trial's launch minus ``centre``, or None if
    the trial has no launch or no state after it.

    The launch state is the first sample after the trial's ``launch`` event that jumps
    away from the one before it (``LAUNCH_JUMP``, within ``LAUNCH_WINDOW_S``): where the
    robot is released into motion, as the virtual robot is. Without such a jump (a hand
    that moves the robot smoothly up to the release) it is the first sample at the event,
    back-dated to it along its rate."""
    t_launch = next((e.t_trial_s for e in log.events if e.kind == "launch"), None)
    if t_launch is None:
        return None
    after = [s for s in log.states if s.t_trial_s >= t_launch]
    if not after:
        return None
    before = [s for s in log.states if s.t_trial_s < t_launch]
    prev = _legs(before[-1]) if before else _legs(after[0])
    chosen = None
    for s in after:
        if s.t_trial_s > t_launch + LAUNCH_WINDOW_S:
            break
        x = _legs(s)
        if (
            abs(x[0] - prev[0]) > LAUNCH_JUMP[0]
            or max(abs(x[1] - prev[1]), abs(x[2] - prev[2])) > LAUNCH_JUMP[1]
        ):
            chosen = x
            break
        prev = x
    if chosen is None:
        th, w1, w2 = _legs(after[0])
        chosen = (th - w1 * (after[0].t_trial_s - t_launch), w1, w2)
    th, w1, w2 = chosen
    return (th - centre.theta_1_rad, w1 - centre.dtheta_1_rad_s, w2 - centre.dtheta_2_rad_s)


def trial_logs(sessions: Sequence[Session], protocol: Protocol, holdout: Sequence[int] = ()):
    """(row, log) of every readable trial of the sessions outside ``holdout`` conditions:
    each trial file read once, whatever the fits take from it."""
    known = {c.index for c in protocol.conditions}
    for session in sessions:
        for row in session.trials:
            if row.condition in holdout or row.condition not in known:
                continue
            try:
                log = session.read(row)
            except Exception:  # an unreadable trial file adds nothing; the others count
                continue
            yield row, log


def read_samples(
    sessions: Sequence[Session], protocol: Protocol, holdout: Sequence[int], fit: Sequence[str]
) -> tuple[list[LaunchSample], list]:
    """The recorded launches (if ``launch`` is fitted) and measurable heel strikes (if
    ``disturbance`` or a walker parameter is), in one pass over the trial files."""
    from rig.strikes import strike_samples
    from sim_model.montecarlo import launch_centre

    centres = (
        {c.index: launch_centre(protocol.params_for(c)) for c in protocol.conditions}
        if "launch" in fit
        else {}
    )
    launches, strikes = [], []
    for row, log in trial_logs(sessions, protocol, holdout):
        if centres:
            off = launch_sample(log, centres[row.condition])
            if off is not None:
                launches.append(LaunchSample(row.trial, row.condition, off))
        if "disturbance" in fit or any(f in WALKER_RANGES for f in fit):
            strikes.extend(strike_samples(log, row.condition))
    return launches, strikes


#: chi-square(1) at 95 %: the likelihood-ratio cut of every interval.
_LR_CUT = 3.841458820694124


def profile_intervals(x: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """95 % profile-likelihood intervals of a Gaussian sample's mean and standard
    deviation (the other profiled out): {theta : 2 (l(theta_hat) - l_p(theta)) <= 3.84}.

    Mean: n log(1 + n (xbar - mu)^2 / S) <= c, so |xbar - mu| <= sqrt(S/n (e^(c/n) - 1)).
    Sigma: 2 n log(sigma / s0) + S / sigma^2 - n <= c with s0^2 = S / n, solved both sides."""
    from scipy.optimize import brentq

    n = len(x)
    S = float(np.sum((x - x.mean()) ** 2))
    half = math.sqrt(S / n * math.expm1(_LR_CUT / n))
    mean_ci = (float(x.mean() - half), float(x.mean() + half))
    s0 = math.sqrt(S / n)
    if s0 == 0.0:
        return mean_ci, (0.0, 0.0)

    def excess(sig: float) -> float:
        return 2 * n * math.log(sig / s0) + S / sig**2 - n - _LR_CUT

    lo = brentq(excess, s0 * 1e-3, s0)
    hi = brentq(excess, s0, s0 * 1e3)
    return mean_ci, (float(lo), float(hi))


def estimate_launch(
    samples: Sequence[LaunchSample], nominal: LaunchDistribution
) -> tuple[LaunchDistribution, dict[str, Estimate]]:
    """Mean offsets and sigmas of the launches (maximum likelihood for the sigma's
    interval, the unbiased sample sd as its estimate), with profile-likelihood intervals."""
    if len(samples) < MIN_LAUNCHES:
        raise CalibrationError(
            f"only {len(samples)} recorded launches (at least {MIN_LAUNCHES} are needed to "
            "estimate the launch); record more trials"
        )
    x = np.array([s.offset for s in samples])
    est: dict[str, Estimate] = {}
    values: dict[str, float] = {}
    for j, (_, mean_name, sigma_name) in enumerate(LAUNCH_COORDS):
        m, s = float(x[:, j].mean()), float(x[:, j].std(ddof=1))
        (m_lo, m_hi), (s_lo, s_hi) = profile_intervals(x[:, j])
        nominal_sigma = getattr(nominal, sigma_name)
        pinned = s > 0 and m_hi - m_lo < s  # the mean, to within one launch's own scatter
        est[mean_name] = Estimate(m, m_lo, m_hi, getattr(nominal, mean_name), pinned)
        est[sigma_name] = Estimate(s, s_lo, s_hi, nominal_sigma, s > 0 and s_hi - s_lo < s)
        values[mean_name], values[sigma_name] = m, s
    return LaunchDistribution(**values), est


def calibrate(
    session_dirs: Sequence[Path],
    fit: Sequence[str] = ("launch",),
    holdout: Sequence[int] = (),
    progress: Callable[[str], None] | None = None,
) -> tuple[Calibration, Protocol, list[Session]]:
    """Estimate ``fit`` from the sessions (which must share one protocol's conditions);
    ``progress`` is told what is being done during long work (the walker fit)."""
    from rig.walker_fit import check_names

    unknown = [f for f in fit if f not in FITTABLE]
    if unknown:
        raise CalibrationError(
            f"--fit {','.join(unknown)}: not estimable yet; choose from {', '.join(FITTABLE)}"
        )
    sessions = [load_session(Path(d)) for d in session_dirs]
    protocols = [session_protocol(s) for s in sessions]
    protocol = protocols[0]
    first = [(c.index, c.label) for c in protocol.conditions]
    for s, p in zip(sessions[1:], protocols[1:], strict=True):
        if [(c.index, c.label) for c in p.conditions] != first:
            raise CalibrationError(
                f"{s.dir}: its conditions differ from {sessions[0].dir}'s; calibrate sessions "
                "of one protocol together"
            )
    names = [f for f in fit if f in WALKER_RANGES]
    why = check_names(names, varied_fields(protocol))
    if why:
        raise CalibrationError(why)
    known = {c.index for c in protocol.conditions}
    bad = [h for h in holdout if h not in known]
    if bad:
        raise CalibrationError(
            f"--holdout {bad[0]}: no such condition (the protocol has 1..{len(known)})"
        )
    cal = Calibration(
        sessions=[str(s.dir) for s in sessions],
        fit=tuple(fit),
        impact_rule=protocol.base_params().impact_rule,
        held_out=tuple(sorted(set(holdout))),
    )
    launches, strikes = read_samples(sessions, protocol, holdout, fit)
    if "launch" in fit:
        cal.launch, est = estimate_launch(launches, protocol.launch)
        cal.parameters.update(est)
        cal.n_launches = len(launches)
    if "disturbance" in fit:
        _fit_disturbance(cal, strikes, protocol)
    if names:
        _fit_walker(cal, strikes, protocol, names, progress)
    if "actuator" in fit:
        _fit_actuator(cal, sessions, protocol, holdout, progress)
    methods = {
        "launch": "launch (Gaussian launches)",
        "disturbance": "disturbance (the strike residuals' sd, less the sensor noise)",
        "walker": f"{', '.join(names)} (the rates after each heel strike through the "
        "recorded forces; the calibrated model takes the pinned ones)",
        "actuator": "actuator (bias-compensated least squares on the rebuilt commands, "
        "bootstrap over trials; the calibrated model's Monte Carlo walks with it if pinned)",
    }
    used = [f for f in ("launch", "disturbance") if f in fit] + (["walker"] if names else [])
    used += ["actuator"] if "actuator" in fit else []
    cal.method = "profile likelihood, 95 %: " + "; ".join(methods[f] for f in used)
    return cal, protocol, sessions


ACTUATOR_NOMINAL_HZ = math.inf
"""The model's actuator: no lag (the compiled model delivers the command itself)."""


def _fit_actuator(
    cal: Calibration,
    sessions: Sequence[Session],
    protocol: Protocol,
    holdout: Sequence[int],
    progress: Callable[[str], None] | None,
) -> None:
    """The actuator's bandwidth (``rig.actuator_fit``) from the trials outside ``holdout``,
    with each condition's nominal walker (what the board's firmware computes with)."""
    from rig.actuator_fit import fit_actuator

    if progress:
        progress("fitting the actuator's lag: rebuilding the board's commands")
    logs = [log for _, log in trial_logs(sessions, protocol, holdout) if log.states]
    if not logs:
        raise CalibrationError(
            "--fit actuator: no trial has state samples to fit; record trials with "
            "BOARD_STATE (a board that reports its forces)"
        )
    params = {c.index: protocol.params_for(c) for c in protocol.conditions}
    try:
        a = fit_actuator(logs, params)
    except ValueError as e:
        raise CalibrationError(f"--fit actuator: {e}") from None
    cal.parameters["actuator_bandwidth_hz"] = Estimate(
        a.bandwidth_hz, a.ci_low_hz, a.ci_high_hz, ACTUATOR_NOMINAL_HZ, a.pinned
    )
    # pinned: the calibrated model walks with it; else the data say only "above ci_low",
    # and the model keeps its ideal actuator
    cal.actuator_bandwidth_hz = a.bandwidth_hz if a.pinned else None
    limit = a.force_limit
    cal.parameters["force_limit_n"] = Estimate(
        limit.estimate_n, limit.ci_low_n, limit.ci_high_n, math.inf, limit.reached
    )


def _fit_walker(
    cal: Calibration,
    samples: list,
    protocol: Protocol,
    names: Sequence[str],
    progress: Callable[[str], None] | None,
) -> None:
    """The walker parameters ``names`` from the strikes, under the calibration's impact
    law; with ``--fit disturbance``, the disturbance is then re-estimated against the
    fitted walker (a walker that is off would otherwise show as a kick)."""
    from rig.strikes import residuals
    from rig.walker_fit import fit_walker, model_values, strike_log_likelihood

    if len(samples) < MIN_STRIKES:
        raise CalibrationError(
            f"only {len(samples)} measurable heel strikes (at least {MIN_STRIKES} are needed "
            f"to fit {', '.join(names)}); record more trials"
        )
    p = with_impact_rule(protocol, cal.impact_rule)
    walkers = {c.index: p.params_for(c) for c in p.conditions}

    def walkers_with(values: dict[str, float]) -> dict[int, Any]:
        return {c: w.replace(**values) for c, w in walkers.items()}

    ll = strike_log_likelihood(samples, walkers_with)
    base = p.base_params()
    nominal = {WALKER_RANGES[n][0]: float(getattr(base, WALKER_RANGES[n][0])) for n in names}
    fit = fit_walker(names, nominal, ll, progress)
    for name, f in fit.parameters.items():
        cal.parameters[name] = Estimate(f.estimate, f.ci_low, f.ci_high, f.nominal, f.pinned)
    cal.walker = model_values(fit, ll)
    cal.walker_log_likelihood = (fit.log_likelihood, fit.nominal_log_likelihood)
    cal.n_strikes = len(samples)
    if cal.disturbance is not None and cal.walker:
        res = residuals(samples, walkers_with(cal.walker))
        cal.residuals[cal.impact_rule] = res
        cal.disturbance, est = estimate_disturbance(res)
        cal.parameters.update(est)


def _fit_disturbance(cal: Calibration, samples: list, protocol: Protocol) -> None:
    from rig.strikes import residuals

    if len(samples) < MIN_STRIKES:
        raise CalibrationError(
            f"only {len(samples)} measurable heel strikes (at least {MIN_STRIKES} are needed "
            "to estimate the disturbance); record more trials"
        )
    res = {}
    for rule in IMPACT_RULES:
        p = with_impact_rule(protocol, rule)
        res[rule] = residuals(samples, {c.index: p.params_for(c) for c in p.conditions})
    cal.residuals = res
    cal.strike_log_likelihood = {rule: r.log_likelihood for rule, r in res.items()}
    ll = cal.strike_log_likelihood
    best = max(ll, key=ll.get)
    if ll[best] - min(ll.values()) >= TOLD_APART_LL:
        cal.impact_rule = best
    cal.disturbance, est = estimate_disturbance(res[cal.impact_rule])
    cal.parameters.update(est)
    cal.n_strikes = len(samples)


def estimate_disturbance(res) -> tuple[StepDisturbance, dict[str, Estimate]]:
    """The per-step disturbance from one impact law's strike residuals: each column's sd
    with its profile-likelihood interval, less the sensor noise's variance; its mean."""
    est: dict[str, Estimate] = {}
    values = {}
    for name, j in KICK_COORDS:
        x = res.r[:, j]
        (m_lo, m_hi), (s_lo, s_hi) = profile_intervals(x)
        floor = float(res.floor_var[j])

        def less_noise(sd: float, floor: float = floor) -> float:
            return math.sqrt(max(sd * sd - floor, 0.0))

        sd = float(x.std(ddof=1))
        k, k_lo, k_hi = less_noise(sd), less_noise(s_lo), less_noise(s_hi)
        est[f"kick_{name}"] = Estimate(k, k_lo, k_hi, 0.0, k > 0 and k_hi - k_lo < k)
        m = float(x.mean())
        est[f"strike_mean_{name.removeprefix('sigma_')}"] = Estimate(
            m, m_lo, m_hi, 0.0, m_hi - m_lo < max(sd, 1e-12)
        )
        values[name] = k
    return StepDisturbance(**values), est


#: Half the chi-square(1) 95 % point: a log-likelihood difference that tells two impact
#: laws apart (a likelihood ratio of 6.8).
TOLD_APART_LL = _LR_CUT / 2


def with_impact_rule(protocol: Protocol, rule: str) -> Protocol:
    """The protocol with every condition's walker under the impact law ``rule``."""
    return with_robot(protocol, impact_rule=rule)


def with_robot(protocol: Protocol, **values: float | str) -> Protocol:
    """The protocol with every condition's walker given ``values`` (WalkerParams fields)."""
    overrides = {**protocol.robot_overrides, **values}
    return dataclasses.replace(protocol, robot_overrides=overrides)


def observed(sessions: Sequence[Session]) -> dict[int, tuple[int, int]]:
    """Condition -> (successes, walks): the trials that ended in a success or a fall."""
    out: dict[int, list[int]] = {}
    for s in sessions:
        for row in s.trials:
            if row.outcome in ("success", "fall"):
                k = out.setdefault(row.condition, [0, 0])
                k[0] += row.outcome == "success"
                k[1] += 1
    return {c: (k, n) for c, (k, n) in out.items()}


def log_likelihood(obs: dict[int, tuple[int, int]], p: dict[int, float], use: set[int]) -> float:
    """Binomial log-likelihood of the observed successes of conditions ``use``."""
    from scipy.stats import binom

    total = 0.0
    for c, (k, n) in obs.items():
        if c in use and n:
            total += float(binom.logpmf(k, n, min(max(p[c], 1e-12), 1 - 1e-12)))
    return total if math.isfinite(total) else -math.inf
