"""The PETSc options string of the PETSc TS backend: its parsing, the
method a run gets when it names none, the form (residual or right-hand side)
it implies, the scope of the options in PETSc's database for one solver,
and the messages for options PETSc rejects.  Nothing here imports PETSc."""
from __future__ import annotations

import itertools
import shlex

from .base import UnknownOptionError

#: What a run with no -ts_type gets: BDF, with PETSc's own defaults for it
#: (order 2, TSAdapt basic); an application that wants another order says so.
DEFAULT_METHOD = [("ts_type", "bdf")]
#: TS types that call only the right-hand side (explicit methods).
EXPLICIT_TYPES = {"euler", "rk", "ssp"}
#: Options PETSc reads from the global database, not from a solver's prefix.
GLOBAL_OPTIONS = {"log_view"}
#: The values of the backend option ``form``.
FORMS = ("auto", "implicit", "rhs")
#: Options that set the (first) time step; -ts_dt is the spelling before 3.22.
STEP_OPTIONS = {"ts_time_step", "ts_dt"}

_prefix_counter = itertools.count()


class PetscOptionError(UnknownOptionError):
    """A PETSc option that PETSc rejects or that no solver object read."""


def parse_options(text: str) -> list[tuple[str, str | None]]:
    """Split a PETSc options string into ``(name, value)`` pairs (names without
    the leading ``-``; ``value`` is ``None`` for a bare flag).

    Raises :class:`PetscOptionError` for a token that is neither.
    """
    pairs: list[tuple[str, str | None]] = []
    for token in shlex.split(text or ""):  # shlex: quoted values stay whole
        if token.startswith("-") and not _is_number(token):
            name = token.lstrip("-")
            if not name:
                raise PetscOptionError(f"PETSc options {text!r}: a lone '-' is not an option")
            pairs.append((name, None))
        elif pairs and pairs[-1][1] is None:
            pairs[-1] = (pairs[-1][0], token)
        else:
            raise PetscOptionError(f"PETSc options {text!r}: {token!r} is a value with no "
                                   f"option name before it (write -name value)")
    return pairs


def effective_options(text: str) -> list[tuple[str, str | None]]:
    """The options a run uses: the user's, after :data:`DEFAULT_METHOD`
    when they name no ``-ts_type``."""
    pairs = parse_options(text)
    if not any(name == "ts_type" for name, _ in pairs):
        pairs = DEFAULT_METHOD + pairs
    return pairs


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _ts_type(pairs) -> str:
    for name, value in pairs:
        if name == "ts_type":
            return value or ""
    return "bdf"


def resolve_form(form: str, pairs) -> str:
    """``"implicit"`` or ``"rhs"``: the option ``form`` under the TS type of
    ``pairs`` (``auto``: the right-hand side for explicit types)."""
    if form == "auto":                 # form is one of FORMS (the backend's OPTION_SPECS)
        return "rhs" if _ts_type(pairs) in EXPLICIT_TYPES else "implicit"
    return form


class OptionScope:
    """Puts the user's options into PETSc's global database under a fresh
    prefix for one solver, and takes them out again, so that one solve's
    options never leak into the next."""

    def __init__(self, PETSc, pairs) -> None:
        self.db = PETSc.Options()
        self.prefix = f"mol{next(_prefix_counter)}_"
        self.pairs = [(n, v) for n, v in pairs if n not in GLOBAL_OPTIONS]
        self.keys = [self.prefix + n for n, _ in self.pairs]

    def __enter__(self):
        for key, (_, value) in zip(self.keys, self.pairs):
            self.db.setValue(key, value)
        return self

    def unused(self) -> list[str]:
        return [f"-{n}" for key, (n, _) in zip(self.keys, self.pairs) if not self.db.used(key)]

    def __exit__(self, *exc) -> None:
        for key in self.keys:
            self.db.delValue(key)


def rejected_message(PETSc, exc, pairs) -> str:
    """What to tell the user when PETSc raised ``exc`` setting up ``pairs``:
    an unknown TS type with the known ones, else PETSc's own reason."""
    ts_type = _ts_type(pairs)
    known = sorted(v for k, v in vars(PETSc.TS.Type).items() if k.isupper() and isinstance(v, str))
    if ts_type not in known:
        return f"PETSc option -ts_type {ts_type}: not a TS type; choose one of {', '.join(known)}"
    given = " ".join("-" + n + ("" if v is None else " " + v) for n, v in pairs)
    return f"PETSc rejected the options {given!r}: {petsc_reason(exc)}"


def petsc_reason(exc) -> str:
    """PETSc's own explanation from an error, without the call traceback."""
    lines = [ln.removeprefix("[0] ").strip() for ln in str(exc).splitlines()]
    reason = [ln for ln in lines[1:] if ln and "() at " not in ln]
    return "; ".join(reason) or lines[0]


#: Options after which PETSc prints what the user asked for (a report, a
#: help text) besides those named ``*_monitor*`` and ``*view*``.
REPORTING_OPTIONS = {"info", "help", "version", "log_trace", "options_left", "log_summary"}


def asks_for_output(text: str | None) -> bool:
    """Whether a PETSc options string asks PETSc to print something: a
    monitor (``-ts_monitor``, ``-ksp_monitor_true_residual``, ...), a viewer
    (``-log_view``, ``-ksp_view``, ``-mat_view ::ascii_info``, ...) or a
    report of :data:`REPORTING_OPTIONS`.  An unparsable string asks for
    nothing (it is refused elsewhere)."""
    try:
        names = [name for name, _ in parse_options(text or "")]
    except PetscOptionError:
        return False
    return any("monitor" in n or "view" in n or n in REPORTING_OPTIONS for n in names)
