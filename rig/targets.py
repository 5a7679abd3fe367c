"""``rig calibrate --targets FILE|paper``: one launch and disturbance model, shared by the
conditions a publication compares, fitted to the outcomes it reports.

A targets file (``targets/paper.yaml`` is the paper's section IV and Table II) names:

- ``readings``: pairs of presets (``sim_model.params.READINGS``), each a (Model 1,
  Model 2) reading of the walker, fitted separately;
- ``claims``: outcome claims, "model M walked more than K steps with probability P"
  (``paper``), with ``trials`` (how many launches the claim stands for: its weight in the
  binomial likelihood) and ``met_if`` (``at_most: x``, ``at_least: x`` or ``between: [a,
  b]``: the tolerance within which the model meets it);
- ``gait_claims``: ratios of Model 2's steady gait to Model 1's (``speed_m_s``,
  ``restored_energy_j``, ``step_period_s``, ``step_length_m``, ``specific_resistance``:
  ``sim_model.gait.GaitDescriptors``), which the launch does not change:
  they tell the readings apart;
- ``value_claims`` (``rig report``'s claims table only): one model's steady gait in
  absolute terms (Tables II and III): ``model`` 1 or 2, ``A_m`` (the controller's amplitude
  the value is for; omitted: any), ``quantity`` (``QUANTITIES``), ``paper``, ``met_if``
  (also ``within_percent: 10``, relative to ``paper``);
- ``trend_claims`` (the report only): the sign of a quantity's change with a parameter
  (Fig. 13): ``quantity``, ``vary`` (``l_6`` or ``m_c``), ``sign`` (+1 or -1), optionally
  ``theta_c_rad`` (only conditions at that angle);
- ``trend_sign_claims`` (``rig calibrate`` only, on the model): the sign of a quantity's
  change along the model's gait branch as l_6 grows (Figs. 5-8, the paper's simulations):
  ``quantity``, ``vary`` (``l_6``), ``theta_c_rad``, ``m_c_kg`` (kg, or ``model2``: each
  reading's Model 2 mass), ``sign``, ``figure``; ``trend_sweep`` says how the branch is
  followed and its sign read (``TrendSweep``). Like the gait ratios, they tell the readings
  apart whatever the launch;
- ``search``: the grid of shared launch and disturbance models: the nominal spread's
  sigmas times ``launch_scale``, a bias ``launch_bias_dtheta_1_rad_s`` on the stance
  leg's rate, and ``kick_sigma_rad_s`` on both legs' rates at every heel strike.

Every grid point's claims are predicted by the Monte Carlo (the same launches, seeded
by point, for both models); the best fit is the point of largest likelihood. The result
says which claims it meets, how many grid points meet all of them, and, where none
does, the numbers of the closest. Each reading's gait ratios and trend signs (the model's
alone: no launch changes them) are counted first in saying which reading the claims favour.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rig.errors import EXIT_USAGE, RigError
from sim_model.launch import SPREADS, LaunchDistribution, StepDisturbance
from sim_model.params import PRESETS, READINGS

#: ``--targets NAME`` without a path: the files shipped in the repository's targets/.
TARGETS_DIR = Path(__file__).resolve().parents[1] / "targets"
#: Grid points times launches that one run may ask for (about an hour on 2 cores).
MAX_LAUNCHES = 2_000_000
RATIOS = ("speed_m_s", "restored_energy_j", "step_period_s", "step_length_m", "specific_resistance")
#: What a value or trend claim may be about (``sim_model.gait.GaitDescriptors``' names).
QUANTITIES = RATIOS
#: What a trend claim may vary (the counterweight's mass or arm length).
TREND_VARIES = {"l_6": "l_6_m", "m_c": "m_c_kg"}


class TargetsError(RigError):
    def __init__(self, message: str) -> None:
        super().__init__(message, EXIT_USAGE)


@dataclass(frozen=True)
class Tolerance:
    low: float = -math.inf
    high: float = math.inf

    def met(self, x: float) -> bool:
        return bool(self.low <= x <= self.high)

    def text(self) -> str:
        if math.isinf(self.low):
            return f"<= {self.high:g}"
        if math.isinf(self.high):
            return f">= {self.low:g}"
        return f"{self.low:g}..{self.high:g}"


@dataclass(frozen=True)
class Claim:
    id: str
    what: str
    model: int
    """1 or 2: which of a reading's pair."""
    more_than_steps: int
    paper: float
    trials: int
    met_if: Tolerance


