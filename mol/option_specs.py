"""Allowed values of the backend options.

Each backend module lists, beside ``OPTIONS``, an ``OPTION_SPECS`` dict
(option name -> spec).  :func:`mol.check_options` checks every option given
against its spec before anything runs, so a value the library would reject,
truncate (``max_order=2.7`` read as 2) or misread (``max_order=None``) fails
at once with a message naming the option and what is allowed.  A spec is
called with the value and returns it converted (``max_steps=1e6`` -> the
integer 1000000); it raises :class:`ValueError` with the allowed values in
words otherwise.
"""
from __future__ import annotations

import math
import numbers


class Integer:
    """An integer in ``[low, high]`` (``high=None``: no upper bound).  An
    integral float (``1e6``) is taken as that integer; booleans are not
    integers here."""

    def __init__(self, low: int, high: int | None = None, note: str = "") -> None:
        self.low, self.high, self.note = low, high, note

    @property
    def allowed(self) -> str:
        span = f"an integer >= {self.low}" if self.high is None else \
            f"an integer in [{self.low}, {self.high}]"
        return span + (f" ({self.note})" if self.note else "")

    def __call__(self, value):
        if isinstance(value, bool):
            raise ValueError(self.allowed)
        if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral):
            if not (math.isfinite(value) and float(value).is_integer()):
                raise ValueError(self.allowed)
            value = int(value)
        if not isinstance(value, numbers.Integral):
            raise ValueError(self.allowed)
        value = int(value)
        if value < self.low or (self.high is not None and value > self.high):
            raise ValueError(self.allowed)
        return value


class Real:
    """A number with ``low <= value`` (``low < value`` if ``open_low``) and
    ``value <= high``; finite unless ``allow_inf``; ``None`` only if
    ``allow_none``."""

    def __init__(self, low: float = 0.0, *, open_low: bool = False, high: float = math.inf,
                 allow_inf: bool = False, allow_none: bool = False, note: str = "") -> None:
        self.low, self.open_low, self.high = low, open_low, high
        self.allow_inf, self.allow_none, self.note = allow_inf, allow_none, note

    @property
    def allowed(self) -> str:
        kind = "a number" if self.allow_inf else "a finite number"
        bound = f"{'>' if self.open_low else '>='} {self.low:g}"
        if math.isfinite(self.high):
            bound += f" and <= {self.high:g}"
        extra = [self.note] if self.note else []
        if self.allow_none:
            extra.append("or None")
        return f"{kind} {bound}" + (f" ({'; '.join(extra)})" if extra else "")

    def __call__(self, value):
        if value is None and self.allow_none:
            return None
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(self.allowed)
        value = float(value)
        if math.isnan(value) or (math.isinf(value) and not self.allow_inf):
            raise ValueError(self.allowed)
        if (value <= self.low if self.open_low else value < self.low) or value > self.high:
            raise ValueError(self.allowed)
        return value


class Choice:
    """One of the given strings."""

    def __init__(self, *choices: str) -> None:
        self.choices = choices

    @property
    def allowed(self) -> str:
        return "one of " + ", ".join(self.choices)

    def __call__(self, value):
        if not isinstance(value, str) or value not in self.choices:
            raise ValueError(self.allowed)
        return value


class Text:
    """Any string."""

    allowed = "a string"

    def __call__(self, value):
        if not isinstance(value, str):
            raise ValueError(self.allowed)
        return value


class Boolean:
    """``True`` or ``False`` (not 0 or 1)."""

    allowed = "True or False"

    def __call__(self, value):
        if not isinstance(value, bool):
            raise ValueError(self.allowed)
        return value


class Communicator:
    """An MPI communicator (mpi4py's or petsc4py's), or ``None``."""

    def allowed(self) -> str:
        return "an MPI communicator (mpi4py or petsc4py) or None"

    def __call__(self, value):
        if value is None or hasattr(value, "Get_size") or hasattr(value, "tompi4py"):
            return value
        raise ValueError(self.allowed())


class Ownership:
    """``None``, or two sequences of positive integers: the cells each rank
    owns along y and along z (their products' count is the number of ranks)."""

    def allowed(self) -> str:
        return "None or (cells per rank along y, cells per rank along z), positive integers"

    def __call__(self, value):
        if value is None:
            return None
        try:
            ly, lz = value
            ly, lz = tuple(int(v) for v in ly), tuple(int(v) for v in lz)
        except (TypeError, ValueError):
            raise ValueError(self.allowed()) from None
        if not ly or not lz or min(ly + lz) < 1:
            raise ValueError(self.allowed())
        return ly, lz


def checked(specs: dict, options: dict, error) -> dict:
    """``options`` with every value converted by its spec; a value out of
    range raises ``error`` naming the option, the value and what is allowed.
    An option without a spec is passed through unchanged."""
    out = {}
    for name, value in options.items():
        spec = specs.get(name)
        if spec is None:
            out[name] = value
            continue
        try:
            out[name] = spec(value)
        except ValueError as exc:
            raise error(f"option {name} = {value!r} is invalid: allowed {exc}") from None
    return out
