"""Reading an .rrd back through Rerun's own chunk API (0.41 has no rr.dataframe)."""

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


def scalars(path: Path, entity: str, index: str = "host_time") -> tuple[np.ndarray, np.ndarray]:
    """(times in s, values) of a Scalars entity, sorted by time."""
    ts: list[np.ndarray] = []
    vs: list[np.ndarray] = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        col = next(n for n in names if n.endswith("Scalars:scalars"))
        t = rb.column(names.index(index)).cast("int64").to_numpy(zero_copy_only=False)
        lists = rb.column(names.index(col))
        for i in range(len(rb)):
            v = lists[i].as_py()
            if v:
                ts.append(t[i] / 1e9)
                vs.append(v[0])
    t_arr, v_arr = np.asarray(ts), np.asarray(vs)
    order = np.argsort(t_arr, kind="stable")
    return t_arr[order], v_arr[order]
