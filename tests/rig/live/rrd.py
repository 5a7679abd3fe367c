"""Reading an .rrd back through Rerun's own chunk API (rerun.chunk.RrdReader, 0.46)."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader


def verify(path: Path) -> None:
    """``rerun rrd verify`` must accept the file."""
    rerun = Path(sys.executable).parent / "rerun"
    out = subprocess.run(
        [str(rerun), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr + out.stdout


def row_counts(path: Path) -> Counter:
    """Temporal rows per entity path."""
    counts: Counter = Counter()
    for chunk in RrdReader(path).stream():
        if not chunk.is_static:
            counts[chunk.entity_path] += chunk.num_rows
    return counts


def blueprint_count(path: Path) -> int:
    return len(RrdReader(path).blueprints())


def blueprint_values(path: Path, entity: str) -> dict[str, list]:
    """The components logged on ``entity`` in the file's (first) blueprint, by column
    name (e.g. "TimePanelBlueprint:timeline"), every row's value."""
    reader = RrdReader(path)
    out: dict[str, list] = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        if str(chunk.entity_path) != entity:
            continue
        rb = chunk.to_record_batch()
        for i, name in enumerate(rb.schema.names):
            if ":" in name:
                out.setdefault(name, []).extend(rb.column(i).to_pylist())
    return out


def scalars(
    path: Path, entity: str, index: str = "host_time", order_by: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(times in s on ``index``, values) of a Scalars entity, sorted by the ``order_by``
    timeline (default: ``index`` itself), or in the order they were sent for "sent"."""
    order_by = order_by or index
    ts: list[float] = []
    keys: list[float] = []
    vs: list[float] = []
    sent = 0
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        col = next(n for n in names if n.endswith("Scalars:scalars"))
        t = rb.column(names.index(index)).cast("int64").to_numpy(zero_copy_only=False)
        if order_by == "sent":
            k = np.arange(sent, sent + len(rb), dtype=np.int64)
            sent += len(rb)
        else:
            k = rb.column(names.index(order_by)).cast("int64").to_numpy(zero_copy_only=False)
        lists = rb.column(names.index(col))
        for i in range(len(rb)):
            v = lists[i].as_py()
            if v:
                ts.append(t[i] / 1e9)
                keys.append(k[i] / 1e9)
                vs.append(v[0])
    t_arr, v_arr = np.asarray(ts), np.asarray(vs)
    order = np.argsort(np.asarray(keys), kind="stable")
    return t_arr[order], v_arr[order]


def per_trial(path: Path, entity: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(trial times, values) of a Scalars entity, one pair per trial: in the order sent,
    a new trial starts where the trial time goes back (host time may restart with each
    trial on the virtual robot, so it does not separate them)."""
    t, v = scalars(path, entity, index="trial_time", order_by="sent")
    cuts = np.flatnonzero(np.diff(t) < 0) + 1
    return list(zip(np.split(t, cuts), np.split(v, cuts), strict=True))


def sent_times(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(host times, trial times) in s of a Scalars entity's rows, in the order sent."""
    host: list[np.ndarray] = []
    trial: list[np.ndarray] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        for out, index in ((host, "host_time"), (trial, "trial_time")):
            col = rb.column(names.index(index)).cast("int64")
            out.append(col.to_numpy(zero_copy_only=False) / 1e9)
    if not host:
        return np.array([]), np.array([])
    return np.concatenate(host), np.concatenate(trial)


def host_time_at_trial_starts(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(host time of each trial's last row, of the next trial's first row) of a Scalars
    entity: a new trial starts where the trial time goes back, in the order sent."""
    host, trial = sent_times(path, entity)
    starts = np.flatnonzero(np.diff(trial) < 0) + 1
    return host[starts - 1], host[starts]


def component_rows(path: Path, entity: str, column: str) -> list:
    """Every temporal row's value of the component column ending with ``column`` (e.g.
    "Boxes2D:colors", "TextDocument:text") on ``entity``, in the order sent: by host_time
    (the dashboard's clock, which each row carries), chunk order among equal times; the
    recording's chunks need not come in the order their rows were sent."""
    rows: list = []
    for chunk in RrdReader(path).stream():
        if str(chunk.entity_path) != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = [n for n in rb.schema.names if n.endswith(column)]
        if names:
            values = rb.column(rb.schema.names.index(names[0])).to_pylist()
            times = (rb.column(rb.schema.names.index("host_time")).to_pylist()
                     if "host_time" in rb.schema.names else [None] * len(values))  # fmt: skip
            rows.extend(zip(times, range(len(rows), len(rows) + len(values)), values, strict=True))
    if all(t is not None for t, _, _ in rows):
        rows.sort(key=lambda r: (r[0], r[1]))
    return [v for _, _, v in rows]
