"""The trial file's reader: a trial back as records, also from a file cut short.

``read_trial`` gives every record of one MCAP with its TrialInfo and TrialResult; a
file whose writer was killed gives back its complete chunks (``result`` None).
``trial_arrays`` turns a trial into numpy columns.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, get_type_hints

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import InvalidMagic
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import StreamReader

from rig.records import (
    CanFrame,
    CommandSample,
    HeelStrike,
    StateSample,
    Step,
    TrialEvent,
    TrialLog,
)
from rig.trialfile.schema import (
    CHANNELS,
    META_PARAMS,
    META_RESULT,
    META_TRIAL,
    TrialFileError,
    decode,
    info_from_metadata,
    params_from_metadata,
    result_from_metadata,
)


def _records(path: Path) -> Iterator[Any]:
    """The MCAP's top-level records in file order (chunks whole), stopping quietly where a
    killed writer left off: a file cut short ends in a partial record, which fails as
    EndOfFile or struct.error; whatever the error, the rest is lost."""
    with open(path, "rb") as f:
        it = iter(StreamReader(f, emit_chunks=True).records)
        try:
            first = next(it)
        except InvalidMagic:
            raise TrialFileError(f"{path}: not an MCAP file; check the path") from None
        except Exception:
            raise TrialFileError(f"{path}: empty or not an MCAP file; check the path") from None
        yield first
        while True:
            try:
                rec = next(it)
            except StopIteration:
                return
            except Exception:  # noqa: BLE001 (the truncated end, see above)
                return
            yield rec


_MESSAGE_HEAD = struct.Struct("<HIQQ")


def _chunk_contents(chunk: Chunk) -> list[Channel | tuple[int, bytes]]:
    """A chunk's channels and (channel id, payload) messages: mcap's own chunk parser
    reads field by field, this one slices the buffer (twice as fast on a whole trial).
    Raises ValueError on a damaged chunk."""
    if chunk.compression == "lz4":
        buf = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "zstd":
        buf = zstandard.ZstdDecompressor().decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "":
        buf = chunk.data
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if chunk.uncompressed_crc and zlib.crc32(buf) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    out: list[Channel | tuple[int, bytes]] = []
    pos, end = 0, len(buf)
    unpack_len, unpack_msg = _LENGTH.unpack_from, _MESSAGE_HEAD.unpack_from
    while pos < end:
        opcode = buf[pos]
        (length,) = unpack_len(buf, pos + 1)
        body = pos + 9
        pos = body + length
        if pos > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == Opcode.MESSAGE:
            out.append((unpack_msg(buf, body)[0], buf[body + 22 : pos]))
        elif opcode == Opcode.CHANNEL:
            out.append(Channel.read(ReadDataStream(io.BytesIO(buf[body:pos]))))
    return out


_LENGTH = struct.Struct("<Q")


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    """The MCAP metadata records by name ("trial", "software", "result" if finished)."""
    path = _existing_mcap(path)
    return {r.name: dict(r.metadata) for r in _records(path) if isinstance(r, Metadata)}


def _existing_mcap(path: Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise TrialFileError(
            f"{path}: no such MCAP file; check trials.csv's mcap column and the trials/ folder"
        )
    return path


def read_trial(path: Path) -> TrialLog:
    """Every record of one trial file, with its TrialInfo and TrialResult. A file whose
    writer was killed gives back its complete chunks, with ``result`` None."""
    path = _existing_mcap(path)
    topics: dict[int, type] = {}
    lists: dict[type, list] = {cls: [] for cls in CHANNELS.values()}
    meta: dict[str, dict[str, str]] = {}
    with contextlib.closing(_records(path)) as recs:
        for rec in recs:
            if isinstance(rec, Chunk):
                try:
                    contents = _chunk_contents(rec)
                except Exception:  # noqa: BLE001 (a damaged last chunk: keep what came before)
                    break
                for item in contents:
                    if isinstance(item, tuple):
                        cls = topics.get(item[0])
                        if cls is not None:
                            lists[cls].append(decode(cls, item[1]))
                    elif item.topic in CHANNELS:
                        topics[item.id] = CHANNELS[item.topic]
            elif isinstance(rec, Channel):  # an unchunked file
                if rec.topic in CHANNELS:
                    topics[rec.id] = CHANNELS[rec.topic]
            elif isinstance(rec, Message):
                cls = topics.get(rec.channel_id)
                if cls is not None:
                    lists[cls].append(decode(cls, rec.data))
            elif isinstance(rec, Metadata):
                meta[rec.name] = dict(rec.metadata)
    if META_TRIAL not in meta:
        raise TrialFileError(f"{path}: no 'trial' metadata; not a walker-rig trial file")
    try:
        info = info_from_metadata(meta[META_TRIAL])
        result = result_from_metadata(meta[META_RESULT]) if META_RESULT in meta else None
        params = params_from_metadata(meta[META_PARAMS]) if META_PARAMS in meta else None
    except (ValueError, TypeError) as e:
        raise TrialFileError(f"{path}: bad trial metadata ({e}); the file is damaged") from None
    return TrialLog(
        info=info,
        result=result,
        params=params,
        states=lists[StateSample],
        commands=lists[CommandSample],
        heel_strikes=lists[HeelStrike],
        steps=lists[Step],
        events=lists[TrialEvent],
        frames=lists[CanFrame],
    )


# --- numpy conveniences -------------------------------------------------------------------

_ARRAY_GROUPS: tuple[tuple[str, str, type], ...] = (
    ("state", "states", StateSample),
    ("command", "commands", CommandSample),
    ("heel_strike", "heel_strikes", HeelStrike),
    ("step", "steps", Step),
    ("event", "events", TrialEvent),
    ("frame", "frames", CanFrame),
)
_DTYPES = {float: np.float64, int: np.int64, bool: np.bool_, str: np.str_}


def trial_arrays(log: TrialLog) -> dict[str, np.ndarray]:
    """One array per record field, named ``<record>.<field>``: ``state.t_trial_s``,
    ``state.theta1_rad``, ``heel_strike.t_trial_s``, ``step.period_s``, ``step.stride_m``,
    ``command.mode``, ``event.kind``, ``frame.arbitration_id``... (raw frame bytes are
    left out). Empty trials give empty arrays of the right dtype."""
    out: dict[str, np.ndarray] = {}
    for prefix, attr, cls in _ARRAY_GROUPS:
        recs = getattr(log, attr)
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            dtype = _DTYPES.get(hints[f.name], np.str_)
            if hints[f.name] is bytes:
                continue
            values = [getattr(r, f.name) for r in recs]
            out[f"{prefix}.{f.name}"] = np.array(values, dtype=dtype)
    return out
