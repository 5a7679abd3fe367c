"""Trial protocols: the YAML schema, its validation, and the resolved form.

A protocol file says which robot, controller and success criterion a session
uses, which counterweight conditions it compares, how often and in what order.
``load_protocol`` reads one and checks everything before anything runs: types,
units, the robot's mechanical limits (the paper's Table IV), that every
condition gives a buildable ``WalkerParams``. It collects *all* problems, each
one line ``file:line: key.path[i]: message``, so the operator fixes a file in
one go. ``Protocol.resolved()`` is the same protocol with every default filled
in, as plain data for ``session.yaml``; ``Protocol.from_resolved`` rebuilds it
exactly (``rig run --resume``). The resolved form is itself a valid protocol
(conditions written as a ``list``), so both paths share one validator.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import Node

from drivers.virtual.faults import FAULT_LIMITS, FaultPlan
from drivers.virtual.realism import REALISM_LIMITS, Realism
from rig.yamlcheck import (
    BAD,
    Problem,
    ProblemsError,
    Reader,
    Spec,
    compose,
    fmt,
    read_text,
)
from sim_model.launch import SPREADS, LaunchDistribution
from sim_model.params import (
    FIELDS,
    PRESETS,
    STEP_TIMEOUT_MAX_S,
    SYMBOLS,
    WalkerParams,
    preset,
    range_of,
)
from sim_model.units import unit_of

__all__ = [
    "Condition",
    "Controller",
    "Problem",
    "Protocol",
    "ProtocolError",
    "SuccessCriterion",
    "load_protocol",
    "parse_protocol",
]

ORDERS = ("sequential", "randomized-blocks")


class ProtocolError(ProblemsError):
    """A protocol that cannot be run; ``problems`` lists every reason, one line each."""


# Caps: every protocol that validates finishes, in bounded time, memory and disk. Each
# is in protocols/README.md (Limits, "Caps"), with its reason.

#: Trials in a session (conditions x repetitions): at ~10 s each, 10,000 are a day of walks.
MAX_TRIALS = 10_000
#: Conditions of a grid (the product of its axes' lengths, checked before it is
#: expanded) or of a list: a session compares conditions, it does not search a space.
MAX_CONDITIONS = 1000
#: Repetitions of each condition (20 give a success rate within about +-0.2).
MAX_REPETITIONS = 1000
#: ``success.max_steps``, and its default: a walk ends after at most this many steps.
MAX_STEPS = 1000
#: ``success.step_timeout_s``: STEP_TIMEOUT_MIN_S..STEP_TIMEOUT_MAX_S (sim_model.params,
#: with the parameter): this walker steps every 0.4-0.7 s (T_set 0.55 s), so a shorter
#: timeout fails every walk; a longer one waits on a stalled walker for nothing.
#: The longest a walk can last: each heel strike within step_timeout_s of the last (or
#: of the launch), at most max_steps of them; derived, not set (``max_walk_s``).
MAX_WALK_S = MAX_STEPS * STEP_TIMEOUT_MAX_S
#: ``success.track_length_m``: a laboratory's floor (the paper's track is a few metres).
MAX_TRACK_M = 100.0
#: ``model.trials``: Monte Carlo launches per condition (2000 give +-0.01 on a rate).
MAX_MODEL_TRIALS = 1_000_000
#: ``retry_aborted``: a trial that aborts ten times in a row needs the operator, not more.
MAX_RETRIES = 10
#: ``seed`` is below this: session.yaml, trials.csv and ``--seed`` hold a signed 64-bit int.
SEED_LIMIT = 2**63
#: ``name`` and condition labels: the session directory is named after the name.
MAX_NAME_CHARS = 100
#: The file's size, its YAML's nesting and node count, and the problems shown: the
#: checker's own caps (rig.yamlcheck: MAX_FILE_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES,
#: MAX_PROBLEMS).


@functools.cache
def setpoint_max_m() -> float:
    """The HOST_CMD length setpoints' range, read from walker_board.dbc (L1_D: 0..0.5 m):
    the longest leg the board can be told to hold. Loaded only when a protocol sets
    l_2max (the DBC's loader is most of what validation would otherwise import)."""
    from drivers.codec import HostCmd, default_codec

    return float(default_codec().signal_for(HostCmd, "l1_d_m").maximum)


def walker_spec(field_name: str) -> Spec:
    """The Spec of a WalkerParams field, from the range declared with it."""
    rng = range_of(field_name)
    if rng.choices:
        return Spec(kind="enum", choices=rng.choices)
    if FIELDS[field_name].type == "str":
        return Spec(kind="str")
    hi = rng.hi
    if field_name == "l_2max_m":
        hi = setpoint_max_m()
    return Spec(
        unit=unit_of(field_name),
        lo=rng.lo,
        hi=hi,
        lo_open=rng.lo_open,
        allow_inf=rng.allow_inf,
    )


def _canonical(field_name: str) -> str:
    """The shortest paper symbol for a field (``l_6`` for ``l_6_m``), else the field name."""
    names = [s for s, f in SYMBOLS.items() if f == field_name]
    return min(names, key=len) if names else field_name


#: WalkerParams field -> the key protocols store it under (paper symbol where there is one).
CANONICAL: dict[str, str] = {f: _canonical(f) for f in FIELDS}
_ALIASES: dict[str, str] = {**{f: f for f in FIELDS}, **SYMBOLS}
#: Where parameters that are not the robot's belong instead.
_CONTROLLER_FIELDS = ("A_m", "T_set_s", "K_P_1_s2", "K_D_1_s")
_MISPLACED = {
    **{f: "set it under controller:" for f in _CONTROLLER_FIELDS},
    "step_timeout_s": "set it under success:",
}

RATE_SPEC = Spec(unit="Hz", lo=100.0, hi=1000.0)
"""HOST_CMD rate: at most the board's 1 kHz loop; at least 100 Hz, well inside its 20 ms
watchdog."""

TOP_KEYS = (
    "name",
    "description",
    "robot",
    "controller",
    "success",
    "conditions",
    "repetitions",
    "order",
    "seed",
    "retry_aborted",
    "launch",
    "model",
    "virtual",
    "faults",
)
REQUIRED_TOP = ("name", "robot", "conditions", "repetitions")
LAUNCH_SIGMAS = ("sigma_theta_1_rad", "sigma_dtheta_1_rad_s", "sigma_dtheta_2_rad_s")
#: FaultPlan checks these itself, with its own messages (probabilities, the switch number).
_FAULTS_SELF_CHECKED = ("drop", "delay", "corrupt", "duplicate", "stuck_switch")


# --------------------------------------------------------------------------------------
# The protocol, as plain data


@dataclass(frozen=True)
class Controller:
    """The host controller's settings (eqs. 13-20) and its command rate."""

    A_m: float = 0.08
    T_set_s: float = 0.55
    rate_hz: float = 1000.0
    """HOST_CMD stream rate."""
    K_P_1_s2: float = 3600.0
    K_D_1_s: float = 120.0


@dataclass(frozen=True)
class SuccessCriterion:
    """When a trial counts as a walk: min_steps heel strikes before falling."""

    min_steps: int = 8
    track_length_m: float = 4.0
    """The walk ends (success if min_steps reached) at the end of the track."""
    step_timeout_s: float = 1.5
    """No heel strike for this long: the walker stalled or fell."""
    max_steps: int | None = MAX_STEPS
    """End the walk after this many steps (bounds a session's time). A protocol always has
    one (null there means the default); None, from Python only, is no limit."""

    @property
    def max_walk_s(self) -> float:
        """The longest a walk can last: max_steps heel strikes, each within step_timeout_s
        of the last (else the walk ends at step_timeout). At most MAX_WALK_S."""
        return math.inf if self.max_steps is None else self.max_steps * self.step_timeout_s


@dataclass(frozen=True)
class Condition:
    """One setting of the robot that the session compares with the others."""

    index: int
    """1-based, in the protocol's order (grid: first key slowest)."""
    label: str
    overrides: dict[str, float | str] = field(hash=False)
    """Paper symbol (or field name where there is none) -> value, as the protocol wrote it."""
    m_c_kg: float
    l_6_m: float
    theta_c_rad: float
    """The counterweight setting this condition gives (from the protocol's params)."""

    @property
    def counterweight_key(self) -> tuple[float, ...]:
        """What the operator fits: without a mass, the arm's length and angle do not matter."""
        return (0.0,) if self.m_c_kg == 0 else (self.m_c_kg, self.l_6_m, self.theta_c_rad)


@dataclass(frozen=True)
class Protocol:
    """A validated protocol; build it with ``load_protocol`` or ``Protocol.from_resolved``."""

    name: str
    preset: str
    """``model1`` or ``model2``."""
    robot_overrides: dict[str, float | str] = field(hash=False)
    """Paper symbol -> value, applied to the preset for every condition."""
    controller: Controller
    success: SuccessCriterion
    conditions: tuple[Condition, ...]
    repetitions: int
    order: str
    """``sequential`` or ``randomized-blocks``."""
    seed: int
    retry_aborted: int
    """How many times an aborted trial (rig fault, operator) is run again."""
    launch: LaunchDistribution
    launch_spread: str
    """The named spread ``launch`` started from (sigmas may override it)."""
    model_trials: int
    """Monte Carlo size of the model's prediction, per condition."""
    realism: Realism
    faults: FaultPlan
    description: str = ""
    source: str | None = None
    """The file it was loaded from."""

    @property
    def n_trials(self) -> int:
        return len(self.conditions) * self.repetitions

    def base_params(self) -> WalkerParams:
        """Preset, robot overrides, controller and step timeout: every condition's start."""
        return _base_params(self.preset, self.robot_overrides, self.controller, self.success)

    def params_for(self, condition: Condition) -> WalkerParams:
        """The walker of one condition: the base params, then the condition's overrides."""
        return self.base_params().replace(**condition.overrides)

    def summary(self) -> str:
        """``4 conditions x 3 repetitions = 12 trials (randomized-blocks, seed 7)``."""
        n, r = len(self.conditions), self.repetitions
        return (
            f"{_plural(n, 'condition')} x {_plural(r, 'repetition')} = "
            f"{_plural(self.n_trials, 'trial')} ({self.order}, seed {self.seed})"
        )

    def warnings(self) -> list[str]:
        """Legal but likely unintended settings, one line each (printed, not errors)."""
        out = []
        s = self.success
        longest = MAX_STEP_M * s.min_steps
        if s.track_length_m < longest and (s.max_steps is None or s.max_steps >= s.min_steps):
            out.append(
                f"success.track_length_m: {s.track_length_m:g} m may end a walk before "
                f"min_steps {s.min_steps} (steps reach {MAX_STEP_M} m, so {longest:.1f} m can "
                "be needed); such trials abort as track_too_short and are repeated"
            )
        return out

    def resolved(self) -> dict[str, Any]:
        """Every default filled in, as plain YAML-able data (session.yaml)."""
        s, c = self.success, self.controller
        return {
            "name": self.name,
            "description": self.description,
            "robot": {"preset": self.preset, **self.robot_overrides},
            "controller": {
                "A": c.A_m,
                "T_set": c.T_set_s,
                "rate_hz": c.rate_hz,
                "K_P": c.K_P_1_s2,
                "K_D": c.K_D_1_s,
            },
            "success": {
                "min_steps": s.min_steps,
                "track_length_m": s.track_length_m,
                "step_timeout_s": s.step_timeout_s,
                "max_steps": s.max_steps,
            },
            "conditions": {"list": [{"label": k.label, **k.overrides} for k in self.conditions]},
            "repetitions": self.repetitions,
            "order": self.order,
            "seed": self.seed,
            "retry_aborted": self.retry_aborted,
            "launch": {"spread": self.launch_spread, **dataclasses.asdict(self.launch)},
            "model": {"trials": self.model_trials},
            "virtual": dataclasses.asdict(self.realism),
            "faults": dataclasses.asdict(self.faults),
            "source": self.source,
        }

    @classmethod
    def from_resolved(cls, d: dict[str, Any]) -> Protocol:
        """Rebuild a protocol from ``resolved()`` (read back from session.yaml)."""
        d = dict(d)
        source = d.pop("source", None)
        node = yaml.representer.SafeRepresenter(sort_keys=False).represent_data(d)
        where = f"{source or 'protocol'} (resolved)"
        return _build(node, yaml.SafeLoader(""), where, source)


#: About the longest step of this walker (launch transients included), for the warning
#: that a track is too short for min_steps.
MAX_STEP_M = 0.55


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


# --------------------------------------------------------------------------------------
# Loading


def load_protocol(path: str | Path) -> Protocol:
    """Read and validate a protocol file; ProtocolError lists every problem."""
    file = str(path)
    try:
        text = read_text(path, file)
    except ProblemsError as e:
        raise ProtocolError(e.problems) from None
    return parse_protocol(text, file, source=file)


def parse_protocol(text: str, file: str = "<string>", source: str | None = None) -> Protocol:
    """Validate protocol text; ``file`` is what the problem lines name."""
    try:
        node, loader = compose(text, file)
    except ProblemsError as e:
        raise ProtocolError(e.problems) from None
    return _build(node, loader, file, source)


# --------------------------------------------------------------------------------------
# Validation


def _walker_values(
    r: Reader, keys: dict[str, tuple[Node, Node]], path: str, where: str
) -> dict[str, Any] | None:
    """Walker parameters by symbol or field name -> {canonical symbol: value}.

    None if any is bad (so combined checks are not run on half a condition).
    """
    out: dict[str, Any] = {}
    seen: dict[str, str] = {}
    ok = True
    for key, (knode, vnode) in keys.items():
        kpath = f"{path}.{key}"
        fname = _ALIASES.get(key)
        if fname is None:
            ok = False
            continue  # reported by mapping()
        if fname in _MISPLACED and (where == "robot" or fname == "step_timeout_s"):
            r.problem(knode, kpath, f"not a {where} parameter: {_MISPLACED[fname]}")
            ok = False
            continue
        if fname in seen:
            r.problem(knode, kpath, f"same parameter as {seen[fname]} ({fname})")
            ok = False
            continue
        seen[fname] = key
        v = r.value(vnode, kpath, walker_spec(fname))
        if v is BAD:
            ok = False
        else:
            out[CANONICAL[fname]] = v
    return out if ok else None


_PARAM_HINT = "a paper symbol (m_c, l_6, theta_c, m_l, R, A, T_set, ...) or a WalkerParams field"


def _robot_names() -> tuple[str, ...]:
    return ("preset", *_ALIASES)


def _condition_names() -> tuple[str, ...]:
    return tuple(_ALIASES)


def _default_label(m_c: float, l_6: float, theta_c: float, overrides: dict[str, Any]) -> str:
    """``m_c=0.05 l_6=0.17 theta_c=1.18``, then any other parameter the condition sets."""
    parts = [f"m_c={fmt(m_c)}", f"l_6={fmt(l_6)}", f"theta_c={fmt(theta_c)}"]
    parts += [f"{k}={fmt(v)}" for k, v in overrides.items() if k not in ("m_c", "l_6", "theta_c")]
    return " ".join(parts)


def _combined_checks(p: WalkerParams) -> list[str]:
    """Limits that involve two parameters."""
    out = []
    if p.A_m > p.stroke_m:
        out.append(f"A {fmt(p.A_m)} m is more than the stroke {fmt(p.stroke_m)} m")
    if p.l_2min_m <= 0:
        out.append(f"stroke {fmt(p.stroke_m)} m is not less than l_2max {fmt(p.l_2max_m)} m")
    return out


def _build(node: Node, loader: yaml.SafeLoader, file: str, source: str | None) -> Protocol:
    r = Reader(file, loader)
    top = r.mapping(node, "", TOP_KEYS, REQUIRED_TOP, what=" of protocol keys")
    if top is None:
        raise ProtocolError(r.problems)

    def get(key: str) -> Node | None:
        return top[key][1] if key in top else None

    # --- scalars ---
    name_spec = Spec(kind="str", max_len=MAX_NAME_CHARS)
    name = r.value(get("name"), "name", name_spec) if "name" in top else BAD
    description = ""
    if "description" in top:
        description = r.value(get("description"), "description", Spec(kind="text"))
    repetitions = (
        r.value(get("repetitions"), "repetitions", Spec(kind="int", lo=1, hi=MAX_REPETITIONS))
        if "repetitions" in top
        else BAD
    )
    order = "sequential"
    if "order" in top:
        order = r.value(get("order"), "order", Spec(kind="enum", choices=ORDERS))
    seed_spec = Spec(kind="int", lo=0, hi=SEED_LIMIT - 1)
    seed = r.value(get("seed"), "seed", seed_spec) if "seed" in top else 0
    retry = 2
    if "retry_aborted" in top:
        retry_spec = Spec(kind="int", lo=0, hi=MAX_RETRIES)
        retry = r.value(get("retry_aborted"), "retry_aborted", retry_spec)

    # --- robot ---
    preset_name: Any = BAD
    robot_overrides: dict[str, Any] | None = None
    if "robot" in top:
        robot_keys = r.mapping(
            get("robot"), "robot", _robot_names(), ("preset",), hint="preset, " + _PARAM_HINT
        )
        if robot_keys is not None:
            if "preset" in robot_keys:
                preset_name = r.value(
                    robot_keys.pop("preset")[1],
                    "robot.preset",
                    Spec(kind="enum", choices=tuple(PRESETS)),
                )
            robot_overrides = _walker_values(r, robot_keys, "robot", "robot")

    # --- controller ---
    controller: Controller | None = None
    ctl_specs = {
        "A": walker_spec("A_m"),
        "T_set": walker_spec("T_set_s"),
        "rate_hz": RATE_SPEC,
        "K_P": walker_spec("K_P_1_s2"),
        "K_D": walker_spec("K_D_1_s"),
    }
    controller_keys = (
        r.mapping(get("controller"), "controller", tuple(ctl_specs)) if "controller" in top else {}
    )
    if controller_keys is not None:
        n0 = len(r.problems)
        cv = r.section(controller_keys, ctl_specs, "controller")
        if len(r.problems) == n0:
            gains = PRESETS[preset_name] if preset_name in PRESETS else WalkerParams()
            controller = Controller(
                A_m=cv.get("A", 0.08),
                T_set_s=cv.get("T_set", 0.55),
                rate_hz=cv.get("rate_hz", 1000.0),
                K_P_1_s2=cv.get("K_P", gains.K_P_1_s2),
                K_D_1_s=cv.get("K_D", gains.K_D_1_s),
            )

    # --- success ---
    success: SuccessCriterion | None = None
    suc_specs = {
        "min_steps": Spec(kind="int", lo=1, hi=MAX_STEPS),
        "track_length_m": Spec(unit="m", lo=0.0, lo_open=True, hi=MAX_TRACK_M),
        "step_timeout_s": walker_spec("step_timeout_s"),
        "max_steps": Spec(kind="int", lo=1, hi=MAX_STEPS, nullable=True),
    }
    success_keys = (
        r.mapping(get("success"), "success", tuple(suc_specs)) if "success" in top else {}
    )
    if success_keys is not None:
        n0 = len(r.problems)
        sv = r.section(success_keys, suc_specs, "success")
        if sv.get("max_steps", MAX_STEPS) is None:  # null: the default (older session.yaml)
            sv["max_steps"] = MAX_STEPS
        if len(r.problems) == n0:
            success = SuccessCriterion(**{**dataclasses.asdict(SuccessCriterion()), **sv})
            if success.max_steps is not None and success.max_steps < success.min_steps:
                r.problem(
                    success_keys["max_steps"][1],
                    "success.max_steps",
                    f"{success.max_steps} is below min_steps {success.min_steps}",
                )
                success = None

    # --- conditions: (node, path, overrides, label) ---
    raw_conditions = _read_conditions(r, get("conditions")) if "conditions" in top else None

    # --- launch ---
    launch: LaunchDistribution | None = None
    spread = "nominal"
    launch_specs = {
        "spread": Spec(kind="enum", choices=tuple(SPREADS)),
        **{s: Spec(unit=unit_of(s), lo=0.0) for s in LAUNCH_SIGMAS},
    }
    launch_keys = r.mapping(get("launch"), "launch", tuple(launch_specs)) if "launch" in top else {}
    if launch_keys is not None:
        n0 = len(r.problems)
        lv = r.section(launch_keys, launch_specs, "launch")
        if len(r.problems) == n0:
            spread = lv.pop("spread", "nominal")
            launch = dataclasses.replace(SPREADS[spread], **lv)

    # --- model ---
    model_trials: Any = 2000
    model_keys = r.mapping(get("model"), "model", ("trials",)) if "model" in top else {}
    if model_keys is None:
        model_trials = BAD
    elif "trials" in model_keys:
        trials_spec = Spec(kind="int", lo=1, hi=MAX_MODEL_TRIALS)
        model_trials = r.value(model_keys["trials"][1], "model.trials", trials_spec)

    # --- virtual robot and faults ---
    realism = _read_dataclass(r, get("virtual"), "virtual", Realism)
    faults = _read_dataclass(r, get("faults"), "faults", FaultPlan)

    # --- the session's size: conditions x repetitions ---
    if raw_conditions is not None and isinstance(repetitions, int):
        n = len(raw_conditions) * repetitions
        if n > MAX_TRIALS:
            r.problem(
                get("repetitions"),
                "repetitions",
                f"{_plural(len(raw_conditions), 'condition')} x {repetitions} = {n} trials; "
                f"at most {MAX_TRIALS} in a session",
            )
            raw_conditions = None

    # --- combined: every condition must give a buildable walker within limits ---
    conditions: list[Condition] = []
    if (
        None not in (raw_conditions, robot_overrides, controller, success)
        and preset_name in PRESETS
    ):
        try:
            base = _base_params(preset_name, robot_overrides, controller, success)
        except ValueError as e:
            r.problem(get("robot"), "robot", f"cannot build the walker: {e}")
        else:
            conditions = _check_conditions(r, base, raw_conditions, get("robot"))
    if r.problems:
        raise ProtocolError(r.problems)
    return Protocol(
        name=name,
        preset=preset_name,
        robot_overrides=robot_overrides,
        controller=controller,
        success=success,
        conditions=tuple(conditions),
        repetitions=repetitions,
        order=order,
        seed=seed,
        retry_aborted=retry,
        launch=launch,
        launch_spread=spread,
        model_trials=model_trials,
        realism=realism,
        faults=faults,
        description=description,
        source=source,
    )


def _base_params(
    preset_name: str,
    robot_overrides: dict[str, Any],
    controller: Controller,
    success: SuccessCriterion,
) -> WalkerParams:
    """Preset, then robot overrides, then the controller, then the step timeout."""
    c = controller
    return preset(preset_name).replace(
        **robot_overrides,
        A_m=c.A_m,
        T_set_s=c.T_set_s,
        K_P_1_s2=c.K_P_1_s2,
        K_D_1_s=c.K_D_1_s,
        step_timeout_s=success.step_timeout_s,
    )


def _check_conditions(
    r: Reader,
    base: WalkerParams,
    raw: list[tuple[Node, str, dict[str, Any], str | None]],
    robot_node: Node | None,
) -> list[Condition]:
    """Build every condition's walker; limits between parameters, duplicates, labels."""
    base_msgs = _combined_checks(base)
    for msg in base_msgs:
        r.problem(robot_node, "robot", msg)
    seen_params: dict[WalkerParams, int] = {}
    seen_labels: dict[str, int] = {}
    out = []
    for i, (node, path, overrides, label) in enumerate(raw, start=1):
        try:
            p = base.replace(**overrides)
        except (ValueError, TypeError) as e:
            r.problem(node, path, f"condition {i}: cannot build the walker: {e}")
            continue
        for msg in _combined_checks(p):
            if msg not in base_msgs:
                r.problem(node, path, f"condition {i}: {msg}")
        label = label or _default_label(p.m_c_kg, p.l_6_m, p.theta_c_rad, overrides)
        if p in seen_params:
            r.problem(node, path, f"condition {i} is the same as condition {seen_params[p]}")
        elif label in seen_labels:
            r.problem(
                node,
                path,
                f"condition {i}: label {label!r} is condition {seen_labels[label]}'s too",
            )
        seen_params.setdefault(p, i)
        seen_labels.setdefault(label, i)
        out.append(Condition(i, label, overrides, p.m_c_kg, p.l_6_m, p.theta_c_rad))
    return out


def _read_conditions(
    r: Reader, node: Node
) -> list[tuple[Node, str, dict[str, Any], str | None]] | None:
    """Conditions in order, as (node, path, {symbol: value}, label or None); None if bad."""
    condition_keys = r.mapping(node, "conditions", ("grid", "list"))
    if condition_keys is None:
        return None
    if ("grid" in condition_keys) == ("list" in condition_keys):
        r.problem(
            node,
            "conditions",
            "give either grid: or list:, not both"
            if condition_keys
            else "give grid: {param: [values...]} or list: [{param: value, ...}, ...]",
        )
        return None
    names = _condition_names()
    out = []
    if "grid" in condition_keys:
        gnode = condition_keys["grid"][1]
        grid_keys = r.mapping(gnode, "conditions.grid", names, hint=_PARAM_HINT)
        if grid_keys is None:
            return None
        if not grid_keys:
            r.problem(gnode, "conditions.grid", "needs at least one parameter")
            return None
        # the axes' shapes first: a grid too large is refused before a value is read
        shapes: list[tuple[str, str, list[Node]]] = []  # (path, field, value nodes)
        seen: dict[str, str] = {}
        ok = True
        for key, (knode, vnode) in grid_keys.items():
            path = f"conditions.grid.{key}"
            fname = _ALIASES[key]
            if fname == "step_timeout_s":
                r.problem(knode, path, f"not a condition parameter: {_MISPLACED[fname]}")
                ok = False
                continue
            if fname in seen:
                r.problem(knode, path, f"same parameter as {seen[fname]} ({fname})")
                ok = False
                continue
            seen[fname] = key
            items = r.sequence(vnode, path, " of values")
            if items is None:
                ok = False
                continue
            if not items:
                r.problem(vnode, path, "needs at least one value")
                ok = False
                continue
            shapes.append((path, fname, items))
        if not ok:
            return None
        lengths = [len(items) for _, _, items in shapes]
        size = math.prod(lengths)
        if size > MAX_CONDITIONS:
            r.problem(
                gnode,
                "conditions.grid",
                f"{' x '.join(map(str, lengths))} = {size} conditions; at most {MAX_CONDITIONS}",
            )
            return None
        axes: list[list[dict[str, Any]]] = []
        for path, fname, items in shapes:
            axis: list[dict[str, Any]] = []
            for j, item in enumerate(items):
                v = r.value(item, f"{path}[{j}]", walker_spec(fname))
                if v is BAD:
                    ok = False
                elif {CANONICAL[fname]: v} in axis:
                    r.problem(item, f"{path}[{j}]", f"duplicate value {fmt(v)}")
                    ok = False
                else:
                    axis.append({CANONICAL[fname]: v})
            axes.append(axis)
        if not ok:
            return None
        return [(gnode, "conditions.grid", o, None) for o in _expand_grid(axes)]
    lnode = condition_keys["list"][1]
    items = r.sequence(lnode, "conditions.list", " of conditions")
    if items is None:
        return None
    if not items:
        r.problem(lnode, "conditions.list", "needs at least one condition")
        return None
    if len(items) > MAX_CONDITIONS:
        r.problem(lnode, "conditions.list", f"{len(items)} conditions; at most {MAX_CONDITIONS}")
        return None
    ok = True
    for j, item in enumerate(items):
        path = f"conditions.list[{j}]"
        item_keys = r.mapping(item, path, (*names, "label"), hint="label, " + _PARAM_HINT)
        if item_keys is None:
            ok = False
            continue
        label = None
        if "label" in item_keys:
            label_spec = Spec(kind="str", max_len=MAX_NAME_CHARS)
            label = r.value(item_keys.pop("label")[1], f"{path}.label", label_spec)
            ok = ok and label is not BAD
        overrides = _walker_values(r, item_keys, path, "condition")
        if overrides is None or label is BAD:
            ok = False
            continue
        out.append((item, path, overrides, label))
    return out if ok else None


def _expand_grid(axes: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """The full factorial, first axis slowest: each condition's {symbol: value}. Called
    only once the product of the axes' lengths is known to be at most MAX_CONDITIONS."""
    out = []
    for combo in itertools.product(*axes):
        overrides: dict[str, Any] = {}
        for part in combo:
            overrides.update(part)
        out.append(overrides)
    return out


def _read_dataclass(r: Reader, node: Node | None, path: str, cls: type) -> Any:
    """A Realism or FaultPlan: its defaults with the mapping's fields replaced.

    Types and ranges (the class's own ``REALISM_LIMITS``, ``FAULT_LIMITS``) are checked
    here, with the line; what the class checks beyond (``__post_init__``: probabilities,
    the switch number) becomes a Problem on the key that fails it, in the class's words.
    """
    if node is None:
        return cls()
    fields = {f.name: f for f in dataclasses.fields(cls)}
    keys = r.mapping(node, path, tuple(fields))
    if keys is None:
        return None
    base = cls()
    limits = REALISM_LIMITS if cls is Realism else FAULT_LIMITS
    values: dict[str, Any] = {}
    for key, (_, vnode) in keys.items():
        lim = limits[key]
        kind = "int" if lim.integer else "float"
        if cls is FaultPlan and key in _FAULTS_SELF_CHECKED:
            spec = Spec(kind=kind)
        else:
            open_ended = math.isinf(lim.hi)
            spec = Spec(
                kind=kind,
                unit=lim.unit,
                lo=lim.lo,
                hi=None if open_ended else lim.hi,
                lo_open=lim.lo_open,
                allow_inf=lim.inf_is_none or open_ended,
            )
        v = r.value(vnode, f"{path}.{key}", spec)
        if v is not BAD:
            values[key] = v
    complete = len(values) == len(keys)
    try:
        made = dataclasses.replace(base, **values)
        return made if complete else None
    except ValueError as e:
        for key, v in values.items():  # name the key that fails on its own
            try:
                dataclasses.replace(base, **{key: v})
            except ValueError as one:
                r.problem(keys[key][1], f"{path}.{key}", str(one))
                return None
        r.problem(node, path, str(e))
        return None
