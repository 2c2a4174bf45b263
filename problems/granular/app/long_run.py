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
import time
from contextlib import contextmanager

from .cost_model import Estimate, duration
from .run_command import EXIT_OF_SIGNAL, SIGNAL_WORDS, Aborted

__all__ = ["Aborted", "Progress", "RowSignals", "announce", "exit_of", "interrupted_words"]


def announce(command: str, estimate: Estimate) -> None:
    """The estimate line on stderr, before the work starts."""
    print(estimate.line(command), file=sys.stderr, flush=True)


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


class Progress:
    """One line per finished row on stderr: ``row 3/12 ...: elapsed 40 s,
    about 2.1 min left``.  ``estimates``: each row's estimated seconds, in
    the order they run; what is left is their remaining sum scaled by how
    the finished rows compared with their estimates.  ``quiet``: no lines."""

    def __init__(self, estimates, quiet: bool = False, what: str = "row") -> None:
        self.estimates = [max(float(e), 1e-3) for e in estimates]
        self.quiet = quiet
        self.what = what
        self.done = 0
        self.start = self.rows_start = time.perf_counter()
        self._lock = threading.Lock()

    def begin(self) -> None:
        """The rows start now (what came before, references and the like,
        does not count in the rows' measured/estimated ratio)."""
        self.rows_start = time.perf_counter()

    @property
    def total(self) -> int:
        return len(self.estimates)

    def remaining(self, elapsed: float) -> float:
        """Estimated seconds left after ``self.done`` rows took ``elapsed`` seconds."""
        done = sum(self.estimates[:self.done])
        left = sum(self.estimates[self.done:])
        # the finished rows' measured/estimated ratio, kept within a factor 10
        ratio = min(max(elapsed / done, 0.1), 10.0) if done > 0 and elapsed > 0 else 1.0
        return left * ratio

    def step(self, label: str) -> None:
        with self._lock:
            self.done += 1
            if self.quiet:
                return
            now = time.perf_counter()
            elapsed, left = now - self.start, self.remaining(now - self.rows_start)
            print(f"  {self.what} {self.done}/{self.total} {label}: elapsed {duration(elapsed)}, "
                  f"about {duration(left) if self.done < self.total else '0 s'} left",
                  file=sys.stderr, flush=True)