@dataclass(frozen=True)
class GaitClaim:
    id: str
    what: str
    ratio: str
    paper: float
    met_if: Tolerance


@dataclass(frozen=True)
class ValueClaim:
    """One model's steady-gait quantity as the paper gives it (Tables II and III)."""

    id: str
    what: str
    model: int
    quantity: str
    paper: float
    met_if: Tolerance
    A_m: float | None = None
    """The controller amplitude the value is for (None: whatever the session's)."""


@dataclass(frozen=True)
class TrendClaim:
    """The sign of a quantity's change as a counterweight parameter grows (Fig. 13)."""

    id: str
    what: str
    quantity: str
    vary: str
    """``l_6`` or ``m_c`` (``TREND_VARIES``)."""
    sign: int
    """+1: rises, -1: falls."""
    theta_c_rad: float | None = None
    """Only conditions at this arm angle (None: every angle)."""


@dataclass(frozen=True)
class SweepTrendClaim:
    """The sign of a quantity's change as the arm l_6 grows along the model's gait branch
    (Figs. 5-8): a claim about the paper's simulations, so checked on the model per reading
    (``trend_claims`` are the sessions')."""

    id: str
    what: str
    figure: str
    quantity: str
    vary: str
    """``l_6`` (the sweeps of Figs. 5-8 vary the arm)."""
    theta_c_rad: float
    sign: int
    """+1: rises, -1: falls."""
    m_c_kg: float | None = None
    """The counterweight's mass along the branch (None: the reading's Model 2's)."""


@dataclass(frozen=True)
class TrendSweep:
    """How the model's branch is followed (``sim_model.sweep.sweep_branch``) and its sign
    read: the least-squares slope over the points that walk; a change over the walked range
    below ``flat_within_percent`` of the largest value is flat (sign 0)."""

    l_6_from_m: float = 0.0
    l_6_to_m: float = 0.22
    l_6_points: int = 12
    step_m: float = 0.01
    """The largest l_6 change per Newton solve of the continuation."""
    flat_within_percent: float = 0.1

    @property
    def l_6_values_m(self) -> tuple[float, ...]:
        xs = np.linspace(self.l_6_from_m, self.l_6_to_m, self.l_6_points)
        return tuple(round(float(x), 6) for x in xs)


@dataclass(frozen=True)
class Targets:
    name: str
    readings: tuple[str, ...]
    claims: tuple[Claim, ...]
    gait_claims: tuple[GaitClaim, ...]
    launch_scale: tuple[float, ...]
    launch_bias_dtheta_1_rad_s: tuple[float, ...]
    kick_sigma_rad_s: tuple[float, ...]
    value_claims: tuple[ValueClaim, ...] = ()
    trend_claims: tuple[TrendClaim, ...] = ()
    source: str = ""
    trend_sign_claims: tuple[SweepTrendClaim, ...] = ()
    trend_sweep: TrendSweep = TrendSweep()

    @property
    def grid(self) -> list[tuple[float, float, float]]:
        return list(
            itertools.product(
                self.launch_scale, self.launch_bias_dtheta_1_rad_s, self.kick_sigma_rad_s
            )
        )

    @property
    def min_steps(self) -> int:
        """The Monte Carlo's cap: one more than the largest claim's step count."""
        return max(c.more_than_steps for c in self.claims) + 1


def _tolerance(d: Any, where: str, paper: float | None = None) -> Tolerance:
    """``met_if``; ``within_percent`` (relative to ``paper``) only where a paper value is."""
    if not isinstance(d, dict) or len(d) != 1:
        raise TargetsError(f"{where}.met_if: one of at_most, at_least, between")
    ((kind, v),) = d.items()
    try:
        if kind == "within_percent" and paper is not None and float(v) >= 0:
            half = abs(paper) * float(v) / 100
            return Tolerance(paper - half, paper + half)
        if kind == "at_most":
            return Tolerance(high=float(v))
        if kind == "at_least":
            return Tolerance(low=float(v))
        if kind == "between":
            lo, hi = (float(x) for x in v)
            if lo <= hi:
                return Tolerance(lo, hi)
    except (TypeError, ValueError):
        pass
    raise TargetsError(f"{where}.met_if: {kind}: {v!r} is not a tolerance (at_most: 0.05, "
                       "at_least: 0.2 or between: [0.15, 0.35])")  # fmt: skip


