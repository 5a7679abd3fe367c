import time

import numpy as np
import pytest

from rig.live import paths
from rig.live.dashboard import LiveDashboard
from rig.live.replay import stream_trial
from rig.live.sinks import SinkSpec
from sim_model.params import MODEL1, MODEL2
from tests.rig.live.rrd import (
    blueprint_count,
    blueprint_values,
    component_rows,
    host_time_at_trial_starts,
    row_counts,
    scalars,
    sent_times,
    verify,
)
from tests.rig.live.synthetic import synthetic_trial


def save_spec(path):
    return SinkSpec.parse([["save", str(path)]])


def run_session(path, trials, **kw):
    with LiveDashboard(save_spec(path), **kw) as dash:
        dash.begin_session("test", sorted({t.info.condition_label for t in trials}))
        for log in trials:
            p = MODEL2 if log.info.m_c_kg > 0 else MODEL1
            stream_trial([dash], log, realtime=False, params=p)
    # Rerun runs in strict mode under the dashboard: any misuse of its API would stop it
    assert dash.stopped is None, dash.stopped


@pytest.fixture(scope="module")
def session_rrd(tmp_path_factory):
    path = tmp_path_factory.mktemp("dash") / "session.rrd"
    trials = [
        synthetic_trial(1, 8, t0_host_s=10.0, params=MODEL2, label="model2"),
        # one BOARD_STATE rejected at 1.2 s, the 31st HEARTBEAT (1.5 s) missed
        synthetic_trial(
            2, 5, t0_host_s=20.0, params=MODEL1, label="model1", outcome="fall",
            rejected_at=(1200,), heartbeats_dropped=(30,),
        ),
    ]  # fmt: skip
    run_session(path, trials)
    return path, trials


def test_rrd_verifies_and_holds_one_blueprint(session_rrd):
    path, _ = session_rrd
    verify(path)
    assert blueprint_count(path) == 1
    # the time panel shows host_time, collapsed (PanelState 2); the side panels collapsed
    panel = blueprint_values(path, "/time_panel")
    assert panel["TimePanelBlueprint:timeline"] == [["host_time"]]
    assert panel["TimePanelBlueprint:state"] == [[2]]
    assert blueprint_values(path, "/blueprint_panel")["PanelBlueprint:state"] == [[2]]


def test_one_heel_strike_marker_per_heel_strike(session_rrd):
    path, trials = session_rrd
    counts = row_counts(path)
    fed = sum(len(t.heel_strikes) for t in trials)
    assert fed == 13
    assert counts[paths.ANGLE_STRIKES] == fed
    assert counts[paths.LENGTH_STRIKES] == fed
    # each marker sits at its strike's board-mapped host time, on the striking leg's angle
    t, v = scalars(path, paths.ANGLE_STRIKES)
    expect = [h.t_board_host_s - 10.0 for tr in trials for h in tr.heel_strikes]
    np.testing.assert_allclose(t, expect, atol=1e-6)
    np.testing.assert_allclose(np.abs(v), 0.25, atol=0.01)


def test_walker_drawing_and_series_are_there(session_rrd):
    path, trials = session_rrd
    counts = row_counts(path)
    duration = 8 * 0.5 + 5 * 0.5
    for leg in (1, 2):
        assert counts[paths.leg_lines(leg)] == pytest.approx(30 * duration, abs=2)
        for entity in (paths.angle(leg), paths.length(leg), paths.length_desired(leg)):
            assert counts[entity] == pytest.approx(200 * duration, abs=2)
    assert counts[paths.HIP] == counts[paths.leg_lines(1)]
    # the counterweight is drawn only in the trial with one
    assert counts[paths.leg_counterweight(1)] == pytest.approx(30 * 4.0 + 1, abs=2)
    # one row at the session start, one per finished trial
    for entity in (paths.TALLY_BARS, paths.TALLY_INTERVALS, paths.TALLY_LABELS):
        assert counts[entity] == 3, entity
    assert counts[paths.STATUS] >= 2 + 13
    assert counts[paths.EVENTS] == sum(len(t.events) for t in trials)
    assert counts[paths.CAN_JITTER] > 0
    assert any(k.startswith(paths.CAN_RATE + "/") for k in counts)


