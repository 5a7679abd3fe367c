"""The one base error of the host: a failure to report in one line, with its exit status.

Every module of ``rig`` raises a subclass (ProtocolError, SessionError, RunnerError,
BackendError, SinkError, ReportError...) carrying the one line that says what went
wrong and what to do; ``rig``'s entry point prints it and exits with ``exit_status``.
The driver layer below has its own (``drivers.board_client.BoardError``), which the
runner turns into a trial's outcome, never into an exit.
"""

from __future__ import annotations

EXIT_FAILURE = 1
EXIT_USAGE = 2
"""Bad input: a command line, a protocol, a session that is not one."""
EXIT_INTERRUPTED = 130


class RigError(Exception):
    """A failure to report in one line; ``exit_status`` is the process's exit code."""

    exit_status = EXIT_FAILURE

    def __init__(self, message: str, exit_status: int | None = None) -> None:
        super().__init__(message)
        if exit_status is not None:
            self.exit_status = exit_status
