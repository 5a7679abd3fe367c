import argparse
import sys

import pytest

from rig.live.sinks import (
    DashboardError,
    SinkError,
    SinkSpec,
    add_arguments,
    alternatives,
    from_args,
    viewer_command,
)
from tests.rig.live.procs import descendants, free_port, use_fake_viewer


def parse(argv, default="off"):
    ap = argparse.ArgumentParser()
    add_arguments(ap, default=default)
    ap.add_argument("paths", nargs="*")
    return from_args(ap.parse_args(argv))


def test_default_is_off_and_off_is_disabled():
    assert not parse([]).enabled
    assert not parse(["--rerun", "off"]).enabled
    assert parse([], default="spawn").sinks[0].kind == "spawn"


def test_serve_defaults_to_loopback():
    spec = parse(["--rerun", "serve"])
    assert spec.serve_address == ("127.0.0.1", 9876)
    assert spec.serve_url == "rerun+http://127.0.0.1:9876/proxy"
    assert parse(["--rerun", "serve", "9000"]).serve_address == ("127.0.0.1", 9000)
    assert parse(["--rerun", "serve=0.0.0.0:9001"]).serve_address == ("0.0.0.0", 9001)


def test_save_combines_with_a_live_sink():
    spec = parse(["--rerun", "serve", "--rerun-save", "out/a.rrd"])
    assert [s.kind for s in spec.sinks] == ["serve", "save"]
    assert str(spec.save_path) == "out/a.rrd"
    spec = parse(
        ["--rerun", "connect", "rerun+http://10.0.0.2:9876/proxy", "--rerun", "save", "x.rrd"]
    )
    assert [s.kind for s in spec.sinks] == ["connect", "save"]
    assert spec.sinks[0].arg == "rerun+http://10.0.0.2:9876/proxy"
    assert [s.kind for s in parse(["--rerun-save", "x.rrd"]).sinks] == ["save"]


def test_equals_form_leaves_positionals_alone():
    ap = argparse.ArgumentParser()
    add_arguments(ap)
    ap.add_argument("paths", nargs="*")
    args = ap.parse_args(["--rerun", "save=x.rrd", "--", "trial.mcap"])
    assert from_args(args).save_path.name == "x.rrd"
    assert args.paths == ["trial.mcap"]


@pytest.mark.parametrize(
    "values",
    [
        [["bogus"]],
        [["connect"]],
        [["save"]],
        [["off"], ["serve"]],
        [["serve"], ["serve"]],
        [["serve", "host:notaport"]],
        [["spawn", "x"]],
        [["spawn", "127.0.0.1:0"]],
        [["connect", "localhost:9876"]],
        [["save", "a", "b"]],
    ],
)
def test_bad_values_say_what_to_type(values):
    with pytest.raises(SinkError, match="--rerun"):
        SinkSpec.parse(values)


def test_web_port_needs_serve():
    with pytest.raises(SinkError, match="needs --rerun serve"):
        SinkSpec.parse([["save", "x.rrd"]], web_port=9090)


def test_a_serve_port_in_use_is_a_sink_error():
    import socket

    from rig.live.sinks import check_free

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        msg = f"port {port} on 127.0.0.1 is in use: pick another with --rerun serve 127.0.0.1:PORT"
        with pytest.raises(SinkError) as e:
            check_free("127.0.0.1", port)
        assert str(e.value) == msg
        # and before the dashboard starts anything
        from rig.live.dashboard import LiveDashboard

        with pytest.raises(SinkError, match=f"port {port} on 127.0.0.1 is in use"):
            LiveDashboard(SinkSpec.parse([["serve", f"127.0.0.1:{port}"]]))
    check_free("127.0.0.1", port)  # free again


def test_spawn_defaults_to_loopback_and_takes_an_address():
    assert parse(["--rerun", "spawn"]).spawn_address == ("127.0.0.1", 9876)
    assert parse(["--rerun", "spawn", "9000"]).spawn_address == ("127.0.0.1", 9000)
    assert parse(["--rerun", "spawn=0.0.0.0:9001"]).spawn_address == ("0.0.0.0", 9001)


def test_the_spawned_viewer_binds_loopback_and_its_output_stays_out(monkeypatch, tmp_path, capfd):
    import rerun as rr

    from rig.live import sinks

    argv = use_fake_viewer(monkeypatch, tmp_path)
    port = free_port()
    out = sinks.open_sinks(SinkSpec.parse([["spawn", str(port)]]), rr)
    try:
        args = argv.read_text().splitlines()
        assert args[:4] == ["--bind", "127.0.0.1", "--port", str(port)]
        assert sinks.listening("127.0.0.1", port)
        [child] = out.children
        assert child.keep and child.proc.poll() is None
    finally:
        out.close(keep_viewer=False)
    assert child.proc.returncode is not None and not descendants()
    assert "rust log line" not in capfd.readouterr().err  # its stderr never reaches ours


