"""Fixtures shared by the rig tests: the prediction counter, and short protocols on the
virtual robot to run through ``rig run``."""

from __future__ import annotations

from pathlib import Path

import pytest

import rig.predict as rp

#: Two trials on the virtual robot, noise off: one condition walks, the other falls.
SHORT_PROTOCOL = """
name: runner-test
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 4, track_length_m: 4.0, step_timeout_s: 1.0, max_steps: 5}
conditions:
  list:
    - {m_c: 0.05, l_6: 0.17, label: walks}
    - {m_c: 1.0, l_6: 0.3, label: falls}
repetitions: 1
order: sequential
seed: 3
launch: {spread: none}
virtual: {length_noise_m: 0.0, angle_noise_rad: 0.0, rate_noise_rad_s: 0.0}
"""


@pytest.fixture
def counted(monkeypatch):
    """Count the model's Monte Carlo runs (the seeds they were given): a cache hit makes
    none, without timing anything."""
    calls = []
    real = rp.survival

    def spy(*args, **kwargs):
        calls.append(kwargs.get("seed"))
        return real(*args, **kwargs)

    monkeypatch.setattr(rp, "survival", spy)
    return calls


@pytest.fixture
def short_protocol(tmp_path) -> Path:
    """``tmp_path/p.yaml``: SHORT_PROTOCOL, two trials of a few seconds."""
    path = tmp_path / "p.yaml"
    path.write_text(SHORT_PROTOCOL)
    return path


@pytest.fixture
def faulty_protocol(tmp_path) -> Path:
    """``tmp_path/faulty.yaml``: SHORT_PROTOCOL on a board that falls silent 0.4 s into
    every trial, each attempt repeated once: all four attempts abort."""
    path = tmp_path / "faulty.yaml"
    path.write_text(
        SHORT_PROTOCOL.replace(
            "virtual: {", "retry_aborted: 1\nfaults: {silent_at_s: 0.4}\nvirtual: {"
        )
    )
    return path