def _floats(d: dict, key: str, lo: float, hi: float) -> tuple[float, ...]:
    v = d.get(key)
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise TargetsError(f"search.{key}: a list of numbers") from None
    if not out or any(not lo <= x <= hi for x in out):
        raise TargetsError(f"search.{key}: 1 or more values in {lo:g}..{hi:g}")
    return out


def load_targets(name_or_path: str, for_fit: bool = True) -> Targets:
    """A targets file by path, or by name in the repository's targets/ (``paper``).
    ``for_fit`` False (``rig report``'s claims): readings, outcome claims and the search may
    be left out, since the report fits nothing."""
    path = Path(name_or_path)
    if not path.exists() and (TARGETS_DIR / f"{name_or_path}.yaml").exists():
        path = TARGETS_DIR / f"{name_or_path}.yaml"
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        shipped = ", ".join(sorted(p.stem for p in TARGETS_DIR.glob("*.yaml")))
        raise TargetsError(f"--targets {name_or_path}: cannot read it ({e.__class__.__name__}); "
                           f"give a file or one of: {shipped}") from None  # fmt: skip
    if not isinstance(doc, dict):
        raise TargetsError(f"{path}: not a targets file (a mapping with claims and search)")
    readings = tuple(doc.get("readings") or ())
    bad = [r for r in readings if r not in READINGS]
    if (for_fit and not readings) or bad:
        raise TargetsError(f"{path}: readings: choose from {', '.join(READINGS)}")
    claims = []
    for i, c in enumerate(doc.get("claims") or ()):
        where = f"{path}: claims[{i}]"
        try:
            claim = Claim(str(c["id"]), str(c.get("what", "")), int(c["model"]),
                          int(c["more_than_steps"]), float(c["paper"]), int(c["trials"]),
                          _tolerance(c.get("met_if"), where))  # fmt: skip
        except (KeyError, TypeError, ValueError) as e:
            raise TargetsError(f"{where}: needs id, model, more_than_steps, paper, trials, "
                               f"met_if ({e.__class__.__name__}: {e})") from None  # fmt: skip
        if claim.model not in (1, 2) or not 0 <= claim.more_than_steps <= 50:
            raise TargetsError(f"{where}: model 1 or 2, more_than_steps 0..50")
        if not 0 <= claim.paper <= 1 or not 1 <= claim.trials <= 10_000:
            raise TargetsError(f"{where}: paper a probability, trials 1..10000")
        claims.append(claim)
    if not claims and for_fit:
        raise TargetsError(f"{path}: no claims: at least one outcome claim is needed")
    gait = []
    for i, c in enumerate(doc.get("gait_claims") or ()):
        where = f"{path}: gait_claims[{i}]"
        try:
            g = GaitClaim(str(c["id"]), str(c.get("what", "")), str(c["ratio"]),
                          float(c["paper"]), _tolerance(c.get("met_if"), where))  # fmt: skip
        except (KeyError, TypeError, ValueError) as e:
            raise TargetsError(f"{where}: needs id, ratio, paper, met_if ({e})") from None
        if g.ratio not in RATIOS:
            raise TargetsError(f"{where}: ratio: one of {', '.join(RATIOS)}")
        gait.append(g)
    values = tuple(_value_claim(c, f"{path}: value_claims[{i}]")
                   for i, c in enumerate(doc.get("value_claims") or ()))  # fmt: skip
    trends = tuple(_trend_claim(c, f"{path}: trend_claims[{i}]")
                   for i, c in enumerate(doc.get("trend_claims") or ()))  # fmt: skip
    signs = tuple(_sweep_trend_claim(c, f"{path}: trend_sign_claims[{i}]")
                  for i, c in enumerate(doc.get("trend_sign_claims") or ()))  # fmt: skip
    ids = [c.id for c in (*claims, *gait, *values, *trends, *signs)]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise TargetsError(f"{path}: claim ids must be unique: {', '.join(dup)}")
    s = doc.get("search")
    if not isinstance(s, dict) and (for_fit or s is not None):
        raise TargetsError(f"{path}: search: launch_scale, launch_bias_dtheta_1_rad_s, "
                           "kick_sigma_rad_s")  # fmt: skip
    grid = (
        (_floats(s, "launch_scale", 0.0, 10.0),
         _floats(s, "launch_bias_dtheta_1_rad_s", -3.0, 3.0),
         _floats(s, "kick_sigma_rad_s", 0.0, 2.0))
        if isinstance(s, dict) else ((), (), ())
    )  # fmt: skip
    return Targets(
        name=str(doc.get("name", path.stem)),
        readings=readings,
        claims=tuple(claims),
        gait_claims=tuple(gait),
        launch_scale=grid[0],
        launch_bias_dtheta_1_rad_s=grid[1],
        kick_sigma_rad_s=grid[2],
        value_claims=values,
        trend_claims=trends,
        source=str(doc.get("source", "")),
        trend_sign_claims=signs,
        trend_sweep=_trend_sweep(doc.get("trend_sweep"), f"{path}: trend_sweep"),
    )