def test_a_named_spawn_address_is_bound_and_streamed_to_on_loopback(monkeypatch, tmp_path):
    import rerun as rr

    from rig.live import sinks

    argv = use_fake_viewer(monkeypatch, tmp_path)
    port = free_port()
    streamed = []
    monkeypatch.setattr(rr, "GrpcSink", lambda url: streamed.append(url) or object())
    out = sinks.open_sinks(SinkSpec.parse([["spawn", f"0.0.0.0:{port}"]]), rr)
    out.close(keep_viewer=False)
    assert argv.read_text().splitlines()[:4] == ["--bind", "0.0.0.0", "--port", str(port)]
    assert streamed == [f"rerun+http://127.0.0.1:{port}/proxy"]


def test_the_viewer_command_line_binds_the_given_host():
    cmd = viewer_command("/x/rerun", "127.0.0.1", 9876)
    assert cmd[0] == "/x/rerun"
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    assert cmd[cmd.index("--port") + 1] == "9876"


def test_no_display_fails_in_one_line_before_starting_anything(monkeypatch):
    from rig.live import sinks

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")

    def started(*a, **kw):
        raise AssertionError("a viewer was started")

    monkeypatch.setattr(sinks, "_start_child", started)
    with pytest.raises(DashboardError) as e:
        sinks.spawn_viewer("127.0.0.1", free_port())
    assert str(e.value) == (
        "cannot start the Rerun viewer (no display: DISPLAY and WAYLAND_DISPLAY are unset): "
        "use --rerun serve or --rerun save FILE.rrd"
    )
    with pytest.raises(DashboardError):
        sinks.preflight(SinkSpec.parse([["spawn"]]))
    sinks.preflight(SinkSpec.parse([["save", "x.rrd"]]))  # nothing to display: no check


def test_a_viewer_that_exits_at_once_fails_with_its_last_line(monkeypatch, tmp_path, capfd):
    from rig.live import sinks

    use_fake_viewer(monkeypatch, tmp_path, mode="exit")
    with pytest.raises(DashboardError) as e:
        sinks.spawn_viewer("127.0.0.1", free_port())
    assert str(e.value) == (
        "cannot start the Rerun viewer (the Rerun viewer exited with status 1: Error: Failed "
        "to open connection to X server): use --rerun serve or --rerun save FILE.rrd"
    )
    assert not descendants()
    assert "rust log line" not in capfd.readouterr().err


def test_no_rerun_command_fails_in_one_line(monkeypatch):
    from rig.live import sinks

    monkeypatch.setenv("DISPLAY", ":fake")
    monkeypatch.setattr(sinks, "viewer_executable", lambda: None)
    with pytest.raises(DashboardError, match="no rerun command next to this Python or on PATH"):
        sinks.spawn_viewer("127.0.0.1", free_port())


def test_a_web_port_in_use_and_a_directory_to_save_to_are_sink_errors(tmp_path):
    import socket

    from rig.live.sinks import check_sinks

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        spec = SinkSpec.parse([["serve", f"127.0.0.1:{free_port()}"]], web_port=port)
        with pytest.raises(SinkError, match=f"port {port} on 127.0.0.1 is in use: pick another"):
            check_sinks(spec)
    with pytest.raises(SinkError, match="is a directory"):
        check_sinks(SinkSpec.parse([["save", str(tmp_path)]]))
    with pytest.raises(SinkError, match="--rerun spawn and --rerun serve both use port 9876"):
        check_sinks(SinkSpec.parse([["spawn"], ["serve"]]))


def test_a_connect_url_must_be_a_rerun_url():
    with pytest.raises(SinkError, match="expected rerun\\+http://HOST:PORT/proxy"):
        SinkSpec.parse([["connect", "http://127.0.0.1:9876"]])
    spec = SinkSpec.parse([["connect", "rerun+http://10.0.0.2:9876/proxy"]])
    assert spec.sinks[0].arg == "rerun+http://10.0.0.2:9876/proxy"


def test_alternatives_name_the_local_sinks_not_in_use():
    assert alternatives(SinkSpec.parse([["spawn"]])) == "--rerun serve or --rerun save FILE.rrd"
    assert alternatives(SinkSpec.parse([["serve"]])) == "--rerun save FILE.rrd"
    assert alternatives(SinkSpec.parse([["save", "a.rrd"]])) == "--rerun serve"
    assert alternatives(SinkSpec.parse([["serve"], ["save", "a.rrd"]])) == "--rerun off"
