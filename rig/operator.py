"""The person at the rig: prompts for what only they can do, and their Ctrl-C.

Kept apart from the engine (``rig.runner``, ``rig.trial``), which only asks ``confirm``
and reads ``SigInt.count``: tests answer with ``Operator(auto=True)``.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


class Interrupted(Exception):  # noqa: N818 - a stop, not an error
    """The operator stopped the session (Ctrl-C, or q at a prompt)."""


@dataclass
class Operator:
    """Prompts for what only a person can do; ``auto`` answers them all (--yes, virtual)."""

    auto: bool
    ask: Callable[[str], str] = input
    pause: Callable[[], Any] = lambda: None
    resume: Callable[[], Any] = lambda: None

    def confirm(self, message: str) -> None:
        """Wait for Enter; Interrupted on q, end of input or Ctrl-C."""
        if self.auto:
            return
        self.pause()
        previous = None
        if threading.current_thread() is threading.main_thread():
            # at a prompt, Ctrl-C stops at once (the session's own handler only counts)
            previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            answer = self.ask(f"{message} [Enter to go on, q to stop] ")
        except (EOFError, KeyboardInterrupt):
            answer = "q"
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            self.resume()
        if answer.strip().lower() in ("q", "quit", "n", "no"):
            raise Interrupted("stopped at the operator's prompt")


class SigInt:
    """Ctrl-C while a session runs: the first is counted (the trial loop ends the trial
    and the session stops after recording it); the second calls ``on_second`` at once
    (the trial loop sets it to the board's e-stop)."""

    def __init__(self) -> None:
        self.count = 0
        self.on_second: Callable[[], None] | None = None
        self._old: Any = None

    def __enter__(self) -> SigInt:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.count += 1
        if self.count >= 2 and self.on_second is not None:
            self.on_second()

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