def _value_claim(c: Any, where: str) -> ValueClaim:
    try:
        paper = float(c["paper"])
        a = c.get("A_m")
        v = ValueClaim(str(c["id"]), str(c.get("what", "")), int(c["model"]), str(c["quantity"]),
                       paper, _tolerance(c.get("met_if"), where, paper),
                       None if a is None else float(a))  # fmt: skip
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise TargetsError(f"{where}: needs id, model, quantity, paper, met_if "
                           f"({e.__class__.__name__}: {e})") from None  # fmt: skip
    if v.model not in (1, 2) or v.quantity not in QUANTITIES:
        raise TargetsError(f"{where}: model 1 or 2, quantity one of {', '.join(QUANTITIES)}")
    return v


def _trend_claim(c: Any, where: str) -> TrendClaim:
    try:
        theta = c.get("theta_c_rad")
        t = TrendClaim(str(c["id"]), str(c.get("what", "")), str(c["quantity"]), str(c["vary"]),
                       int(c["sign"]), None if theta is None else float(theta))  # fmt: skip
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise TargetsError(f"{where}: needs id, quantity, vary, sign "
                           f"({e.__class__.__name__}: {e})") from None  # fmt: skip
    if t.quantity not in QUANTITIES or t.vary not in TREND_VARIES or t.sign not in (1, -1):
        raise TargetsError(f"{where}: quantity one of {', '.join(QUANTITIES)}, vary one of "
                           f"{', '.join(TREND_VARIES)}, sign +1 or -1")  # fmt: skip
    return t


def _sweep_trend_claim(c: Any, where: str) -> SweepTrendClaim:
    try:
        m = c.get("m_c_kg", "model2")
        t = SweepTrendClaim(str(c["id"]), str(c.get("what", "")), str(c.get("figure", "")),
                            str(c["quantity"]), str(c["vary"]), float(c["theta_c_rad"]),
                            int(c["sign"]), None if m == "model2" else float(m))  # fmt: skip
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise TargetsError(f"{where}: needs id, quantity, vary, theta_c_rad, sign, m_c_kg "
                           f"(kg or model2) ({e.__class__.__name__}: {e})") from None  # fmt: skip
    if t.quantity not in QUANTITIES or t.vary != "l_6" or t.sign not in (1, -1):
        raise TargetsError(f"{where}: quantity one of {', '.join(QUANTITIES)}, vary l_6, "
                           "sign +1 or -1")  # fmt: skip
    if t.m_c_kg is not None and not 0 < t.m_c_kg <= 5 or not -math.pi <= t.theta_c_rad <= math.pi:
        raise TargetsError(f"{where}: m_c_kg in 0..5 kg (or model2), theta_c_rad in -pi..pi")
    return t


def _trend_sweep(d: Any, where: str) -> TrendSweep:
    if d is None:
        return TrendSweep()
    fields = {f.name: f.type for f in dataclasses.fields(TrendSweep)}
    if not isinstance(d, dict) or set(d) - set(fields):
        raise TargetsError(f"{where}: a mapping of {', '.join(fields)}")
    try:
        s = TrendSweep(**{k: int(v) if k == "l_6_points" else float(v) for k, v in d.items()})
    except (TypeError, ValueError) as e:
        raise TargetsError(f"{where}: numbers ({e})") from None
    if not (0 <= s.l_6_from_m < s.l_6_to_m <= 1 and 3 <= s.l_6_points <= 100
            and 0 < s.step_m <= 0.1 and s.flat_within_percent >= 0):  # fmt: skip
        raise TargetsError(f"{where}: 0 <= l_6_from_m < l_6_to_m <= 1 m, l_6_points 3..100, "
                           "step_m in 0..0.1 m, flat_within_percent >= 0")  # fmt: skip
    return s


