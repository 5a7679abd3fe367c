"""The per-trial MCAP recorder: round trip, metadata, chunking, crash safety, Rerun's check."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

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
from rig.trialfile import (
    CHANNELS,
    CHUNK_SIZE,
    TrialFileError,
    TrialRecorder,
    json_schema,
    read_metadata,
    read_trial,
)
from rig.trialfile.schema import info_from_metadata, result_from_metadata

INFO = TrialInfo(
    trial=3,
    condition=2,
    condition_label="m_c=0.05 l_6=0.17",
    overrides={"m_c": 0.05, "l_6": 0.17, "note": "ok"},
    m_c_kg=0.05,
    l_6_m=0.17,
    theta_c_rad=-0.1234567890123,
    repetition=2,
    seed=12345,
    attempt=2,
)
RESULT = TrialResult(
    outcome="fall",
    reason="hip_too_low",
    steps=7,
    distance_m=1.2345678901,
    duration_s=4.5,
    mean_speed_m_s=0.274348,
    mean_stride_m=0.1763668,
    detail="hip 0.31 m",
)
SOFTWARE = {"version": "0.1.0", "backend": "virtual"}


def state(t: float, i: int = 0) -> StateSample:
    return StateSample(
        t_host_s=t,
        t_trial_s=t - 100.0,
        l1_m=0.2 + i * 1e-6,
        l2_m=0.21,
        hip_rad=0.01 / 3,
        u1_n=1.5,
        u2_n=-2.25,
        theta1_rad=0.1 + 1e-17,
        theta2_rad=-0.1,
        theta1_dot_rad_s=0.5,
        theta2_dot_rad_s=-0.5,
        stance_leg=1 + i % 2,
    )


def sample_records(t0: float = 100.0):
    """Some of every record type, with awkward values (bytes, unicode, long floats)."""
    return {
        "frames": [
            CanFrame(t0, "tx", 0x100, bytes(8)),
            CanFrame(t0 + 0.0005, "rx", 0x1FFFFFFF, bytes(range(250, 256)), "bad_crc"),
            CanFrame(t0 + 0.0006, "rx", 0x7, b""),
        ],
        "states": [state(t0 + k * 1e-3, k) for k in range(5)],
        "commands": [
            CommandSample(t0, 0.0, "TRACK", 0.2, 0.21, 0.013, 1),
            CommandSample(t0 + 1e-3, 1e-3, "HOLD", 0.2, 0.2, 0.0, 2, clamped=True),
        ],
        "heel_strikes": [HeelStrikeRecord(t0 + 0.002, 0.0019, 5.123456, t0 + 0.0018, 2, 9, 0)],
        "steps": [Step(0, 2, 0.0019, 0.61, 0.175, t0 + 0.002)],
        "events": [
            TrialEvent(t0, 0.0, "arm"),
            TrialEvent(t0 + 0.004, 0.004, "fall", "hip_too_low", "hip 0.31 m, θ=0.2 ✓"),
        ],
    }


def record_all(rec: TrialRecorder, recs: dict) -> None:
    for f in recs["frames"]:
        rec.frame(f)
    for s in recs["states"]:
        rec.state(s)
    for c in recs["commands"]:
        rec.command(c)
    for h in recs["heel_strikes"]:
        rec.heel_strike(h)
    for s in recs["steps"]:
        rec.step(s)
    for e in recs["events"]:
        rec.event(e)


def test_round_trip_of_every_record_type(tmp_path):
    path = tmp_path / "0003-2.mcap"
    recs = sample_records()
    with TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        record_all(rec, recs)
        rec.finish(RESULT)
    log = read_trial(path)
    assert log.info == INFO
    assert log.result == RESULT
    for name, expected in recs.items():
        assert getattr(log, name) == expected, name


def test_metadata_records(tmp_path):
    path = tmp_path / "t.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        rec.finish(RESULT)
    meta = read_metadata(path)
    assert set(meta) == {"trial", "software", "result"}
    assert all(isinstance(v, str) for m in meta.values() for v in m.values())
    assert (
        meta["trial"]["trial"] == "3" and meta["trial"]["condition_label"] == INFO.condition_label
    )
    assert json.loads(meta["trial"]["overrides"]) == INFO.overrides
    assert info_from_metadata(meta["trial"]) == INFO
    assert meta["software"]["version"] == "0.1.0" and meta["software"]["backend"] == "virtual"
    assert "recorder_format" in meta["software"]
    assert result_from_metadata(meta["result"]) == RESULT
    # and through mcap's own (seeking) reader: the summary indexes them
    with open(path, "rb") as f:
        names = [m.name for m in make_reader(f).iter_metadata()]
    assert sorted(names) == ["result", "software", "trial"]


def test_channels_schemas_and_times(tmp_path):
    path = tmp_path / "t.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        record_all(rec, sample_records())
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert list(topics) == list(CHANNELS)
        # the schema names are the format's (1), whatever the Python classes are called
        assert {t: summary.schemas[c.schema_id].name for t, c in topics.items()} == {
            "/can/frames": "walker_rig.CanFrame",
            "/walker/state": "walker_rig.StateSample",
            "/walker/command": "walker_rig.CommandSample",
            "/walker/heel_strike": "walker_rig.HeelStrike",
            "/trial/step": "walker_rig.Step",
            "/trial/event": "walker_rig.TrialEvent",
        }
        for topic, cls in CHANNELS.items():
            ch = topics[topic]
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "json" and schema.encoding == "jsonschema"
            doc = json.loads(schema.data)
            assert doc == json_schema(cls)
            assert list(doc["properties"]) == list(cls.__dataclass_fields__)
        msgs = list(reader.iter_messages())
    for _schema, channel, msg in msgs:
        d = json.loads(msg.data)
        if channel.topic == "/trial/step":
            assert msg.log_time == round(100.002 * 1e9)  # when the host learned of it
        else:
            assert msg.log_time == msg.publish_time == round(d["t_host_s"] * 1e9)
        if channel.topic == "/can/frames":
            assert isinstance(d["data"], str)  # hex


def test_schema_units_and_descriptions():
    props = json_schema(StateSample)["properties"]
    assert props["theta1_dot_rad_s"]["unit"] == "rad/s"
    assert "rad/s" in props["theta1_dot_rad_s"]["description"]
    assert "N" in props["u1_n"]["description"] and props["l1_m"]["unit"] == "m"
    assert props["stance_leg"]["type"] == "integer"
    assert "stance" in props["stance_leg"]["description"]  # the field's docstring
    frame = json_schema(CanFrame)["properties"]
    assert frame["direction"]["enum"] == ["tx", "rx"]
    assert frame["data"]["contentEncoding"] == "base16"
    assert json_schema(Step)["properties"]["period_s"]["unit"] == "s"


def test_non_finite_floats_are_null_in_json_and_nan_back(tmp_path):
    path = tmp_path / "t.mcap"
    s = StateSample(1.0, 0.0, math.nan, math.inf, 0, 0, 0, 0, 0, 0, 0, 1)
    with TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        rec.state(s)
    with open(path, "rb") as f:
        (_, _, msg), *_ = make_reader(f).iter_messages()
    d = json.loads(msg.data)  # strict JSON: no NaN tokens
    assert d["l1_m"] is None and d["l2_m"] is None
    (back,) = read_trial(path).states
    assert math.isnan(back.l1_m) and math.isnan(back.l2_m) and back.hip_rad == 0


def test_exception_in_with_still_finishes_the_file(tmp_path):
    path = tmp_path / "t.mcap"
    with pytest.raises(ZeroDivisionError), TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        record_all(rec, sample_records())
        1 / 0  # noqa: B018
    assert rec.finished
    assert path.read_bytes().endswith(b"\x89MCAP0\r\n")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == 14
    log = read_trial(path)
    assert log.result is None and len(log.states) == 5


def test_finish_is_idempotent_and_final(tmp_path):
    path = tmp_path / "t.mcap"
    rec = TrialRecorder.open(path, INFO, SOFTWARE)
    rec.finish(RESULT)
    rec.finish(None)
    # a frame that arrives from the receive thread as the trial ends is dropped, counted
    rec.state(state(1.0))
    assert rec.dropped == 1 and rec.error is None
    assert read_trial(path).result == RESULT
    assert len(read_trial(path).states) == 0


def test_a_failing_disk_stops_recording_without_raising(tmp_path, monkeypatch):
    """ENOSPC in the middle of a trial: the control loop never sees an exception; the
    recorder says why it stopped, keeps what it had written, and still finishes."""
    path = tmp_path / "t.mcap"
    rec = TrialRecorder.open(path, INFO, SOFTWARE, chunk_size=2048)
    for k in range(50):
        rec.state(state(0.001 * k))
    real_write = rec._file.write

    def full(data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rec._file, "write", full)
    for k in range(50, 100):
        rec.state(state(0.001 * k))
    assert rec.error == "writing t.mcap failed: No space left on device"
    assert rec.dropped > 0
    monkeypatch.setattr(rec._file, "write", real_write)
    rec.finish(RESULT)
    log = read_trial(path)
    assert 0 < len(log.states) < 100  # what reached the disk before it filled


def test_a_nearly_full_disk_stops_recording_before_it_is_full(tmp_path, monkeypatch):
    import shutil

    path = tmp_path / "t.mcap"
    rec = TrialRecorder.open(path, INFO, SOFTWARE, chunk_size=2048)
    Usage = type(shutil.disk_usage(tmp_path))
    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(10**9, 10**9 - 4096, 4096))
    for k in range(100):
        rec.state(state(0.001 * k))
    assert rec.error is not None and rec.error.startswith("the disk is nearly full (4 KiB free")
    rec.state(state(0.2))  # high-rate records are dropped from here on...
    rec.event(TrialEvent(0.2, 0.2, "abort", "host_error", rec.error))  # ...how it ended is not
    rec.finish(RESULT)  # the footer still fits: that is what the reserve is for
    log = read_trial(path)
    assert log.result == RESULT
    assert log.events[-1].kind == "abort" and all(s.t_host_s < 0.2 for s in log.states)


def test_never_overwrites_a_recording(tmp_path):
    path = tmp_path / "t.mcap"
    TrialRecorder.open(path, INFO, SOFTWARE).finish(RESULT)
    before = path.read_bytes()
    with pytest.raises(FileExistsError):
        TrialRecorder.open(path, INFO, SOFTWARE)
    assert path.read_bytes() == before


def chunk_indexes(path: Path):
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def test_chunks_are_small(tmp_path):
    path = tmp_path / "t.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        for i in range(3000):  # 3 s at 1 kHz, ~5 messages a millisecond
            t = 100 + i * 1e-3
            rec.frame(CanFrame(t, "rx", 0x101, bytes(8)))
            rec.frame(CanFrame(t, "rx", 0x102, bytes(8)))
            rec.frame(CanFrame(t, "tx", 0x200, bytes(8)))
            rec.state(state(t, i))
            rec.command(CommandSample(t, t - 100, "TRACK", 0.2, 0.21, 0.0, 1))
    chunks = chunk_indexes(path)
    assert len(chunks) > 10
    schemas = sum(len(json.dumps(json_schema(c))) + 200 for c in CHANNELS.values())
    for c in chunks:
        assert c.uncompressed_size <= CHUNK_SIZE + 1000 + schemas
        assert c.message_end_time - c.message_start_time < 0.25e9  # well under 1 s


def test_slow_channels_close_a_chunk_after_one_second(tmp_path):
    path = tmp_path / "t.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        for i in range(100):  # 10 s at 10 Hz: never fills a chunk by size
            rec.event(TrialEvent(100 + i * 0.1, i * 0.1, "tick"))
    chunks = chunk_indexes(path)
    assert len(chunks) >= 9
    for c in chunks:
        assert c.message_end_time - c.message_start_time <= 1e9


# --- crash safety ---------------------------------------------------------------------------

CHILD = r"""
import sys
from pathlib import Path
from rig.records import CanFrame, CommandSample, StateSample, TrialInfo
from rig.trialfile import TrialRecorder

