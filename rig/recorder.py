"""One MCAP file per trial: JSON messages on fixed channels, the trial as metadata.

The file is the trial's primary record, so it is written to survive a crash: chunks are
small (~64 KiB) and never hold more than ~1 s of log time, each closed chunk is flushed
to the OS at once, and ``finish`` (also run by ``__exit__`` on an exception) always
writes the summary and footer. A killed process loses at most the open chunk; the
session reader (``rig.session.read_trial``) recovers the rest.

A write that fails (a full disk, an I/O error) never raises into the control loop: the
recorder keeps the first error in ``error``, drops what comes after, and the runner
ends the trial (``host_error``). Before each chunk it checks the disk keeps
``RESERVE_BYTES`` free, so that the footer and the session's row still fit when the
disk fills up.

Messages are JSON (``message_encoding="json"``) with a JSON schema per record type
(``schema encoding="jsonschema"``) generated from the dataclasses in ``rig.records``, so
Foxglove-style tools and Rerun can read them without this package. ``log_time`` and
``publish_time`` are the record's ``t_host_s`` in integer nanoseconds. JSON has no NaN:
non-finite floats are written as ``null`` and read back as NaN.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import functools
import inspect
import json
import math
import os
import shutil
import threading
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

import mcap
from mcap.writer import CompressionType, Writer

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

if not hasattr(Writer, "flush"):  # pragma: no cover
    raise ImportError("rig.recorder needs mcap>=1.6 (Writer.flush); pip install -U mcap")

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

CHUNK_SIZE = 64 * 1024
"""Bytes per chunk: ~65 ms at 5000 messages/s of 200 B, so a crash loses little."""
CHUNK_SPAN_NS = 1_000_000_000
"""A chunk is closed once it spans more than this much log time (slow channels)."""
COMPRESSION = CompressionType.LZ4
"""lz4 comes with mcap, Rerun reads it, and it costs ~0.1 ms per 64 KiB chunk."""

RESERVE_BYTES = 512 * 1024
"""Free space kept on the disk for the file's footer and the session index: below it the
recorder stops (``error`` says so) rather than fill the disk."""

_MESSAGE_OVERHEAD = 31
"""Bytes of an MCAP Message record besides its payload (opcode, length, header fields)."""

# --- JSON schemas from the dataclasses ----------------------------------------------------

#: Field-name suffix -> unit, longest first.
_UNITS: tuple[tuple[str, str], ...] = (
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_rad", "rad"),
    ("_kg", "kg"),
    ("_s", "s"),
    ("_m", "m"),
    ("_n", "N"),
)

_COMMON_DOCS = {
    "t_host_s": "Session clock: s since the session started, increasing across its trials.",
    "t_trial_s": "Trial clock: 0 when the trial is armed.",
}


def unit_of(name: str) -> str | None:
    """The SI unit a field name's suffix declares (``theta1_dot_rad_s`` -> ``rad/s``)."""
    for suffix, unit in _UNITS:
        if name.endswith(suffix):
            return unit
    return None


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
def _schema_bytes(cls: type) -> bytes:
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


# --- the writer ---------------------------------------------------------------------------

_encode = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def _encode_record(d: dict[str, Any]) -> bytes:
    """Compact JSON; the rare non-finite float becomes null (JSON has no NaN)."""
    try:
        return _encode(d).encode()
    except ValueError:
        clean = {
            k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in d.items()
        }
        return _encode(clean).encode()


def _ns(t_s: float) -> int:
    """Seconds -> integer nanoseconds for MCAP times (unsigned: clamped at 0)."""
    ns = round(t_s * 1e9)
    return ns if ns > 0 else 0