def shared_model(
    scale: float, bias: float, kick: float
) -> tuple[LaunchDistribution, StepDisturbance]:
    """One grid point's launch and disturbance."""
    n = SPREADS["nominal"]
    launch = LaunchDistribution(
        n.sigma_theta_1_rad * scale, n.sigma_dtheta_1_rad_s * scale,
        n.sigma_dtheta_2_rad_s * scale, mean_dtheta_1_rad_s=bias,
    )  # fmt: skip
    return launch, StepDisturbance(kick, kick)


def check_size(targets: Targets, n_trials: int) -> None:
    """Refuse (one line) a fit over MAX_LAUNCHES, before anything runs."""
    total = len(targets.grid) * len(targets.readings) * 2 * n_trials
    if total > MAX_LAUNCHES:
        raise TargetsError(f"{len(targets.grid)} grid points x {len(targets.readings)} readings "
                           f"x 2 models x {n_trials} launches = {total:,}: over "
                           f"{MAX_LAUNCHES:,}; use fewer --trials or a smaller search")  # fmt: skip


def _separation(claims: Sequence[Claim], rows) -> dict[str, Any] | None:
    """Where the grid puts Model 2's claim furthest above Model 1's: the most the two
    models can be told apart by one shared launch and disturbance (None unless there is
    one claim per model)."""
    ones = [i for i, c in enumerate(claims) if c.model == 1]
    twos = [i for i, c in enumerate(claims) if c.model == 2]
    if len(ones) != 1 or len(twos) != 1:
        return None
    i, j = ones[0], twos[0]
    point, ps, _ = max(rows, key=lambda row: row[1][j] - row[1][i])
    need = claims[j].paper - claims[i].paper
    return {"model2_minus_model1": ps[j] - ps[i], "paper": need, "model1": ps[i],
            "model2": ps[j], "launch_scale": point[0], "launch_bias_dtheta_1_rad_s": point[1],
            "kick_sigma_rad_s": point[2]}  # fmt: skip


@dataclass(frozen=True)
class BranchTrend:
    """What one gait branch shows of one quantity against l_6."""

    slope_per_m: float
    """The least-squares slope over the walking points (the quantity's unit per m of l_6)."""
    change_percent: float
    """slope x the walked l_6 range, in percent of the largest |value|."""
    sign: int
    """+1, -1, or 0: flat within the tolerance, or fewer than 2 walking points."""
    l_6_walked_m: tuple[float, float]
    """The first and last l_6 that walk (nan: none)."""
    lost: str = ""
    """Why the branch ended before the sweep's last l_6 ('' if it did not)."""


def branch_trend(points, quantity: str, flat_within_percent: float) -> BranchTrend:
    """The sign of ``quantity``'s change along a branch (``sim_model.sweep.SweepPoint`` in
    l_6 order): the points up to where the branch is lost count, the rest cannot."""
    walking = list(itertools.takewhile(lambda p: p.walks, points))
    lost = next((p.failure or "lost" for p in points if not p.walks), "")
    if len(walking) < 2:
        return BranchTrend(math.nan, math.nan, 0, (math.nan, math.nan), lost)
    xs = np.array([p.l_6_m for p in walking])
    ys = np.array([getattr(p, quantity) for p in walking])
    slope = float(np.polyfit(xs, ys, 1)[0])
    change = 100 * slope * float(xs[-1] - xs[0]) / max(1e-12, float(np.abs(ys).max()))
    sign = 0 if abs(change) <= flat_within_percent else int(np.sign(slope))
    return BranchTrend(slope, change, sign, (float(xs[0]), float(xs[-1])), lost)


#: Bumped when a cached branch's layout changes.
SWEEP_CACHE_FORMAT = 1


