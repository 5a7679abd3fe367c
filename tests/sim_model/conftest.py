"""Shared, session-scoped walks for the physics-law tests.

The walks are computed once per test session (a step of the fast path takes a
few milliseconds once numba's on-disk cache is warm). They do not depend on
``sim_model.gait``: the near-periodic states come from plain forward walking,
which converges onto the limit cycle (period about 0.4825 s for MODEL1).
"""

from __future__ import annotations

import pytest

from sim_model.hybrid import GaitState, SimResult, simulate
from sim_model.params import MODEL1, MODEL2

#: A walking start for MODEL1: it converges onto the limit cycle.
MODEL1_GUESS = GaitState(-0.43, 0.415, 0.42, 2.0, 0.5, 0.48)

#: Steps walked to approach the limit cycle (transients decay ~10x every ~10 steps).
N_SETTLE = 40


def _walk(params, start: GaitState, n_steps: int) -> SimResult:
    result = simulate(params, start, n_steps)
    assert result.failure is None, (
        f"the reference walk failed ({result.failure}) after {result.n_steps} steps"
    )
    assert result.final is not None
    return result


@pytest.fixture(scope="session")
def model1_walk() -> SimResult:
    """MODEL1 walked N_SETTLE steps from the guess (includes the transient)."""
    return _walk(MODEL1, MODEL1_GUESS, N_SETTLE)


@pytest.fixture(scope="session")
def model1_state(model1_walk: SimResult) -> GaitState:
    """A near-periodic post-impact state of MODEL1."""
    return model1_walk.final


@pytest.fixture(scope="session")
def model1_steady_walk(model1_state: GaitState) -> SimResult:
    """N_SETTLE more MODEL1 steps from ``model1_state`` (80 in all): on the cycle to ~1e-9."""
    return _walk(MODEL1, model1_state, N_SETTLE)


@pytest.fixture(scope="session")
def model2_walk(model1_state: GaitState) -> SimResult:
    """MODEL2 (m_c = 0.05 kg) walked N_SETTLE steps from the MODEL1 cycle."""
    return _walk(MODEL2, model1_state, N_SETTLE)


@pytest.fixture(scope="session")
def model2_state(model2_walk: SimResult) -> GaitState:
    """A near-periodic post-impact state of MODEL2."""
    return model2_walk.final
