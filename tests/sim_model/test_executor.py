"""The executors: in process, the local pool with 1 and 2 workers, and Dask give the same
results bit for bit, in the tasks' order, with progress as tasks finish."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim_model.executor import (
    DaskExecutor,
    ExecutorError,
    InProcess,
    LocalPool,
    check_address,
    make_executor,
)
from sim_model.launch import SPREADS
from sim_model.montecarlo import (
    SurvivalJob,
    condition_gait,
    launch_centre,
    survival,
    survival_many,
)
from sim_model.params import MODEL1, MODEL2
from sim_model.sweep import sweep_l6

WIDE = SPREADS["wide"]


def _square(x: int) -> int:
    return x * x


def _jobs():
    return [
        SurvivalJob(MODEL1, 4, 37, WIDE, 3, launch_centre(MODEL1)),
        SurvivalJob(MODEL2, 4, 23, WIDE, 3, launch_centre(MODEL2)),
    ]


def _key(results):
    return [(r.steps_reached.tobytes(), sorted(r.failures.items())) for r in results]


@pytest.fixture(scope="module")
def dask_local():
    """An in-process Dask cluster (threads): Dask's own scheduling, no subprocesses (the
    real multi-process cluster is tests/rig/test_dask_cluster.py)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        dashboard_address=":0",
        protocol="tcp://",
        host="127.0.0.1",
    ) as cluster:
        ex = DaskExecutor(cluster.scheduler_address)
        yield ex
        ex.close()


def test_every_executor_gives_the_same_results_in_order(dask_local):
    reference = _key(survival_many(_jobs(), InProcess(), chunk=10))
    executors = [LocalPool(1), LocalPool(2), dask_local]
    for ex in executors:
        seen = []
        got = survival_many(
            _jobs(), ex, chunk=10, progress=lambda d, t, seen=seen: seen.append((d, t))
        )
        assert _key(got) == reference, ex.describe()
        assert seen[-1] == (60, 60) and [d for d, _ in seen] == sorted(d for d, _ in seen)
    for ex in executors[:2]:
        ex.close()
    # the chunk size does not matter either: each launch is seeded by its index
    assert _key(survival_many(_jobs(), InProcess(), chunk=7)) == reference
    # and one condition alone gets the same launches as in the batch
    one = survival(MODEL2, 4, 23, WIDE, seed=3, workers=1, centre=launch_centre(MODEL2))
    assert _key([one]) == reference[1:]


def test_gaits_and_sweeps_are_the_same_on_every_executor(dask_local):
    params = [MODEL1, MODEL2.replace(m_c_kg=3.0, l_6_m=0.3)]  # the second has no gait
    here = InProcess().map(condition_gait, params)
    assert here[0].walks and not here[1].walks and here[1].reason
    with LocalPool(2) as pool:
        assert pool.map(condition_gait, params) == here
        sweep = sweep_l6([0.0, 0.05], [0.0, 0.02], 1.18, executor=pool)
    assert dask_local.map(condition_gait, params) == here
    assert sweep == sweep_l6([0.0, 0.05], [0.0, 0.02], 1.18, workers=1)
    assert [dataclasses.astuple(p) for p in sweep] == [
        dataclasses.astuple(p)
        for p in sweep_l6([0.0, 0.05], [0.0, 0.02], 1.18, executor=dask_local)
    ]


def test_map_keeps_order_and_counts_sizes():
    for ex in (InProcess(), LocalPool(2)):
        seen = []
        out = ex.map(_square, list(range(7)), progress=lambda d, t, seen=seen: seen.append((d, t)),
                     sizes=[2] * 7)  # fmt: skip
        assert out == [i * i for i in range(7)]
        assert seen[-1] == (14, 14) and len(seen) == 7
        assert ex.map(_square, []) == []
        ex.close()


def test_choice_of_executor(monkeypatch):
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    assert isinstance(make_executor(None, 1), InProcess)
    pool = make_executor(None, 3)
    assert isinstance(pool, LocalPool) and pool.workers == 3
    assert pool.describe() == "local pool (3 workers)"
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "nonsense")
    with pytest.raises(ExecutorError) as e:
        make_executor(None, 3)
    assert e.value.usage and "use tcp://HOST:PORT" in str(e.value)
    assert check_address("10.0.0.5:8786") == "tcp://10.0.0.5:8786"
    assert check_address("tls://[::1]:1") == "tls://[::1]:1"
    for bad in ("tcp://host", "tcp://host:0", "tcp://host:99999", "http://h:1", ""):
        with pytest.raises(ExecutorError):
            check_address(bad)


def test_results_are_numpy_steps():
    r = survival_many(_jobs()[:1], InProcess())[0]
    assert r.steps_reached.dtype == np.int_ and r.n_trials == 37