def _branch_key(job: tuple) -> str:
    """sha256 of everything a branch depends on, the model's source included."""
    import hashlib
    import json

    from sim_model.executor import model_fingerprint

    base, m_c, theta, l6s, step = job
    doc = {"format": SWEEP_CACHE_FORMAT, "params": dataclasses.asdict(base), "m_c_kg": m_c,
           "theta_c_rad": theta, "l_6_m": list(l6s), "step_m": step,
           "model_source": model_fingerprint()}  # fmt: skip
    text = json.dumps(doc, sort_keys=True, default=float, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _cached_branch(path: Path, key: str) -> list | None:
    import json

    from sim_model.sweep import SweepPoint

    try:
        doc = json.loads(path.read_text())
        if doc["key"] != key:
            return None
        return [SweepPoint(**p) for p in doc["points"]]
    except (OSError, ValueError, TypeError, KeyError):
        return None


def _store_branch(path: Path, key: str, points: list) -> None:
    import json
    import warnings

    from rig.atomic import atomic_write_text

    doc = {"key": key, "points": [dataclasses.asdict(p) for p in points]}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(doc, allow_nan=True))
    except OSError as e:
        warnings.warn(f"could not cache the sweep in {path}: {e}", stacklevel=3)


def sweep_cache_dir() -> Path:
    """Beside the predictions: ``rig.predict.default_cache_dir()``/sweeps."""
    from rig.predict import default_cache_dir

    return default_cache_dir() / "sweeps"


def evaluate_trend_signs(
    targets: Targets,
    executor,
    progress: Callable[[int, int], None] | None = None,
    cache_dir: Path | None = None,
) -> dict[str, list[dict[str, Any]]]:
    """Each reading's ``trend_sign_claims`` on the model: one gait branch per (reading,
    theta_c, m_c), cached on disk (a branch is about a minute of Newton solves), the rest
    run as one batch on ``executor``; ``progress(done, total)`` in branches."""
    from sim_model.sweep import _branch_job

    sw = targets.trend_sweep
    jobs: dict[str, tuple] = {}
    where: dict[tuple[str, str], str] = {}
    for r in targets.readings:
        m2 = PRESETS[READINGS[r][1]]
        for c in targets.trend_sign_claims:
            m_c = m2.m_c_kg if c.m_c_kg is None else c.m_c_kg
            job = (m2, float(m_c), c.theta_c_rad, sw.l_6_values_m, sw.step_m)
            key = _branch_key(job)
            jobs[key] = job
            where[(r, c.id)] = key
    root = Path(cache_dir) if cache_dir is not None else sweep_cache_dir()
    branches = {k: _cached_branch(root / f"{k}.json", k) for k in jobs}
    todo = [k for k, b in branches.items() if b is None]
    done = len(jobs) - len(todo)
    if progress and jobs:
        progress(done, len(jobs))
    tick = (lambda d, t: progress(done + d, len(jobs))) if progress else None
    computed = executor.map(_branch_job, [jobs[k] for k in todo], progress=tick) if todo else []
    for k, b in zip(todo, computed, strict=True):
        branches[k] = b
        _store_branch(root / f"{k}.json", k, b)
    out: dict[str, list[dict[str, Any]]] = {}
    for r in targets.readings:
        rows = []
        for c in targets.trend_sign_claims:
            t = branch_trend(branches[where[(r, c.id)]], c.quantity, sw.flat_within_percent)
            ends = f", walks only to {t.l_6_walked_m[1]:g} m" if t.lost else ""
            rows.append({
                "id": c.id, "what": c.what, "figure": c.figure, "quantity": c.quantity,
                "theta_c_rad": c.theta_c_rad, "m_c_kg": jobs[where[(r, c.id)]][1],
                "paper": c.sign, "model": t.slope_per_m, "model_sign": t.sign,
                "change_percent": t.change_percent, "l_6_walked_m": list(t.l_6_walked_m),
                "branch_lost": t.lost,
                "tolerance": f"slope {'>' if c.sign > 0 else '<'} 0{ends}",
                "met": t.sign == c.sign,
            })  # fmt: skip
        out[r] = rows
    return out


def _log_likelihood(claims: Sequence[Claim], p: Sequence[float]) -> float:
    from scipy.stats import binom

    total = 0.0
    for c, x in zip(claims, p, strict=True):
        total += float(
            binom.logpmf(round(c.paper * c.trials), c.trials, min(max(x, 1e-6), 1 - 1e-6))
        )
    return total


