"""The fault matrix over the real path (``tests.reliability.matrix``), as tests.

The default run has the reduced matrix, one moment per fault; the full one is ``slow``
(CI runs it too). Each cell is a ``rig run`` session through a fresh fake adapter to a
fresh virtual board; the cells selected for this run are run once, one after the other
(module fixtures), and each test asserts its cell's checks (a)-(f). What each check
means, and why these timings are not asserted in milliseconds, is in the matrix's
docstring; the exact timings are asserted on the lockstep robot
(``test_lockstep_session.py``).
"""

from __future__ import annotations

import warnings

import pytest

from tests.reliability import matrix

FULL_ONLY = [c for c in matrix.CELLS if not c.reduced]


def _selected(request, test_name: str, cells: list[matrix.Cell]) -> list[matrix.Cell]:
    """The cells whose tests this session runs (all, if the totals are asked for)."""
    items = request.session.items
    if any(i.originalname == "test_the_full_matrix_totals" for i in items):
        return cells
    names = {
        i.callspec.params["name"]
        for i in items
        if i.originalname == test_name and hasattr(i, "callspec")
    }
    return [c for c in cells if c.name in names]


def _run(request, tmp_path_factory, test_name: str, cells: list[matrix.Cell], label: str):
    chosen = _selected(request, test_name, cells)
    results = matrix.run_matrix(chosen, tmp_path_factory.mktemp(label)) if chosen else []
    request.config.stash.setdefault(matrix.RESULTS_KEY, []).extend(results)
    return {r.cell.name: r for r in results}


def _warn_if_second_run(r: matrix.CellResult) -> None:
    """A cell that passed only when run again is shown in the run's warnings summary."""
    if r.first_failure:
        warnings.warn(f"passed on its second run; the first said: {r.first_failure}", stacklevel=2)


@pytest.fixture(scope="module")
def reduced(request, tmp_path_factory) -> dict[str, matrix.CellResult]:
    return _run(request, tmp_path_factory, "test_reduced_cell", matrix.REDUCED, "reduced")


@pytest.fixture(scope="module")
def full(request, tmp_path_factory) -> dict[str, matrix.CellResult]:
    return _run(request, tmp_path_factory, "test_full_cell", FULL_ONLY, "full")


@pytest.mark.parametrize("name", [c.name for c in matrix.REDUCED])
def test_reduced_cell(name: str, reduced: dict[str, matrix.CellResult]) -> None:
    r = reduced[name]
    assert r.ok, r.summary()
    _warn_if_second_run(r)


@pytest.mark.slow
@pytest.mark.parametrize("name", [c.name for c in FULL_ONLY])
def test_full_cell(name: str, full: dict[str, matrix.CellResult]) -> None:
    r = full[name]
    assert r.ok, r.summary()
    _warn_if_second_run(r)


@pytest.mark.slow
def test_the_full_matrix_totals(reduced, full) -> None:
    """What the issue asks of the whole matrix: every cell ran, and no traceback, no
    trial without its row, no TRACK after a failure, no row lost, anywhere."""
    results = [*reduced.values(), *full.values()]
    assert {r.cell.name for r in results} == {c.name for c in matrix.CELLS}
    t = matrix.totals(results)
    zero = ("tracebacks", "trials without a row", "rows lost",
            "trials where the host kept streaming TRACK after a failure")  # fmt: skip
    assert {k: t[k] for k in zero} == dict.fromkeys(zero, 0), matrix.table(results)
