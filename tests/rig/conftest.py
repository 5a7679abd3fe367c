"""Fixtures shared by the rig tests: the prediction counter, and short protocols on the
virtual robot to run through ``rig run``."""

from __future__ import annotations

from pathlib import Path

import pytest

import rig.predict as rp
from tests.rig.protocol_texts import two_conditions

#: Two trials on the virtual robot, noise off: one condition walks, the other falls.
SHORT_PROTOCOL = two_conditions(1)


@pytest.fixture
def counted(monkeypatch):
    """Count the model's Monte Carlo runs (the seeds they were given): a cache hit makes
    none, without timing anything."""
    calls = []
    real = rp.survival_many

    def spy(jobs, *args, **kwargs):
        calls.extend(job.seed for job in jobs)
        return real(jobs, *args, **kwargs)

    monkeypatch.setattr(rp, "survival_many", spy)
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