def test_host_time_runs_on_from_trial_to_trial(tmp_path):
    """Nothing in the dashboard restarts host_time per trial or takes a trial to start at
    0: it is the samples' host time less the session's first (here 10 s; the second trial
    starts 990 s later, after the first ended)."""
    path = tmp_path / "h.rrd"
    trials = [
        synthetic_trial(1, 4, t0_host_s=10.0, frames=False),
        synthetic_trial(2, 4, t0_host_s=1000.0, frames=False),
        synthetic_trial(3, 2, t0_host_s=1003.0, frames=False),
    ]
    run_session(path, trials)
    for entity in (paths.angle(2), paths.length_desired(1)):
        ends, begins = host_time_at_trial_starts(path, entity)
        assert len(begins) == 2 and np.all(begins > ends), entity
        host, trial = sent_times(path, entity)
        assert np.all(np.diff(host) > 0), entity
        # trial k's rows sit at their own host time, on the session's clock
        np.testing.assert_allclose(host[0], 0.0, atol=1e-9)
        np.testing.assert_allclose(begins, [990.0, 993.0], atol=1e-9)
        assert trial.min() == 0.0


def test_series_values_are_the_samples_decimated(session_rrd):
    path, trials = session_rrd
    t, v = scalars(path, paths.angle(1), index="host_time")
    states = trials[0].states
    # 1 kHz samples kept one per 5 ms bin: every fifth, starting with the first
    want = np.array([s.theta1_rad for s in states[::5]])
    np.testing.assert_allclose(v[: len(want)], want)
    np.testing.assert_allclose(np.diff(t[: len(want)]), 0.005, atol=1e-9)


@pytest.mark.parametrize(("series_hz", "display_hz"), [(100.0, 10.0), (1000.0, 30.0)])
def test_decimation_rows_for_n_samples_at_1khz(tmp_path, series_hz, display_hz):
    path = tmp_path / "d.rrd"
    log = synthetic_trial(1, 4, frames=False)  # 2 s at 1 kHz: 2000 samples
    assert len(log.states) == 2000
    run_session(path, [log], series_rate_hz=series_hz, display_rate_hz=display_hz)
    counts = row_counts(path)
    assert counts[paths.angle(1)] == int(2.0 * series_hz)
    assert counts[paths.length_desired(2)] == int(2.0 * series_hz)
    assert counts[paths.leg_lines(1)] == int(2.0 * display_hz)


def test_off_is_a_cheap_no_op():
    dash = LiveDashboard(SinkSpec.off())
    log = synthetic_trial(1, 2, frames=False)
    t = time.perf_counter()
    stream_trial([dash], log, realtime=False, params=MODEL2)
    dash.flush()
    dash.close()
    assert not dash.enabled
    assert time.perf_counter() - t < 1.0
    assert not hasattr(dash, "_thread")


def test_a_failing_worker_warns_once_and_the_session_goes_on(tmp_path, monkeypatch, capsys):
    from rig.live import dashboard

    def broken(self, *a):
        raise OSError("sink gone")

    monkeypatch.setattr(dashboard.Painter, "state", broken)
    log = synthetic_trial(1, 2, frames=False)
    dash = LiveDashboard(save_spec(tmp_path / "f.rrd"))
    dash.begin_session("fail", ["model2"])
    stream_trial([dash], log, realtime=False, params=MODEL2)
    dash.flush()  # the worker fails on the first state: no raise
    assert not dash.enabled
    assert dash.stopped == "OSError: sink gone"
    t = time.perf_counter()
    stream_trial([dash], log, realtime=False, params=MODEL2)  # no-ops from now on
    dash.flush()
    dash.close()
    dash.close()
    assert time.perf_counter() - t < 1.0
    assert not dash._queue
    err = capsys.readouterr().err
    want = "dashboard stopped: OSError: sink gone; the session goes on without it"
    assert err == want + "; use --rerun serve\n"