class TrialRecorder:
    """Writes one trial to ``path`` (a new file: an existing one is never overwritten).

    Use as a context manager, or call ``finish`` yourself. The methods are thread-safe,
    so the receive and control loops may both log.
    """

    def __init__(
        self,
        path: Path,
        info: TrialInfo,
        metadata: dict[str, str],
        *,
        chunk_size: int = CHUNK_SIZE,
        chunk_span_s: float = CHUNK_SPAN_NS / 1e9,
        fsync: bool = False,
    ):
        """``metadata`` is the "software" record (version, backend, host...); ``fsync``
        makes every closed chunk durable against power loss, not just a crash (slower)."""
        self.path = Path(path)
        self.info = info
        self._chunk_size = chunk_size
        self._chunk_span_ns = round(chunk_span_s * 1e9)
        self._fsync = fsync
        self._lock = threading.Lock()
        self._finished = False
        self.error: str | None = None
        """Why recording stopped early (a failed write, the disk nearly full), or None."""
        self._low = False
        """Stopped for the reserve (the disk still works): events are still written."""
        self.dropped = 0
        """Records not written because recording had stopped or the file was finished."""
        self._chunk_bytes = 0
        self._chunk_t0: int | None = None
        self._last_ns = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "xb")  # noqa: SIM115 (closed by finish)
        try:
            # The Writer's own size limit is disabled: this class closes chunks itself
            # (``_add``) so that it knows when a chunk starts, for the time bound.
            self._writer = Writer(self._file, chunk_size=2**62, compression=COMPRESSION)
            self._writer.start(profile="", library=f"walker-rig recorder/{FORMAT_VERSION}")
            software = {"recorder_format": FORMAT_VERSION, "mcap": mcap.__version__}
            software.update({str(k): str(v) for k, v in metadata.items()})
            self._writer.add_metadata(META_TRIAL, info_metadata(info))
            self._writer.add_metadata(META_SOFTWARE, software)
            self._file.flush()  # the trial's identity is on disk before any data
            self._channels: dict[type, int] = {}
            for topic, cls in CHANNELS.items():
                schema_id = self._writer.register_schema(
                    name=f"walker_rig.{cls.__name__}",
                    encoding=SCHEMA_ENCODING,
                    data=_schema_bytes(cls),
                )
                self._channels[cls] = self._writer.register_channel(
                    topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
                )
        except BaseException:
            self._file.close()
            raise
        self._ch_frame = self._channels[CanFrame]
        self._ch_state = self._channels[StateSample]
        self._ch_command = self._channels[CommandSample]
        self._ch_heel = self._channels[HeelStrike]
        self._ch_step = self._channels[Step]
        self._ch_event = self._channels[TrialEvent]

    # --- records ---

    def frame(self, frame: CanFrame) -> None:
        """One raw CAN frame (either direction); ``data`` is written as hex."""
        d = dict(frame.__dict__)
        d["data"] = bytes(frame.data).hex()
        self._add(self._ch_frame, _ns(frame.t_host_s), d)

    def state(self, sample: StateSample) -> None:
        self._add(self._ch_state, _ns(sample.t_host_s), sample.__dict__)

    def command(self, sample: CommandSample) -> None:
        self._add(self._ch_command, _ns(sample.t_host_s), sample.__dict__)

    def heel_strike(self, strike: HeelStrike) -> None:
        self._add(self._ch_heel, _ns(strike.t_host_s), strike.__dict__)

    def step(self, step: Step, t_host_s: float | None = None) -> None:
        """A Step has no host time: it is logged at ``t_host_s`` if given, else at the
        latest time logged so far (a step is known when its heel strike arrives)."""
        ns = self._last_ns if t_host_s is None else _ns(t_host_s)
        self._add(self._ch_step, ns, step.__dict__)

    def event(self, event: TrialEvent) -> None:
        self._add(self._ch_event, _ns(event.t_host_s), event.__dict__)

    def _add(self, channel: int, ns: int, d: dict[str, Any]) -> None:
        data = _encode_record(d)
        with self._lock:
            stopped = self.error is not None and not (self._low and channel == self._ch_event)
            if self._finished or stopped:
                # a frame that arrives as the trial ends, or after recording stopped (but
                # for a disk nearly full, how the trial ended still goes in: events)
                self.dropped += 1
                return
            try:
                if self._chunk_t0 is None:
                    self._chunk_t0 = ns
                elif ns - self._chunk_t0 > self._chunk_span_ns:
                    self._close_chunk()
                    self._chunk_t0 = ns
                self._writer.add_message(channel, ns, data, ns)
                if ns > self._last_ns:
                    self._last_ns = ns
                self._chunk_bytes += len(data) + _MESSAGE_OVERHEAD
                if self._chunk_bytes >= self._chunk_size:
                    self._close_chunk()
            except OSError as e:
                self._stop(f"writing {self.path.name} failed: {e.strerror or e}")

    def _stop(self, why: str) -> None:
        if self.error is None:
            self.error = why

    def _close_chunk(self) -> None:
        """Write the open chunk and hand it to the OS (Writer.flush finalises the chunk),
        unless that would leave less than RESERVE_BYTES free on the disk."""
        free = shutil.disk_usage(self.path.parent).free
        if self.error is None and free < RESERVE_BYTES + self._chunk_bytes:
            self._low = True
            self._stop(
                f"the disk is nearly full ({free // 1024} KiB free on {self.path.parent}): "
                "recording stopped"
            )
            return
        self._writer.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self._chunk_bytes = 0
        self._chunk_t0 = None

    def flush(self) -> None:
        """Close the open chunk now (e.g. while the trial waits on the operator)."""
        with self._lock:
            if not self._finished and self.error is None:
                try:
                    self._close_chunk()
                except OSError as e:
                    self._stop(f"writing {self.path.name} failed: {e.strerror or e}")

    # --- the end ---

    @property
    def finished(self) -> bool:
        return self._finished

    def finish(self, result: TrialResult | None = None) -> None:
        """Write the last chunk (unless recording stopped), the "result" metadata (if any),
        the summary and footer, then fsync and close. Idempotent; never raises for a
        failed write (``error`` says what failed: the file then ends at its last chunk,
        which the reader recovers)."""
        with self._lock:
            if self._finished:
                return
            self._finished = True
            try:
                if self.error is None:
                    self._writer.flush()
                if result is not None:
                    self._writer.add_metadata(META_RESULT, result_metadata(result))
                self._writer.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
            except OSError as e:
                self._stop(f"finishing {self.path.name} failed: {e.strerror or e}")
            finally:
                with contextlib.suppress(OSError):
                    self._file.close()

    def __enter__(self) -> TrialRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        """Always finishes the file; after an exception without a result."""
        self.finish(None)


__all__ = [
    "CHANNELS",
    "CHUNK_SIZE",
    "META_RESULT",
    "META_SOFTWARE",
    "META_TRIAL",
    "TrialRecorder",
    "info_from_metadata",
    "info_metadata",
    "json_schema",
    "result_from_metadata",
    "result_metadata",
    "unit_of",
]
