"""The virtual robot's hidden truth (``virtual: {truth: ...}``): read and checked with the
protocol, applied to the plant and the launch (not to the board's firmware or the
host), kept out of session.yaml, stored apart in virtual_truth.yaml and restored on
resume."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import yaml

from drivers.virtual.board import VirtualBoard
from drivers.virtual.lockstep import LockstepBus
from drivers.virtual.truth import TRUTH_FILE, VirtualTruth
from rig.backends import VirtualBackend
from rig.live import LiveDashboard, SinkSpec
from rig.protocol import ProtocolError, parse_protocol
from rig.runner import Operator, SessionRunner, resume_protocol
from sim_model.launch import LaunchDistribution, StepDisturbance

BASE = """
name: truth-test
robot: {{preset: model1}}
controller: {{A: 0.08, T_set: 0.55, rate_hz: 1000}}
success: {{min_steps: 3, track_length_m: 4.0, step_timeout_s: 1.0, max_steps: 4}}
conditions:
  list: [{{m_c: 0.0, label: m1}}]
repetitions: 2
seed: 5
launch: {{spread: none}}
virtual:
  length_noise_m: 0.0
  angle_noise_rad: 0.0
  rate_noise_rad_s: 0.0
{truth}
"""

TRUTH = """  truth:
    m_H: 2.2
    launch: {sigma_dtheta_1_rad_s: 0.0, sigma_theta_1_rad: 0.0, sigma_dtheta_2_rad_s: 0.0,
             mean_dtheta_1_rad_s: 0.05}
    disturbance: {sigma_dtheta_2_rad_s: 0.1}
"""


def test_truth_is_read_and_kept_out_of_the_resolved_protocol() -> None:
    p = parse_protocol(BASE.format(truth=TRUTH))
    assert p.truth == VirtualTruth(
        walker=(("m_H", 2.2),),
        launch=LaunchDistribution(0.0, 0.0, 0.0, mean_dtheta_1_rad_s=0.05),
        disturbance=StepDisturbance(0.0, 0.1),
    )
    assert "truth" not in p.resolved()["virtual"]
    assert "m_H" not in p.resolved()["robot"]
    assert parse_protocol(BASE.format(truth="")).truth.empty


@pytest.mark.parametrize(
    ("truth", "needle"),
    [
        ("  truth: {R_foot: 0.4}", "virtual.truth.R_foot: unknown key"),
        ("  truth: {A: 0.1}", "virtual.truth.A: not the robot's mechanics"),
        ("  truth: {R: -1}", "virtual.truth.R"),
        ("  truth: {launch: {mean_theta_1_rad: 2.0}}", "virtual.truth.launch.mean_theta_1_rad"),
        ("  truth: {disturbance: {sigma_dtheta_1_rad_s: -0.1}}", "disturbance.sigma_dtheta_1"),
    ],
)
def test_bad_truth_is_one_problem_with_its_line(truth: str, needle: str) -> None:
    with pytest.raises(ProtocolError) as e:
        parse_protocol(BASE.format(truth=truth), file="t.yaml")
    text = str(e.value)
    assert needle in text, text
    assert "t.yaml:" in text


def test_the_plant_has_the_truth_and_the_firmware_the_nominal_walker() -> None:
    p = parse_protocol(BASE.format(truth=TRUTH))
    params = p.params_for(p.conditions[0])
    bus = LockstepBus(channel="truth-test-board")
    try:
        board = VirtualBoard(bus, params, truth=p.truth)
    finally:
        bus.shutdown()
    assert params.m_H_kg == pytest.approx(0.56)
    assert board.plant_params.m_H_kg == pytest.approx(2.2)
    assert board.plant.params.m_H_kg == pytest.approx(2.2)
    assert board._p_ctrl[2] == pytest.approx(0.56)  # P_MH: the firmware's model is nominal
    assert board.launch_distribution.mean_dtheta_1_rad_s == 0.05


def test_a_counterweight_arm_offset_turns_every_conditions_arm() -> None:
    """``theta_c_offset`` in a truth: the plant's arms sit at each condition's theta_c
    plus the offset (what the compiled dynamics read), while the condition still says
    the angle the lab set."""
    from drivers.virtual.truth import VirtualTruth
    from sim_model.params import MODEL2, P_THC

    truth = VirtualTruth.from_doc({"theta_c_offset": 0.2})
    plant = truth.apply(MODEL2)
    assert plant.theta_c_rad == MODEL2.theta_c_rad
    assert plant.to_array()[P_THC] == pytest.approx(MODEL2.theta_c_rad + 0.2)
    assert MODEL2.to_array()[P_THC] == pytest.approx(1.18)


def _run(tmp_path: Path, text: str, name: str) -> Path:
    protocol = parse_protocol(text, file="t.yaml")
    d = tmp_path / name
    dashboard = LiveDashboard(SinkSpec.off())
    runner = SessionRunner(protocol, VirtualBackend(protocol), d, operator=Operator(auto=True),
                           dashboard=dashboard, software_version="test")  # fmt: skip
    runner.run()
    return d


def _strides(d: Path) -> list[float]:
    with open(d / "trials.csv", newline="") as f:
        return [float(r["mean_stride_m"]) for r in csv.DictReader(f)]


def test_a_session_stores_the_truth_apart_and_the_robot_walks_by_it(tmp_path: Path) -> None:
    nominal = _run(tmp_path, BASE.format(truth=""), "nominal")
    true = _run(tmp_path, BASE.format(truth=TRUTH), "truth")
    assert not (nominal / TRUTH_FILE).exists()
    stored = yaml.safe_load((true / TRUTH_FILE).read_text())
    assert stored["m_H"] == 2.2 and stored["disturbance"]["sigma_dtheta_2_rad_s"] == 0.1
    session_text = (true / "session.yaml").read_text()
    assert "m_H" not in session_text and "disturbance" not in session_text
    # the heavier hip walks with shorter strides (reading B's Model 1: 0.673 against
    # 0.909 m/s); the host and the model were told nothing of it
    s_nom, s_true = np.mean(_strides(nominal)), np.nanmean(_strides(true))
    assert s_true < s_nom - 0.02, (s_nom, s_true)
    protocol, _ = resume_protocol(true)
    assert protocol.truth == parse_protocol(BASE.format(truth=TRUTH)).truth