path, chunk_size = Path(sys.argv[1]), int(sys.argv[2])
info = TrialInfo(1, 1, "c", {}, 0.05, 0.17, 0.0, 1, 0)
rec = TrialRecorder.open(path, info, {"version": "test"}, chunk_size=chunk_size)
for i in range(2001):  # 2 s of log time at 1 kHz
    t = 50.0 + i * 1e-3
    rec.frame(CanFrame(t, "rx", 0x101, bytes(8)))
    rec.state(StateSample(t, i * 1e-3, 0.2, 0.2, 0, 0, 0, 0, 0, 0, 0, 1))
    rec.command(CommandSample(t, i * 1e-3, "TRACK", 0.2, 0.2, 0, 1))
print("recorded", flush=True)
sys.stdin.read()  # wait for SIGKILL, with the last chunk still in memory
"""


@pytest.mark.parametrize("chunk_size", [CHUNK_SIZE, 1 << 30], ids=["size-bound", "time-bound"])
def test_sigkill_mid_trial_loses_at_most_the_last_second(tmp_path, chunk_size):
    path = tmp_path / "killed.mcap"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), str(chunk_size)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env=env,
        text=True,
    )
    try:
        assert child.stdout.readline().strip() == "recorded"
        os.kill(child.pid, signal.SIGKILL)
        assert child.wait(timeout=30) == -signal.SIGKILL
    finally:
        if child.poll() is None:
            child.kill()
        child.stdin.close()
        child.stdout.close()
    log = read_trial(path)
    assert log.result is None and log.info.trial == 1
    t = [s.t_host_s for s in log.states]
    assert t == [50.0 + i * 1e-3 for i in range(len(t))]  # a gap-free prefix
    assert t[-1] >= 52.0 - 1.0 - 1e-3  # the open chunk holds under ~1 s
    assert abs(len(log.frames) - len(t)) <= 1 and abs(len(log.commands) - len(t)) <= 1


def test_a_file_cut_anywhere_reads_back_a_prefix(tmp_path):
    path = tmp_path / "full.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE, chunk_size=2000) as rec:
        for i in range(200):
            rec.state(state(100 + i * 1e-3, i))
        rec.finish(RESULT)
    data = path.read_bytes()
    full = read_trial(path).states
    cut = tmp_path / "cut.mcap"
    previous = 0
    for n in range(0, len(data), 37):
        cut.write_bytes(data[:n])
        try:
            log = read_trial(cut)
        except TrialFileError as e:
            assert n < 1000, e  # only a file cut inside its header and trial metadata
            continue
        assert log.info == INFO
        assert log.result is None or (log.result == RESULT and log.states == full)  # cut summary
        assert log.states == full[: len(log.states)]
        assert len(log.states) >= previous
        previous = len(log.states)
    assert previous > 150


# --- Rerun ----------------------------------------------------------------------------------


def rerun_binary() -> str | None:
    local = Path(sys.executable).parent / "rerun"
    return str(local) if local.exists() else shutil.which("rerun")


@pytest.mark.skipif(rerun_binary() is None, reason="the rerun CLI (rerun-sdk) is not installed")
def test_rerun_mcap_check_passes_and_rerun_converts_it(tmp_path):
    path = tmp_path / "t.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        for i in range(2500):
            t = 100 + i * 1e-3
            rec.frame(CanFrame(t, "rx", 0x101, bytes(range(8))))
            rec.state(state(t, i))
            rec.command(CommandSample(t, t - 100, "TRACK", 0.2, 0.21, 0.0, 1))
            if i % 400 == 0:
                rec.heel_strike(HeelStrikeRecord(t, t - 100, t, t, 1, i, i // 400))
                rec.step(Step(i // 400, 1, t - 100, 0.4, 0.17))
                rec.event(TrialEvent(t, t - 100, "launch"))
        rec.finish(RESULT)
    rerun = rerun_binary()
    for args in (["mcap", "check", str(path)], ["mcap", "check", "--full", str(path)]):
        out = subprocess.run([rerun, *args], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        # `check` exits 0 even when it finds issues: read its table
        rows = [line for line in out.stdout.splitlines() if line.split()[:1] == ["ok"]]
        assert len(rows) == len(CHANNELS), out.stdout
        assert "PROBLEM" not in out.stdout and "Error" not in out.stdout + out.stderr
    rrd = tmp_path / "t.rrd"
    out = subprocess.run(
        [rerun, "mcap", "convert", str(path), "-o", str(rrd)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0 and rrd.stat().st_size > 0, out.stderr
    out = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_a_step_without_its_host_time_is_logged_at_the_latest_time_so_far(tmp_path):
    path = tmp_path / "t.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE) as rec:
        rec.state(state(100.004, 0))
        rec.step(Step(0, 2, 0.0019, 0.61, 0.175))  # t_host_s unknown (NaN)
    with open(path, "rb") as f:
        (msg,) = [m for _, c, m in make_reader(f).iter_messages() if c.topic == "/trial/step"]
    assert msg.log_time == round(100.004 * 1e9)


def test_the_walker_of_the_trial_is_in_the_file(tmp_path):
    from sim_model.params import MODEL2

    walker = MODEL2.replace(m_c=0.2, u_max_N=450.0)
    path = tmp_path / "t.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE, params=walker) as rec:
        rec.finish(RESULT)
    assert read_trial(path).params == walker  # every field, floats exactly
    assert "walker" in read_metadata(path)
    bare = tmp_path / "bare.mcap"
    TrialRecorder.open(bare, INFO, SOFTWARE).finish(RESULT)
    assert read_trial(bare).params is None  # a file that did not record it


def test_frames_logged_out_of_order_by_two_threads_leave_no_chunk_unordered(tmp_path):
    """The receive thread and the command thread both log CAN frames: a sent frame may
    be logged a few ms after a later received one. Its log time is then its
    predecessor's (its t_host_s stays exact), so rerun finds no channel's chunks out of
    order."""
    path = tmp_path / "t.mcap"
    with TrialRecorder.open(path, INFO, SOFTWARE, chunk_size=2048) as rec:
        for i in range(2000):
            t = 100 + i * 1e-3
            rec.frame(CanFrame(t, "rx", 0x160, bytes(8)))
            if i % 10 == 9:  # a sent frame, logged 8 ms late
                rec.frame(CanFrame(t - 0.008, "tx", 0x140, bytes(8)))
        rec.finish(RESULT)
    out = subprocess.run([rerun_binary(), "mcap", "check", str(path)], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert "PROBLEM" not in out.stdout and out.returncode == 0, out.stdout + out.stderr
    with open(path, "rb") as f:
        msgs = [m for _, c, m in make_reader(f).iter_messages(log_time_order=False)]
    times = [m.log_time for m in msgs]
    assert times == sorted(times)
    late = [json.loads(m.data) for m in msgs if json.loads(m.data)["direction"] == "tx"]
    assert [d["t_host_s"] for d in late] == [100 + i * 1e-3 - 0.008 for i in range(9, 2000, 10)]