def test_a_dead_worker_thread_or_a_failing_flush_never_raises(tmp_path, monkeypatch, capsys):
    dash = LiveDashboard(save_spec(tmp_path / "g.rrd"))
    dash._stop = True
    dash._wake.set()
    dash._thread.join(5.0)  # the worker has ended, as if it had died
    dash._stop = False
    dash.begin_session("dead", [])
    dash.flush(timeout_s=5.0)
    assert dash.stopped == "its worker thread ended" and not dash.enabled
    dash.close()
    assert capsys.readouterr().err.count("dashboard stopped:") == 1

    dash = LiveDashboard(save_spec(tmp_path / "h.rrd"))

    def refuse(**kw):
        raise RuntimeError("gRPC sink closed")

    monkeypatch.setattr(dash._rec, "flush", refuse)
    dash.flush()
    assert dash.stopped == "RuntimeError: gRPC sink closed"
    dash.close()
    assert capsys.readouterr().err.count("dashboard stopped:") == 1


def _raise(*a, **kw):
    raise RuntimeError("boom")


@pytest.mark.parametrize(
    ("target", "what"),
    [
        ("RecordingStream", "Rerun failed to start (RuntimeError: boom)"),
        ("FileSink", "cannot write {path} (RuntimeError: boom)"),
        ("RecordingStream.set_sinks", "Rerun failed to start (RuntimeError: boom)"),
        ("RecordingStream.send_blueprint", "Rerun failed to start (RuntimeError: boom)"),
        ("blueprint", "Rerun failed to start (RuntimeError: boom)"),
    ],
)
def test_rerun_failing_at_the_start_turns_the_dashboard_off_in_one_line(
    tmp_path, monkeypatch, capsys, target, what
):
    import rerun as rr

    from rig.live import blueprint

    if target == "blueprint":
        monkeypatch.setattr(blueprint, "make_blueprint", _raise)
    elif "." in target:
        cls, name = target.split(".")
        monkeypatch.setattr(getattr(rr, cls), name, _raise)
    else:
        monkeypatch.setattr(rr, target, _raise)
    path = tmp_path / "x.rrd"
    dash = LiveDashboard(save_spec(path))
    assert not dash.enabled and dash.stopped == what.format(path=path)
    stream_trial([dash], synthetic_trial(1, 2, frames=False), realtime=False, params=MODEL2)
    dash.flush()
    dash.close()
    instead = "--rerun save with another FILE.rrd, or --rerun serve"
    instead = instead if target == "FileSink" else "--rerun serve"
    want = f"dashboard off: {dash.stopped}; the session goes on without it; use {instead}"
    assert capsys.readouterr().err.splitlines() == [want]


def test_a_required_dashboard_raises_at_the_start(tmp_path, monkeypatch, capsys):
    import rerun as rr

    from rig.live.sinks import DashboardError

    monkeypatch.setattr(rr.RecordingStream, "send_blueprint", _raise)
    with pytest.raises(DashboardError) as e:
        LiveDashboard(save_spec(tmp_path / "x.rrd"), required=True)
    assert str(e.value) == "Rerun failed to start (RuntimeError: boom): use --rerun serve"
    assert capsys.readouterr().err == ""


