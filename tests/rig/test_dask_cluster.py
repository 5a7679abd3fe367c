"""`rig predict` and `rig report` on a real Dask cluster: a `dask scheduler` and two `dask
worker` processes on 127.0.0.1 (``benchmarks/_loopback.py``), the rig as a subprocess.

The results must equal the in-process ones exactly; a worker killed (SIGKILL) while it runs
the Monte Carlo's chunks changes nothing (Dask reruns its tasks on the other); a worker that
cannot import the project, an address where no scheduler listens, a malformed address: one
line and a non-zero exit, never a hang (every subprocess runs under a timeout).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from benchmarks._loopback import LoopbackCluster, free_port  # noqa: E402
from rig.cli import main  # noqa: E402
from tests.rig.report_fixtures import DEMO, make_session  # noqa: E402

pytestmark = pytest.mark.slow

RIG = str(Path(sys.executable).parent / "rig")
TRIALS = "40"


def rig(*args: str, env: dict[str, str] | None = None, timeout: float = 240):
    """``rig ARGS`` in a subprocess (DASK_SCHEDULER_ADDRESS only if ``env`` sets it)."""
    e = {k: v for k, v in os.environ.items() if k != "DASK_SCHEDULER_ADDRESS"}
    e.update(env or {})
    return subprocess.run([RIG, *args], capture_output=True, text=True, env=e, timeout=timeout)


def local_predict(capsys, trials: str = TRIALS) -> dict:
    """The in-process result (one worker, here)."""
    assert main(["predict", str(DEMO), "--trials", trials, "--no-cache", "--json",
                 "--workers", "1"]) == 0  # fmt: skip
    return json.loads(capsys.readouterr().out)


def same(a: dict, b: dict) -> None:
    assert a["conditions"] == b["conditions"] and a["seed"] == b["seed"]


@pytest.fixture
def cluster(tmp_path):
    with LoopbackCluster(workers=2, log_dir=tmp_path / "dask") as c:
        yield c


def test_predict_and_report_on_the_cluster_equal_the_local_result(cluster, tmp_path, capsys):
    local = local_predict(capsys)
    r = rig("predict", str(DEMO), "--trials", TRIALS, "--no-cache", "--json",
            "--scheduler", cluster.address)  # fmt: skip
    assert r.returncode == 0, r.stderr + cluster.logs()
    remote = json.loads(r.stdout)
    assert remote["executor"] == f"dask {cluster.address} (2 workers)"
    same(remote, local)
    # rig report through Dask's own variable: the model's columns equal a local report's
    session = make_session(tmp_path / "s", {1: ["s", "f"], 2: ["s"]})
    csvs = []
    for remote_report in (True, False):
        out = tmp_path / f"report{len(csvs)}"
        args = ["report", str(session), "--model-trials", TRIALS, "--out", str(out),
                "--cache-dir", str(out / "cache")]  # fmt: skip
        if remote_report:
            r = rig(*args, env={"DASK_SCHEDULER_ADDRESS": cluster.address})
            assert r.returncode == 0, r.stderr
        else:
            assert main([*args, "--workers", "1"]) == 0
        csvs.append((out / "conditions.csv").read_text())
    assert csvs[0] == csvs[1]


def test_a_worker_killed_while_running_changes_nothing(cluster, capsys):
    trials = "300"
    local = local_predict(capsys, trials)
    victim = sorted(cluster.worker_pids)[0]
    running = threading.Event()

    def on_event(event) -> None:
        _, msg = event
        if msg.get("worker") == victim and msg.get("fn") == "_run_chunk":
            running.set()

    cluster.client.subscribe_topic("walker-rig", on_event)
    proc = subprocess.Popen(
        [RIG, "predict", str(DEMO), "--trials", trials, "--no-cache", "--json",
         "--scheduler", cluster.address],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert running.wait(timeout=180), "the victim never started a Monte Carlo chunk"
        # the scheduler has tasks on the victim, and more still to do
        processing = cluster.client.processing()
        assert processing.get(victim), processing
        cluster.kill_worker(victim)
        out, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err + cluster.logs()
    assert victim not in cluster.client.scheduler_info()["workers"]
    remote = json.loads(out)
    assert all(c["n_trials"] == int(trials) for c in remote["conditions"])
    same(remote, local)


BLOCKER = '''
"""A worker's preload that hides the project, as on a machine where it is not installed."""
import importlib.abc
import sys


class _Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("sim_model", "rig", "drivers"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _Hide())
'''


def test_a_worker_without_the_project_is_one_line(tmp_path):
    preload = tmp_path / "hide_project.py"
    preload.write_text(BLOCKER)
    with LoopbackCluster(1, tmp_path / "dask", worker_args=("--preload", str(preload))) as c:
        r = rig("predict", str(DEMO), "--trials", "10", "--no-cache", "--scheduler", c.address)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("rig predict: error: Dask worker tcp://127.0.0.1:")
    assert "cannot import the project (ModuleNotFoundError: No module named 'sim_model" in lines[0]


def test_no_scheduler_there_is_one_line_within_the_timeout():
    address = f"tcp://127.0.0.1:{free_port()}"  # nothing listens there
    r = rig("predict", str(DEMO), "--trials", "10", "--scheduler", address,
            env={"WALKER_RIG_DASK_TIMEOUT_S": "2"}, timeout=60)  # fmt: skip
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [
        f"rig predict: error: cannot reach the Dask scheduler at {address} within 2 s "
        "(OSError); start one with 'dask scheduler' there, or fix --scheduler / "
        "DASK_SCHEDULER_ADDRESS"
    ]


def test_a_malformed_address_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["predict", str(DEMO), "--scheduler", "tcp://nowhere"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a Dask scheduler address: use tcp://HOST:PORT" in err[0]
    r = rig("predict", str(DEMO), env={"DASK_SCHEDULER_ADDRESS": "nowhere"}, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
