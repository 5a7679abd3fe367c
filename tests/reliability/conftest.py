"""The fault matrix's table, printed after the tests that ran its cells."""

from __future__ import annotations

from tests.reliability import matrix


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    results = config.stash.get(matrix.RESULTS_KEY, [])
    if not results:
        return
    terminalreporter.section("fault matrix")
    terminalreporter.write_line(matrix.table(results))
    for k, v in matrix.totals(results).items():
        terminalreporter.write_line(f"{k}: {v}")
