"""The protocol schema: YAML text to a validated ``Protocol``, every problem collected.

The checking machinery is domain-free (``rig.yamlcheck``); what is checked here is the
protocol's keys and the walker's limits, read from the ranges declared with the walker's
parameters (``sim_model.params``) and the board's DBC.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import Node

from drivers.virtual.faults import FAULT_LIMITS, FaultPlan
from drivers.virtual.realism import REALISM_LIMITS, Realism
from drivers.virtual.truth import VirtualTruth
from rig.protocol.conditions import (
    ALIASES,
    CONTROLLER_FIELDS,
    PARAM_HINT,
    check_conditions,
    read_conditions,
    robot_names,
    walker_spec,
    walker_values,
)
from rig.protocol.data import (
    ALTERNATIVES,
    MAX_MODEL_TRIALS,
    MAX_NAME_CHARS,
    MAX_REPETITIONS,
    MAX_RETRIES,
    MAX_STEPS,
    MAX_TRACK_M,
    MAX_TRIALS,
    ORDERS,
    SEED_LIMIT,
    TREND_REFERENCES,
    Comparisons,
    Condition,
    Controller,
    PairComparison,
    Protocol,
    ProtocolError,
    ReportSettings,
    SuccessCriterion,
    TrendComparison,
    plural,
    walker_base_params,
)
from rig.yamlcheck import (
    BAD,
    ProblemsError,
    Reader,
    Spec,
    compose,
    read_text,
)
from sim_model.launch import NO_DISTURBANCE, SPREADS, LaunchDistribution, StepDisturbance
from sim_model.params import (
    PRESETS,
    WalkerParams,
)
from sim_model.units import unit_of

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
    "compare",
    "report",
)
REQUIRED_TOP = ("name", "robot", "conditions", "repetitions")
LAUNCH_SIGMAS = ("sigma_theta_1_rad", "sigma_dtheta_1_rad_s", "sigma_dtheta_2_rad_s")
#: A launch's mean offsets from the limit cycle, at most a hand's worth: 0.3 rad, 3 rad/s.
LAUNCH_MEANS = {"mean_theta_1_rad": 0.3, "mean_dtheta_1_rad_s": 3.0, "mean_dtheta_2_rad_s": 3.0}
#: A heel strike's rate disturbance, at most 2 rad/s (a leg's own swing rate).
DISTURBANCE_SIGMAS = {"sigma_dtheta_1_rad_s": 2.0, "sigma_dtheta_2_rad_s": 2.0}


def _launch_specs(with_spread: bool) -> dict[str, Spec]:
    specs = {"spread": Spec(kind="enum", choices=tuple(SPREADS))} if with_spread else {}
    specs.update({s: Spec(unit=unit_of(s), lo=0.0) for s in LAUNCH_SIGMAS})
    specs.update({m: Spec(unit=unit_of(m), lo=-hi, hi=hi) for m, hi in LAUNCH_MEANS.items()})
    return specs


#: FaultPlan checks these itself, with its own messages (probabilities, the switch number).
_FAULTS_SELF_CHECKED = ("drop", "delay", "corrupt", "duplicate", "stuck_switch")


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
    return build_protocol(node, loader, file, source)


def protocol_from_resolved(d: dict[str, Any]) -> Protocol:
    """Rebuild a protocol from its ``resolved()`` form (read back from session.yaml),
    through the same validator as a file."""
    d = dict(d)
    source = d.pop("source", None)
    node = yaml.representer.SafeRepresenter(sort_keys=False).represent_data(d)
    where = f"{source or 'protocol'} (resolved)"
    return build_protocol(node, yaml.SafeLoader(""), where, source)


# --------------------------------------------------------------------------------------
# Validation


def build_protocol(node: Node, loader: yaml.SafeLoader, file: str, source: str | None) -> Protocol:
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
            get("robot"), "robot", robot_names(), ("preset",), hint="preset, " + PARAM_HINT
        )
        if robot_keys is not None:
            if "preset" in robot_keys:
                preset_name = r.value(
                    robot_keys.pop("preset")[1],
                    "robot.preset",
                    Spec(kind="enum", choices=tuple(PRESETS)),
                )
            robot_overrides = walker_values(r, robot_keys, "robot", "robot")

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
    raw_conditions = read_conditions(r, get("conditions")) if "conditions" in top else None

    # --- launch ---
    launch: LaunchDistribution | None = None
    spread = "nominal"
    launch_specs = _launch_specs(with_spread=True)
    launch_keys = r.mapping(get("launch"), "launch", tuple(launch_specs)) if "launch" in top else {}
    if launch_keys is not None:
        n0 = len(r.problems)
        lv = r.section(launch_keys, launch_specs, "launch")
        if len(r.problems) == n0:
            spread = lv.pop("spread", "nominal")
            launch = dataclasses.replace(SPREADS[spread], **lv)

    # --- model ---
    model_trials: Any = 2000
    calibration: str | None = None
    disturbance = NO_DISTURBANCE
    model_keys = (
        r.mapping(get("model"), "model", ("trials", "calibration", "disturbance"))
        if "model" in top
        else {}
    )
    if model_keys and "disturbance" in model_keys:
        disturbance = _read_disturbance(r, model_keys["disturbance"][1], "model.disturbance")
    if model_keys is None:
        model_trials = BAD
    elif "trials" in model_keys:
        trials_spec = Spec(kind="int", lo=1, hi=MAX_MODEL_TRIALS)
        model_trials = r.value(model_keys["trials"][1], "model.trials", trials_spec)
    if model_keys and "calibration" in model_keys:
        cal_node = model_keys["calibration"][1]
        text = r.value(cal_node, "model.calibration", Spec(kind="str"))
        if text is not BAD:
            # relative to the protocol's own folder; kept absolute (session.yaml)
            path = Path(text)
            if not path.is_absolute() and source:
                path = Path(source).resolve().parent / path
            if not path.is_file():
                r.problem(cal_node, "model.calibration", f"{text}: no such calibration file "
                          "(write one with rig calibrate SESSION -o FILE)")  # fmt: skip
            else:
                calibration = str(path.resolve())

    # --- virtual robot and faults ---
    virtual_node, truth_node = _split_truth(get("virtual"))
    realism = _read_dataclass(r, virtual_node, "virtual", Realism)
    truth = _read_truth(r, truth_node) if truth_node is not None else VirtualTruth()
    faults = _read_dataclass(r, get("faults"), "faults", FaultPlan)

    # --- the session's size: conditions x repetitions ---
    if raw_conditions is not None and isinstance(repetitions, int):
        n = len(raw_conditions) * repetitions
        if n > MAX_TRIALS:
            r.problem(
                get("repetitions"),
                "repetitions",
                f"{plural(len(raw_conditions), 'condition')} x {repetitions} = {n} trials; "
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
            base = walker_base_params(preset_name, robot_overrides, controller, success)
        except ValueError as e:
            r.problem(get("robot"), "robot", f"cannot build the walker: {e}")
        else:
            conditions = check_conditions(r, base, raw_conditions, get("robot"))

    # --- the report's settings and comparisons (conditions named by label or number) ---
    report = _read_report(r, get("report")) if "report" in top else None
    compare = None
    if "compare" in top:
        compare = _read_compare(r, get("compare"), conditions or None)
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
        model_calibration=calibration,
        model_disturbance=disturbance,
        realism=realism,
        faults=faults,
        truth=truth,
        description=description,
        source=source,
        compare=compare,
        report=report,
    )


def _read_report(r: Reader, node: Node) -> ReportSettings | None:
    """``report: {equivalence_margin: 0.15}``."""
    specs = {"equivalence_margin": Spec(lo=0.0, lo_open=True, hi=0.5)}
    keys = r.mapping(node, "report", tuple(specs))
    if keys is None:
        return None
    n0 = len(r.problems)
    values = r.section(keys, specs, "report")
    return ReportSettings(**values) if len(r.problems) == n0 else None


def _condition_ref(r: Reader, node: Node, path: str, conditions: list[Condition] | None) -> Any:
    """A condition named by its label or its number (1-based): its label, or BAD."""
    v = r.plain(node)
    if isinstance(v, int) and not isinstance(v, bool):
        if conditions is not None and not 1 <= v <= len(conditions):
            r.problem(node, path, f"no condition {v}: the protocol has {len(conditions)}")
            return BAD
        return conditions[v - 1].label if conditions else BAD
    text = r.value(node, path, Spec(kind="str"))
    if text is BAD or conditions is None:
        return BAD
    labels = [c.label for c in conditions]
    if text not in labels:
        shown = ", ".join(repr(x) for x in labels[:4]) + (", ..." if len(labels) > 4 else "")
        r.problem(node, path, f"{text!r} is no condition's label (labels: {shown}; or a number)")
        return BAD
    return text


def _read_compare(r: Reader, node: Node, conditions: list[Condition] | None) -> Comparisons | None:
    """``compare: {pairs: [{a, b, alternative}], trends: [{vary, reference, alternative}]}``."""
    keys = r.mapping(node, "compare", ("pairs", "trends"))
    if keys is None:
        return None
    n0 = len(r.problems)
    alt_spec = Spec(kind="enum", choices=ALTERNATIVES)
    pairs, trends = [], []
    for i, item in enumerate(r.sequence(keys["pairs"][1], "compare.pairs") or ()
                             if "pairs" in keys else ()):  # fmt: skip
        path = f"compare.pairs[{i}]"
        ik = r.mapping(item, path, ("a", "b", "alternative"), ("a", "b"))
        if ik is None or "a" not in ik or "b" not in ik:
            continue
        a = _condition_ref(r, ik["a"][1], f"{path}.a", conditions)
        b = _condition_ref(r, ik["b"][1], f"{path}.b", conditions)
        alt = r.value(ik["alternative"][1], f"{path}.alternative", alt_spec) if (
            "alternative" in ik) else "two-sided"  # fmt: skip
        if BAD not in (a, b, alt):
            if a == b:
                r.problem(item, path, f"compares condition {a!r} with itself")
            else:
                pairs.append(PairComparison(a, b, alt))
    for i, item in enumerate(r.sequence(keys["trends"][1], "compare.trends") or ()
                             if "trends" in keys else ()):  # fmt: skip
        path = f"compare.trends[{i}]"
        ik = r.mapping(item, path, ("vary", "reference", "alternative"), ("vary",))
        if ik is None or "vary" not in ik:
            continue
        vary = r.value(ik["vary"][1], f"{path}.vary", Spec(kind="str"))
        alt = r.value(ik["alternative"][1], f"{path}.alternative", alt_spec) if (
            "alternative" in ik) else "two-sided"  # fmt: skip
        reference: Any = "lowest"
        if "reference" in ik:
            rv = r.plain(ik["reference"][1])
            if isinstance(rv, str):
                spec = Spec(kind="enum", choices=TREND_REFERENCES)
                reference = r.value(ik["reference"][1], f"{path}.reference", spec)
            else:
                reference = r.value(ik["reference"][1], f"{path}.reference", Spec())
        if vary is not BAD and vary not in ALIASES:
            r.problem(ik["vary"][1], f"{path}.vary", f"{vary!r} is not {PARAM_HINT}")
            vary = BAD
        if BAD in (vary, alt, reference) or conditions is None:
            continue
        levels = sorted({_level(c, vary) for c in conditions if _level(c, vary) is not None})
        if len(levels) < 2:
            what = f"one value ({levels[0]:g})" if levels else "no value"
            r.problem(ik["vary"][1], f"{path}.vary", f"{vary} takes {what} among the "
                      "conditions (with a counterweight): nothing to compare")  # fmt: skip
            continue
        if not isinstance(reference, str) and not any(
            math.isclose(reference, x, rel_tol=1e-9, abs_tol=1e-12) for x in levels
        ):
            r.problem(ik["reference"][1], f"{path}.reference", f"{reference:g} is not one of "
                      f"{vary}'s values ({', '.join(f'{x:g}' for x in levels)})")  # fmt: skip
            continue
        trends.append(TrendComparison(vary, reference, alt))
    if len(r.problems) > n0:
        return None
    return Comparisons(tuple(pairs), tuple(trends))


def _level(c: Condition, vary: str) -> float | None:
    """The condition's value of ``vary`` (an override, or m_c, l_6, theta_c); None where it
    means nothing (an arm's length or angle without a counterweight) or is not set."""
    field = ALIASES[vary]
    if field in ("l_6_m", "theta_c_rad") and c.m_c_kg == 0:
        return None
    known = {"m_c_kg": c.m_c_kg, "l_6_m": c.l_6_m, "theta_c_rad": c.theta_c_rad}
    if field in known:
        return known[field]
    for k, v in c.overrides.items():
        if ALIASES.get(k) == field and isinstance(v, int | float):
            return float(v)
    return None


def _split_truth(node: Node | None) -> tuple[Node | None, Node | None]:
    """``virtual:`` without its ``truth:`` (the Realism fields), and the truth's node."""
    if not isinstance(node, yaml.MappingNode):
        return node, None
    rest, truth = [], None
    for k, v in node.value:
        if isinstance(k, yaml.ScalarNode) and k.value == "truth":
            truth = v
        else:
            rest.append((k, v))
    return yaml.MappingNode(node.tag, rest, node.start_mark, node.end_mark), truth


def _read_truth(r: Reader, node: Node) -> VirtualTruth | None:
    """``virtual.truth``: walker parameters, ``launch:`` and ``disturbance:``."""
    path = "virtual.truth"
    keys = r.mapping(node, path, (*robot_names()[1:], "launch", "disturbance"),
                     hint="launch, disturbance, " + PARAM_HINT)  # fmt: skip
    if keys is None:
        return None
    n0 = len(r.problems)
    launch_node = keys.pop("launch", (None, None))[1]
    dist_node = keys.pop("disturbance", (None, None))[1]
    for key, (knode, _) in list(keys.items()):
        if ALIASES.get(key) in (*CONTROLLER_FIELDS, "step_timeout_s"):
            r.problem(knode, f"{path}.{key}", "not the robot's mechanics: the board runs "
                      "the protocol's controller and success criterion")  # fmt: skip
            del keys[key]
    walker = walker_values(r, keys, path, "truth") or {}
    launch = None
    if launch_node is not None:
        specs = _launch_specs(with_spread=False)
        lkeys = r.mapping(launch_node, f"{path}.launch", tuple(specs))
        if lkeys is not None:
            launch = LaunchDistribution(**r.section(lkeys, specs, f"{path}.launch"))
    disturbance = NO_DISTURBANCE
    if dist_node is not None:
        disturbance = _read_disturbance(r, dist_node, f"{path}.disturbance")
    if len(r.problems) > n0:
        return None
    return VirtualTruth(walker=tuple(walker.items()), launch=launch, disturbance=disturbance)


def _read_disturbance(r: Reader, node: Node, path: str) -> StepDisturbance:
    """A ``disturbance:`` mapping (``model:``'s, or a virtual truth's)."""
    specs = {k: Spec(unit=unit_of(k), lo=0.0, hi=hi) for k, hi in DISTURBANCE_SIGMAS.items()}
    keys = r.mapping(node, path, tuple(specs))
    if keys is None:
        return NO_DISTURBANCE
    return StepDisturbance(**r.section(keys, specs, path))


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


__all__ = ["build_protocol", "load_protocol", "parse_protocol", "protocol_from_resolved"]
