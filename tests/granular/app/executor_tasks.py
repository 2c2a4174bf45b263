"""Functions that :func:`~problems.granular.app.executor.run_all` hands to
worker processes in the tests (module-level, so that they pickle by name)."""
from __future__ import annotations

import os
from pathlib import Path


def square(x: float) -> float:
    return x * x


def ends_as_told(item: tuple):
    """``(value, how, folder)``: ``"ok"`` returns ``value * 10``; ``"die"``
    ends the worker process at once, every time; ``"die once"`` ends it the
    first time (a marker file in ``folder`` remembers) and returns the next;
    ``"raise"`` raises ValueError (the function's own failure)."""
    value, how, folder = item
    marker = Path(folder) / f"died_{value}"
    if how == "die" or (how == "die once" and not marker.exists()):
        marker.touch()
        os._exit(7)
    if how == "raise":
        raise ValueError(f"no answer for {value}")
    return value * 10