def test_a_misuse_of_rerun_stops_the_dashboard_instead_of_warning(tmp_path, monkeypatch, capsys):
    import warnings

    from rig.live import drawing

    monkeypatch.setattr(drawing, "to_view", lambda pts: np.zeros((len(pts), 5)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RerunWarning would fail the test
        dash = LiveDashboard(save_spec(tmp_path / "m.rrd"))
        dash.begin_session("misuse", ["model2"])
        stream_trial([dash], synthetic_trial(1, 2, frames=False), realtime=False, params=MODEL2)
        dash.flush()
        dash.close()
    assert dash.stopped is not None and "ValueError" in dash.stopped
    [line] = capsys.readouterr().err.splitlines()
    assert line.startswith("dashboard stopped: ValueError: ")


def _rgb(packed: int) -> tuple[int, int, int]:
    return packed >> 24 & 255, packed >> 16 & 255, packed >> 8 & 255


def test_the_can_light_is_green_then_red_on_a_rejected_frame_and_a_missed_heartbeat(
    session_rrd,
):
    from rig.live.painter import FAULT_COLOUR, OK_COLOUR, WAITING_COLOUR

    path, _ = session_rrd
    texts = [t[0] for t in component_rows(path, paths.CAN_LIGHT_TEXT, "Points2D:labels")]
    colours = [_rgb(c[0]) for c in component_rows(path, paths.CAN_LIGHT, "Boxes2D:colors")]
    assert len(texts) == len(colours)
    lit = {WAITING_COLOUR: "waiting", OK_COLOUR: "ok", FAULT_COLOUR: "fault"}
    runs = [lit[c] for i, c in enumerate(colours) if i == 0 or c != colours[i - 1]]
    # session, trial 1 (4 s, clean), trial 2: clean until the rejected frame at 1.2 s, red
    # from then to its end (latched: the heartbeat missed at 1.5 s keeps it so)
    assert runs == ["waiting", "ok", "waiting", "ok", "fault"]
    assert texts[0] == "CAN: waiting for the first trial"
    assert texts[1] == "CAN: trial 1, waiting for frames"
    assert set(texts[2:9]) == {"CAN OK: 0 rejected, 0 heartbeats missed"}  # 4 s: 7 windows
    # the last window holds the gap: HEARTBEAT's rate, 0.9 of the DBC's, is named
    assert texts[-1] == (
        "CAN FAULT: 1 rejected (bad_crc 1), 1 heartbeat missed, off rate: rx HEARTBEAT"
    )
    # the window of the rejected frame, before the heartbeat's gap
    assert "CAN FAULT: 1 rejected (bad_crc 1), 0 heartbeats missed" in texts
    status = [r[0] for r in component_rows(path, paths.CAN_STATUS, "TextDocument:text")]
    assert status[0] == "CAN: trial 1, waiting for frames"
    assert status[1].startswith("**0 rejected**")  # trial 1's first window
    assert status[-1].startswith("**1 rejected**")
    _, rejected = scalars(path, paths.CAN_REJECTED)
    assert rejected[0] == 0.0 and rejected[-1] == 1.0


def test_can_rates_are_fractions_of_the_dbcs_with_their_limits(session_rrd):
    from rig.live import health

    path, _ = session_rrd
    names = {"rx_BOARD_STATE", "rx_LEG_ANGLES", "rx_HEARTBEAT", "tx_HOST_CMD"}
    counts = row_counts(path)
    assert {k.rsplit("/", 1)[1] for k in counts if k.startswith(paths.CAN_RATE + "/rx")} | {
        k.rsplit("/", 1)[1] for k in counts if k.startswith(paths.CAN_RATE + "/tx")
    } == names  # HEEL_STRIKE, an event frame, is in the table only
    _, beat = scalars(path, f"{paths.CAN_RATE}/rx_HEARTBEAT")
    # 20 Hz is 1; the window with the missed heartbeat, 9 periods in 0.5 s, is 0.9
    assert sorted(set(np.round(beat, 6))) == [0.9, 1.0]
    _, state = scalars(path, f"{paths.CAN_RATE}/rx_BOARD_STATE")
    np.testing.assert_allclose(state, 1.0, atol=3e-3)  # one rejected of 500: 0.998
    _, low = scalars(path, paths.CAN_RATE_LOW)
    _, high = scalars(path, paths.CAN_RATE_HIGH)
    assert set(low) == {health.RATE_LOW_FRACTION} and set(high) == {health.RATE_HIGH_FRACTION}
    assert len(low) == len(beat)
    _, jitter = scalars(path, paths.CAN_JITTER)
    # the synthetic commands leave 0-60 us late: a p99 of 0.07 ms, to the microsecond
    np.testing.assert_allclose(jitter, 0.07, atol=1e-9)


def test_tracking_error_is_desired_minus_measured_at_the_same_sample(session_rrd):
    path, trials = session_rrd
    for leg in (1, 2):
        t, err_mm = scalars(path, paths.tracking(leg))
        log = trials[0]
        want = [
            1e3 * ((c.l1_d_m - s.l1_m) if leg == 1 else (c.l2_d_m - s.l2_m))
            for s, c in zip(log.states[::5], log.commands[::5], strict=True)
        ]
        np.testing.assert_allclose(err_mm[: len(want)], want, atol=1e-9)
        np.testing.assert_allclose(t[: len(want)], [c.t_host_s - 10.0 for c in log.commands[::5]])
        assert np.abs(err_mm).max() > 0.1  # the synthetic command leads by 2 ms


def test_the_tally_chart_carries_live_wilson_intervals(session_rrd):
    from rig.stats import wilson_interval

    path, _ = session_rrd
    labels = component_rows(path, paths.TALLY_LABELS, "Points2D:labels")
    # conditions in session order (sorted labels here: model1, model2), after each trial
    assert labels == [["1: 0/0", "2: 0/0"], ["1: 0/0", "2: 1/1"], ["1: 0/1", "2: 1/1"]]
    whiskers = component_rows(path, paths.TALLY_INTERVALS, "LineStrips2D:strips")
    assert [len(w) for w in whiskers] == [0, 1, 2]
    height = 1.0  # two conditions: the chart's 100 % is 1
    for strip, (s, n) in zip(whiskers[-1], [(0, 1), (1, 1)], strict=True):
        ys = sorted(-p[1] for p in strip)  # the view's y points down
        lo, hi = wilson_interval(s, n, 0.95)
        assert ys[0] == pytest.approx(lo * height, abs=1e-6)
        assert ys[-1] == pytest.approx(hi * height, abs=1e-6)
        assert [p[0] for p in strip[2:4]] == pytest.approx([1.0 + s, 1.0 + s])  # the stem
    bars = component_rows(path, paths.TALLY_BARS, "Boxes2D:centers")
    assert [[round(c[0], 6) for c in b] for b in bars] == [[], [2.0], [2.0]]  # 0/1: no bar


def test_the_blueprint_reads_the_health_on_fixed_axes_and_keeps_legends_off_the_data():
    import rerun.blueprint as rrb

    from rig.live import blueprint

    views = {}

    def walk(c):
        for x in c.contents:
            if isinstance(x, rrb.Container):
                walk(x)
            else:
                views[str(x.origin)] = x

    walk(blueprint.make_blueprint().root_container)
    rates, jitter = views[paths.CAN_RATE], views[paths.CAN_JITTER]
    assert rates.properties["ScalarAxis"].range.as_arrow_array().to_pylist() == [[0.0, 1.3]]
    assert jitter.properties["ScalarAxis"].range.as_arrow_array().to_pylist() == [[0.0, 2.0]]
    assert "(ms)" in str(jitter.name) and "1 = nominal" in str(rates.name)
    for origin in (paths.ANGLE, paths.LENGTH, paths.TRACKING, paths.CAN_RATE, paths.CAN_JITTER):
        legend = views[origin].properties["PlotLegend"]
        assert legend.visible.as_arrow_array().to_pylist() == [False], origin
    assert {paths.TALLY, paths.TALLY_TABLE, paths.CAN_LIGHT, paths.CAN_STATUS} <= set(views)
    assert type(views[paths.TALLY]).__name__ == "Spatial2DView"
