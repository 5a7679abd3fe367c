import json
import subprocess
import sys

import pytest

from rig.cli import main


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith("rig ")


def test_sim_json_has_the_steady_gait_fields(capsys):
    assert main(["sim", "--preset", "model1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "speed_m_s",
        "restored_energy_j",
        "specific_resistance",
        "step_period_s",
        "step_length_m",
        "stable",
        "eigenvalues_abs",
        "fixed_point",
    ):
        assert key in out
    assert out["stable"] is True
    assert 0.85 < out["speed_m_s"] < 0.95


def test_sim_set_takes_paper_symbols(capsys):
    assert main(["sim", "--preset", "model1", "--set", "A=0.10", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["speed_m_s"] > 0.93


def test_sim_reports_a_failure_with_its_reason(capsys):
    assert main(["sim", "--set", "R=0.2", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["walks"] is False and out["failure"]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["sim", "--set", "bogus=1"], "unknown walker parameter 'bogus'"),
        (["sim", "--set", "A"], "needs the form name=value"),
        (["sim", "--set", "A=big"], "is not a number"),
    ],
)
def test_bad_parameters_are_one_line_usage_errors(capsys, argv, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert err.count("\n") == 1


def test_unknown_command_exits_2():
    r = subprocess.run([sys.executable, "-m", "rig.cli", "frob"], capture_output=True, text=True)
    assert r.returncode == 2
    assert "invalid choice" in r.stderr


def test_sweep_writes_csv_and_plot(tmp_path):
    rc = main(
        [
            "sweep",
            "--preset",
            "model1",
            "--theta-c",
            "1.18",
            "--m-c",
            "0.1",
            "--l6",
            "0,0.05",
            "--out",
            str(tmp_path),
            "--workers",
            "1",
        ]
    )
    assert rc == 0
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert rows[0].startswith("m_c_kg,l_6_m,theta_c_rad,walks")
    assert len(rows) == 3
    png = tmp_path / "sweep_theta_c_+1.18.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