def fit_targets(
    targets: Targets,
    n_trials: int,
    seed: int,
    executor,
    progress: Callable[[int, int], None] | None = None,
    trend_progress: Callable[[int, int], None] | None = None,
    sweep_cache: Path | None = None,
) -> dict[str, Any]:
    """Every reading's best shared launch and disturbance, and what it meets (a dict, as
    ``--json`` prints it). ``trend_progress``: the trend sweeps' (``evaluate_trend_signs``),
    in branches, run first (they are cached)."""
    from sim_model.montecarlo import SurvivalJob, condition_gait, survival_many

    check_size(targets, n_trials)
    trends = evaluate_trend_signs(targets, executor, trend_progress, sweep_cache)
    grid = targets.grid
    params = {name: PRESETS[name] for r in targets.readings for name in READINGS[r]}
    names = list(params)
    gaits = dict(zip(names, executor.map(condition_gait, [params[n] for n in names]), strict=True))
    jobs, where = [], []
    for r in targets.readings:
        for g, (scale, bias, kick) in enumerate(grid):
            launch, dist = shared_model(scale, bias, kick)
            for m, name in enumerate(READINGS[r], start=1):
                # the same launches for both models: one operator, seeded by the point
                job = SurvivalJob(params[name], targets.min_steps, n_trials, launch, seed + g,
                                  gaits[name].centre, disturbance=dist)  # fmt: skip
                jobs.append(job)
                where.append((r, g, m))
    results = survival_many(jobs, executor, progress=progress)
    steps: dict[tuple[str, int, int], np.ndarray] = {}
    for (r, g, m), res in zip(where, results, strict=True):
        steps[(r, g, m)] = np.asarray(res.steps_reached)
    out: dict[str, Any] = {"targets": targets.name, "n_trials": n_trials, "seed": seed,
                           "grid_points": len(grid), "readings": {}}  # fmt: skip
    for r in targets.readings:
        rows = []
        for g, point in enumerate(grid):
            ps = [
                float(np.mean(steps[(r, g, c.model)] > c.more_than_steps)) for c in targets.claims
            ]
            rows.append((point, ps, _log_likelihood(targets.claims, ps)))
        best_point, best_p, best_ll = max(rows, key=lambda row: row[2])
        sep = _separation(targets.claims, rows)
        meeting = [
            row for row in rows
            if all(c.met_if.met(x) for c, x in zip(targets.claims, row[1], strict=True))
        ]  # fmt: skip
        m1, m2 = (gaits[n] for n in READINGS[r])
        gait_rows = []
        for gc in targets.gait_claims:
            ratio = (
                getattr(m2.gait, gc.ratio) / getattr(m1.gait, gc.ratio)
                if m1.walks and m2.walks
                else math.nan
            )
            gait_rows.append({"id": gc.id, "what": gc.what, "paper": gc.paper, "model": ratio,
                              "tolerance": gc.met_if.text(),
                              "met": gc.met_if.met(ratio)})  # fmt: skip
        scale, bias, kick = best_point
        out["readings"][r] = {
            "presets": list(READINGS[r]),
            "best": {
                "launch_scale": scale,
                "launch_bias_dtheta_1_rad_s": bias,
                "kick_sigma_rad_s": kick,
                "log_likelihood": best_ll,
                "launch": dataclasses.asdict(shared_model(*best_point)[0]),
            },  # fmt: skip
            "claims": [
                {
                    "id": c.id,
                    "what": c.what,
                    "paper": c.paper,
                    "model": x,
                    "tolerance": c.met_if.text(),
                    "met": c.met_if.met(x),
                }
                for c, x in zip(targets.claims, best_p, strict=True)
            ],  # fmt: skip
            "gait_claims": gait_rows,
            "trend_claims": trends[r],
            "gait_claims_met": sum(g["met"] for g in gait_rows),
            "trend_claims_met": sum(t["met"] for t in trends[r]),
            "points_meeting_every_claim": len(meeting),
            "max_separation": sep,
            "stable": [bool(m1.stable), bool(m2.stable)],
        }
    lls = {r: v["best"]["log_likelihood"] for r, v in out["readings"].items()}
    # the gait's claims (ratios and trend signs) first: no launch changes them
    met = {r: v["gait_claims_met"] + v["trend_claims_met"] for r, v in out["readings"].items()}
    out["favoured_reading"] = max(lls, key=lambda r: (met[r], lls[r]))
    return out
