"""The trial file's format: record types <-> MCAP channels, JSON payloads, metadata.

One MCAP file per trial, JSON messages (``message_encoding="json"``) on fixed channels,
each with a JSON schema (``schema encoding="jsonschema"``) generated from the record
dataclasses in ``rig.records``, so Foxglove-style tools and Rerun read them without
this package. JSON has no NaN: non-finite floats are written as ``null`` and read back
as NaN. ``encode``/``decode`` are the two directions; the writer and the reader beside
this module use nothing else of the format.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import json
import math
import types
import typing
from typing import Any, Literal, get_args, get_origin, get_type_hints

from rig.errors import EXIT_USAGE, RigError
from rig.records import (
    CanFrame,
    CommandSample,
    HeelStrike,
    StateSample,
    Step,
    TrialEvent,
    TrialInfo,
    TrialResult,
)
from sim_model.units import unit_of


class TrialFileError(RigError):
    """A trial file that is missing or unreadable (one line: which, and what to check)."""

    exit_status = EXIT_USAGE


MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
FORMAT_VERSION = "1"
"""Bumped when channels or payloads change incompatibly (stored in the "software" metadata)."""

#: Topic -> record type, in registration order.
CHANNELS: dict[str, type] = {
    "/can/frames": CanFrame,
    "/walker/state": StateSample,
    "/walker/command": CommandSample,
    "/walker/heel_strike": HeelStrike,
    "/trial/step": Step,
    "/trial/event": TrialEvent,
}

#: MCAP metadata record names.
META_TRIAL = "trial"
META_SOFTWARE = "software"
META_RESULT = "result"
META_PARAMS = "walker"
"""The trial's walker parameters (``WalkerParams``' fields), when the writer had them."""

_COMMON_DOCS = {
    "t_host_s": "Session clock: s since the session started, increasing across its trials.",
    "t_trial_s": "Trial clock: 0 when the trial is armed.",
}


def _field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings (the string after a field) of a dataclass, read from its source."""
    try:
        tree = ast.parse(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    docs: dict[str, str] = {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    for a, b in zip(body, body[1:], strict=False):
        if (
            isinstance(a, ast.AnnAssign)
            and isinstance(a.target, ast.Name)
            and isinstance(b, ast.Expr)
            and isinstance(b.value, ast.Constant)
            and isinstance(b.value.value, str)
        ):
            docs[a.target.id] = " ".join(b.value.value.split())
    return docs


def _type_schema(tp: Any) -> dict[str, Any]:
    origin = get_origin(tp)
    if origin is Literal:
        values = list(get_args(tp))
        if all(isinstance(v, str) for v in values):
            return {"type": "string", "enum": values}
        return {"enum": values}
    if origin in (typing.Union, types.UnionType):
        options = [_type_schema(a) for a in get_args(tp)]
        return {"anyOf": options}
    if tp is type(None):
        return {"type": "null"}
    if tp is bool:
        return {"type": "boolean"}
    if tp is int:
        return {"type": "integer"}
    if tp is float:
        return {"type": ["number", "null"]}  # null: a non-finite value
    if tp is str:
        return {"type": "string"}
    if tp is bytes:
        return {"type": "string", "contentEncoding": "base16"}
    if tp is dict or origin is dict:
        return {"type": "object"}
    if tp is list or origin is list:
        return {"type": "array"}
    return {}


@functools.cache
def schema_bytes(cls: type) -> bytes:
    return json.dumps(json_schema(cls)).encode()


def json_schema(cls: type) -> dict[str, Any]:
    """A JSON schema (draft 2020-12) for one record dataclass, units in the descriptions."""
    hints = get_type_hints(cls)
    docs = _field_docs(cls)
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        prop = _type_schema(hints[f.name])
        text = docs.get(f.name) or _COMMON_DOCS.get(f.name) or f.name.replace("_", " ")
        unit = unit_of(f.name)
        if hints[f.name] is bytes:
            text += " Hex encoded."
        prop["description"] = f"{text} Unit: {unit}." if unit else text
        if unit:
            prop["unit"] = unit  # not a JSON-schema keyword; validators ignore it
        props[f.name] = prop
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": f"walker_rig.{cls.__name__}",
        "description": " ".join((cls.__doc__ or "").split()),
        "type": "object",
        "properties": props,
        "required": [f.name for f in dataclasses.fields(cls)],
    }


# --- metadata: records <-> str dicts -------------------------------------------------------


def info_metadata(info: TrialInfo) -> dict[str, str]:
    """TrialInfo as MCAP metadata: every field a string, ``overrides`` as JSON."""
    d = {f.name: str(getattr(info, f.name)) for f in dataclasses.fields(info)}
    d["overrides"] = json.dumps(info.overrides, sort_keys=True)
    return d


def params_metadata(params: Any) -> dict[str, str]:
    """A ``WalkerParams`` as MCAP metadata: every field, floats as repr."""
    return {f.name: repr(getattr(params, f.name)) if isinstance(getattr(params, f.name), float)
            else str(getattr(params, f.name)) for f in dataclasses.fields(params)}  # fmt: skip


def params_from_metadata(data: dict[str, str]) -> Any:
    """The inverse of ``params_metadata``: a ``WalkerParams`` (unknown fields left out)."""
    from sim_model.params import FIELDS, WalkerParams

    kwargs: dict[str, Any] = {}
    for name, text in data.items():
        f = FIELDS.get(name)
        if f is not None:
            kwargs[name] = text if f.type == "str" else float(text)
    return WalkerParams(**kwargs)


def result_metadata(result: TrialResult) -> dict[str, str]:
    """TrialResult as MCAP metadata; floats as repr so they read back exactly."""
    return {f.name: str(getattr(result, f.name)) for f in dataclasses.fields(result)}


def _from_strings(cls: type, data: dict[str, str]) -> Any:
    hints = get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue  # a field added later: its default
        text, tp = data[f.name], hints[f.name]
        if tp is int:
            kwargs[f.name] = int(text)
        elif tp is float:
            kwargs[f.name] = float(text)
        elif tp is dict or get_origin(tp) is dict:
            kwargs[f.name] = json.loads(text)
        else:
            kwargs[f.name] = text
    return cls(**kwargs)


def info_from_metadata(data: dict[str, str]) -> TrialInfo:
    """The inverse of ``info_metadata``."""
    return _from_strings(TrialInfo, data)


def result_from_metadata(data: dict[str, str]) -> TrialResult:
    """The inverse of ``result_metadata``."""
    return _from_strings(TrialResult, data)


# --- payloads: records <-> JSON bytes ----------------------------------------------------

_encode = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def encode(d: dict[str, Any]) -> bytes:
    """Compact JSON; the rare non-finite float becomes null (JSON has no NaN)."""
    try:
        return _encode(d).encode()
    except ValueError:
        clean = {
            k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in d.items()
        }
        return _encode(clean).encode()


_FLOAT_FIELDS: dict[type, frozenset[str]] = {
    cls: frozenset(n for n, t in get_type_hints(cls).items() if t is float)
    for cls in CHANNELS.values()
}
_FIELD_NAMES: dict[type, frozenset[str]] = {
    cls: frozenset(f.name for f in dataclasses.fields(cls)) for cls in CHANNELS.values()
}


_json_decode = json.JSONDecoder().decode


def decode(cls: type, data: bytes) -> Any:
    """One JSON message payload back into its record (the inverse of the recorder)."""
    d = _json_decode(data.decode())
    if None in d.values():  # non-finite floats were written as null
        d = {k: math.nan if v is None and k in _FLOAT_FIELDS[cls] else v for k, v in d.items()}
    if cls is CanFrame:
        d["data"] = bytes.fromhex(d["data"])
    try:
        return cls(**d)
    except TypeError:  # a field from a newer writer: keep the known ones
        return cls(**{k: v for k, v in d.items() if k in _FIELD_NAMES[cls]})
