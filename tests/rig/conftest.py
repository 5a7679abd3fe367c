"""Fixtures shared by the rig tests."""

from __future__ import annotations

import pytest

import rig.predict as rp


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
