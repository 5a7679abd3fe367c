import argparse

import pytest

from rig.live.sinks import SinkError, SinkSpec, add_arguments, from_args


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


def test_spawn_uses_this_environments_viewer_and_fails_in_one_line(monkeypatch, tmp_path):
    import sys
    from pathlib import Path

    import rerun as rr

    from rig.live import sinks

    calls = []
    monkeypatch.setattr(rr, "spawn", lambda **kw: calls.append(kw))
    sinks.spawn_viewer(rr.RecordingStream("t"), 9999)
    exe = Path(sys.executable).parent / "rerun"
    assert calls[0]["executable_path"] == (str(exe) if exe.is_file() else None)
    assert calls[0]["port"] == 9999 and calls[0]["connect"] is False

    def missing(**kw):
        raise RuntimeError('Failed to find Rerun Viewer executable at "/nowhere/rerun"')

    monkeypatch.setattr(rr, "spawn", missing)
    with pytest.raises(SinkError) as e:
        sinks.open_sinks(SinkSpec.parse([["spawn"]]), rr.RecordingStream("t"))
    text = str(e.value)
    assert "\n" not in text
    assert text.startswith("cannot start the Rerun viewer (Failed to find")
    assert text.endswith("use --rerun serve or --rerun save FILE, or put the rerun command on PATH")
