"""The walker in a protocol: its parameters by paper symbol or field name, checked
against the ranges declared with them, and the conditions a protocol builds from them (a
list, or a grid expanded only once it is known to be within the caps).
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import Any

from yaml.nodes import Node

from rig.protocol.data import (
    MAX_CONDITIONS,
    MAX_NAME_CHARS,
    Condition,
)
from rig.yamlcheck import (
    BAD,
    Reader,
    Spec,
    fmt,
)
from sim_model.params import (
    FIELDS,
    SYMBOLS,
    WalkerParams,
    range_of,
)
from sim_model.units import unit_of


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
ALIASES: dict[str, str] = {**{f: f for f in FIELDS}, **SYMBOLS}
#: Where parameters that are not the robot's belong instead.
CONTROLLER_FIELDS = ("A_m", "T_set_s", "K_P_1_s2", "K_D_1_s")
_MISPLACED = {
    **{f: "set it under controller:" for f in CONTROLLER_FIELDS},
    "step_timeout_s": "set it under success:",
}


def walker_values(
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
        fname = ALIASES.get(key)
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


PARAM_HINT = "a paper symbol (m_c, l_6, theta_c, m_l, R, A, T_set, ...) or a WalkerParams field"


def robot_names() -> tuple[str, ...]:
    return ("preset", *ALIASES)


def condition_names() -> tuple[str, ...]:
    return tuple(ALIASES)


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


def check_conditions(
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


def read_conditions(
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
    names = condition_names()
    out = []
    if "grid" in condition_keys:
        gnode = condition_keys["grid"][1]
        grid_keys = r.mapping(gnode, "conditions.grid", names, hint=PARAM_HINT)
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
            fname = ALIASES[key]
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
        return [(gnode, "conditions.grid", o, None) for o in expand_grid(axes)]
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
        item_keys = r.mapping(item, path, (*names, "label"), hint="label, " + PARAM_HINT)
        if item_keys is None:
            ok = False
            continue
        label = None
        if "label" in item_keys:
            label_spec = Spec(kind="str", max_len=MAX_NAME_CHARS)
            label = r.value(item_keys.pop("label")[1], f"{path}.label", label_spec)
            ok = ok and label is not BAD
        overrides = walker_values(r, item_keys, path, "condition")
        if overrides is None or label is BAD:
            ok = False
            continue
        out.append((item, path, overrides, label))
    return out if ok else None


def expand_grid(axes: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """The full factorial, first axis slowest: each condition's {symbol: value}. Called
    only once the product of the axes' lengths is known to be at most MAX_CONDITIONS."""
    out = []
    for combo in itertools.product(*axes):
        overrides: dict[str, Any] = {}
        for part in combo:
            overrides.update(part)
        out.append(overrides)
    return out


__all__ = [
    "ALIASES",
    "CANONICAL",
    "PARAM_HINT",
    "check_conditions",
    "condition_names",
    "expand_grid",
    "read_conditions",
    "robot_names",
    "setpoint_max_m",
    "walker_spec",
    "walker_values",
]
