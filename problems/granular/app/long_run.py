"""What the long commands (``study``, ``stress``, ``reproduce``, ``budget``,
``sweep``) share: the estimated duration before the work starts, a progress
line per finished row, and the signals that end them early.

Signals: the first SIGINT (Ctrl-C) or SIGTERM abandons the row under way at
once (a row may take minutes); the rows finished before it are kept and
their tables written, marked as interrupted; the exit status is that of
:data:`~.run_command.EXIT_OF_SIGNAL` (130, 143).  While the tables are being
written every signal is only noted, so they are always complete."""
from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager

from .progress import Progress, announce
from .run_command import EXIT_OF_SIGNAL, SIGNAL_WORDS, Aborted

__all__ = ["Aborted", "Progress", "RowSignals", "announce", "exit_of", "interrupted_words"]


def exit_of(signum: int | None) -> int:
    """The exit status of a command ended by ``signum``."""
    return EXIT_OF_SIGNAL.get(signum, 130)


def interrupted_words(signum: int | None) -> str:
    return SIGNAL_WORDS.get(signum, "a signal")


class RowSignals:
    """SIGINT and SIGTERM while a long command runs (module docstring).
    ``received``: the first signal's number (``None``: none came)."""

    HANDLED = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self._deferring = False
        self._previous: dict = {}

    def __enter__(self) -> "RowSignals":
        if threading.current_thread() is threading.main_thread():
            for s in self.HANDLED:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        first = self.received is None
        self.received = self.received or signum
        if self._deferring:
            print(f"\ngranular-flow: {interrupted_words(signum)}: writing the tables of the "
                  f"finished rows first", file=sys.stderr, flush=True)
            return
        if first:
            print(f"\ngranular-flow: {interrupted_words(signum)}: stopping; the finished rows "
                  f"are kept", file=sys.stderr, flush=True)
        raise Aborted(signum)

    @contextmanager
    def deferred(self):
        """A block no signal interrupts (the tables being written)."""
        self._deferring = True
        try:
            yield
        finally:
            self._deferring = False

    def __exit__(self, *exc) -> bool:
        for s, previous in self._previous.items():
            signal.signal(s, previous)
        self._previous = {}
        return False
