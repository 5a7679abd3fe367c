"""The trial file's writer: one MCAP per trial, written to survive a crash.

Chunks are small (~64 KiB) and never hold more than ~1 s of log time, each closed chunk
is flushed to the OS at once, and ``end``/``finish`` (also run by ``__exit__`` on an
exception) always writes the summary and footer. A killed process loses at most the
open chunk; the reader beside this module recovers the rest. ``log_time`` and
``publish_time`` are the record's ``t_host_s`` in integer nanoseconds, never before the
channel's previous record: two threads log CAN frames (received, sent), and a frame
logged a few ms after a later one gets that one's log time (its ``t_host_s`` stays
exact), so that no channel's chunks overlap in time (``rerun mcap check``).

A write that fails (a full disk, an I/O error) never raises into the control loop: the
recorder keeps the first error in ``error``, drops what comes after, and the runner
ends the trial (``host_error``). Before each chunk it checks the disk keeps
``RESERVE_BYTES`` free, so that the footer, the trial's end events and the session's
row still fit when the disk fills up.

It is a ``rig.records.TrialSink``: the runner and ``rig replay`` drive it like the
live dashboard.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import threading
from pathlib import Path
from typing import Any

import mcap
from mcap.writer import CompressionType, Writer

from rig.records import (
    CanFrame,
    CommandSample,
    HeelStrikeRecord,
    StateSample,
    Step,
    TrialEvent,
    TrialInfo,
    TrialResult,
)
from rig.trialfile.schema import (
    CHANNELS,
    FORMAT_VERSION,
    MESSAGE_ENCODING,
    META_PARAMS,
    META_RESULT,
    META_SOFTWARE,
    META_TRIAL,
    SCHEMA_ENCODING,
    encode,
    info_metadata,
    params_metadata,
    result_metadata,
    schema_bytes,
    schema_name,
)

if not hasattr(Writer, "flush"):  # pragma: no cover
    raise ImportError("rig.trialfile needs mcap>=1.6 (Writer.flush); pip install -U mcap")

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


def _ns(t_s: float) -> int:
    """Seconds -> integer nanoseconds for MCAP times (unsigned: clamped at 0)."""
    ns = round(t_s * 1e9)
    return ns if ns > 0 else 0


class TrialRecorder:
    """Writes one trial to ``path`` (a new file: an existing one is never overwritten).

    A ``TrialSink``: ``begin`` writes the trial's identity (info, walker, software)
    before any record; ``end`` finishes the file with the result. Also a context
    manager (``__exit__`` finishes without a result). The methods are thread-safe, so
    the receive and control loops may both log.
    """

    def __init__(
        self,
        path: Path,
        software: dict[str, str],
        *,
        chunk_size: int = CHUNK_SIZE,
        chunk_span_s: float = CHUNK_SPAN_NS / 1e9,
        fsync: bool = False,
    ):
        """``software`` is the "software" record (version, backend, host...); ``fsync``
        makes every closed chunk durable against power loss, not just a crash (slower)."""
        self.path = Path(path)
        self.software = {str(k): str(v) for k, v in software.items()}
        self.info: TrialInfo | None = None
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
        self._last_ns_of: dict[int, int] = {}
        self._channels: dict[type, int] = {}
        self._ch_frame = self._ch_state = self._ch_command = -1
        self._ch_heel = self._ch_step = self._ch_event = -1
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "xb")  # noqa: SIM115 (closed by finish)
        try:
            # The Writer's own size limit is disabled: this class closes chunks itself
            # (``_add``) so that it knows when a chunk starts, for the time bound.
            self._writer = Writer(self._file, chunk_size=2**62, compression=COMPRESSION)
            self._writer.start(profile="", library=f"walker-rig recorder/{FORMAT_VERSION}")
        except BaseException:
            self._file.close()
            raise

    @classmethod
    def open(cls, path: Path, info: TrialInfo, software: dict[str, str], params: Any = None,
             **kw: Any) -> TrialRecorder:  # fmt: skip
        """A recorder that has begun ``info``'s trial (what a test or a script wants)."""
        rec = cls(path, software, **kw)
        rec.begin(info, params)
        return rec

    # --- the sink ---

    def begin(self, info: TrialInfo, params: Any = None) -> None:
        """The trial's identity, on disk before any data: its info, its walker
        (``sim_model.params.WalkerParams``, if given) and the software; then the
        channels."""
        with self._lock:
            if self.info is not None:
                raise RuntimeError(f"{self.path}: this file's trial has begun already")
            self.info = info
            software = {"recorder_format": FORMAT_VERSION, "mcap": mcap.__version__}
            software.update(self.software)
            try:
                self._writer.add_metadata(META_TRIAL, info_metadata(info))
                if params is not None:
                    self._writer.add_metadata(META_PARAMS, params_metadata(params))
                self._writer.add_metadata(META_SOFTWARE, software)
                self._file.flush()
                for topic, record in CHANNELS.items():
                    schema_id = self._writer.register_schema(
                        name=schema_name(record),
                        encoding=SCHEMA_ENCODING,
                        data=schema_bytes(record),
                    )
                    self._channels[record] = self._writer.register_channel(
                        topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
                    )
            except OSError as e:
                self._stop(f"writing {self.path.name} failed: {e.strerror or e}")
                return
        self._ch_frame = self._channels[CanFrame]
        self._ch_state = self._channels[StateSample]
        self._ch_command = self._channels[CommandSample]
        self._ch_heel = self._channels[HeelStrikeRecord]
        self._ch_step = self._channels[Step]
        self._ch_event = self._channels[TrialEvent]

    def frame(self, frame: CanFrame) -> None:
        """One raw CAN frame (either direction); ``data`` is written as hex."""
        d = dict(frame.__dict__)
        d["data"] = bytes(frame.data).hex()
        self._add(self._ch_frame, _ns(frame.t_host_s), d)

    def state(self, sample: StateSample) -> None:
        self._add(self._ch_state, _ns(sample.t_host_s), sample.__dict__)

    def command(self, sample: CommandSample) -> None:
        self._add(self._ch_command, _ns(sample.t_host_s), sample.__dict__)

    def heel_strike(self, strike: HeelStrikeRecord) -> None:
        self._add(self._ch_heel, _ns(strike.t_host_s), strike.__dict__)

    def step(self, step: Step) -> None:
        """Logged when the host learned of it (``t_host_s``: its heel strike's arrival),
        else at the latest time logged so far."""
        known = step.t_host_s == step.t_host_s  # not NaN
        ns = _ns(step.t_host_s) if known else self._last_ns
        self._add(self._ch_step, ns, step.__dict__)

    def event(self, event: TrialEvent) -> None:
        self._add(self._ch_event, _ns(event.t_host_s), event.__dict__)

    def end(self, result: TrialResult | None) -> None:
        """The trial's result, then the file is finished (``finish``)."""
        self.finish(result)

    def _add(self, channel: int, ns: int, d: dict[str, Any]) -> None:
        data = encode(d)
        with self._lock:
            stopped = self.error is not None and not (self._low and channel == self._ch_event)
            if self._finished or stopped or self.info is None:
                # a frame that arrives as the trial ends, or after recording stopped (but
                # for a disk nearly full, how the trial ended still goes in: events)
                self.dropped += 1
                return
            ns = max(ns, self._last_ns_of.get(channel, 0))
            self._last_ns_of[channel] = ns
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
