"""Checks of the command line's and the scene's values beyond what
:class:`~problems.granular.model.params.ChannelParams` checks: the tolerances'
and the regularisation's ranges, the backend options' values, the number
of fixed steps, and the warning for a depth the flow reaches.

Units: velocities in sqrt(g d), times in sqrt(d/g), lengths in d."""
from __future__ import annotations

import argparse
import ast
import math
import sys

import mol

from ..errors import InputError
from ..model.params import ChannelParams

#: Largest absolute tolerance (velocity, sqrt(g d)).  The static region
#: creeps at the scale ``delta H + eps`` (3.6e-6 at 28 deg with the default
#: regularisation), and atol must stay well below it: measured at 28 deg on
#: the default grid, atol 1e-8 gives Vs(200) within 2e-6 of atol 1e-10,
#: 1e-7 crawls (t = 0.25 after two minutes), 1e-5 gives Vs = 57 instead of
#: 2.53.
ATOL_MAX = 1e-8
#: Smallest absolute tolerance: far below the round-off of the velocities
#: (1e-16 of the flow's sqrt(g d) scale), so below it the control is purely
#: relative anyway; at 1e-300 the error weights overflow and the first step
#: fails.
ATOL_MIN = 1e-20
#: Smallest relative tolerance: below it the tolerance is under the
#: round-off of double precision relative to the solution.
RTOL_MIN = 1e-14
#: Largest final time (sqrt(d/g)).  The steady state is reached by t ~ 10^3;
#: runs to 1e12 were measured to finish on a 4x20 grid, and at 1e30 CVODE
#: fails at its first step (the output times' log-spaced set then spans 31
#: decades).
T_END_MAX = 1e9
#: Smallest final time (sqrt(d/g)): far below the flow's time scale (its
#: first outputs are at t ~ 1e-2); at 1e-300 the output times and the first
#: step fall below double precision's resolution of time.
T_END_MIN = 1e-6
#: Smallest regularisation of the yield (delta, 1/time) and of the wall
#: friction (eps, velocity).  The viscosity's derivative divides by
#: ``|gdot|_r^2 >= delta^2`` and the wall-face Newton iteration by
#: ``sqrt(V^2 + eps^2)^3 >= eps^3``; at 1e-150 these leave the range of
#: double precision (a division by zero), at 1e-100 the wall Newton no
#: longer converges; from 1e-30 they are far inside it.
DELTA_MIN = 1e-30
EPS_MIN = 1e-30


def parse_option(text: str) -> tuple[str, object]:
    """``--option KEY=VALUE``: VALUE as a Python literal (``2``, ``1e-3``,
    ``'band'``), else as the text itself; its range is checked later, per
    backend (:func:`mol.check_options`)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--option {text!r} is malformed: expected KEY=VALUE")
    key, value = text.split("=", 1)
    if not key.strip():
        raise argparse.ArgumentTypeError(f"--option {text!r} is malformed: expected KEY=VALUE "
                                         f"with a KEY")
    try:
        parsed = ast.literal_eval(value.strip())
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        parsed = value
    return key.strip(), parsed


def check_tolerances(rtol: float, atol: float, name) -> None:
    """``RTOL_MIN <= rtol < 1`` and ``ATOL_MIN <= atol <= ATOL_MAX``; ``name(dest,
    flag)`` names the input as the user gave it."""
    if not (isinstance(rtol, (int, float)) and math.isfinite(rtol) and RTOL_MIN <= rtol < 1):
        raise InputError(f"{name('rtol', '--rtol')} = {rtol!r} is invalid: allowed "
                         f"{RTOL_MIN:g} <= rtol < 1")
    if not (isinstance(atol, (int, float)) and math.isfinite(atol)
            and ATOL_MIN <= atol <= ATOL_MAX):
        raise InputError(f"{name('atol', '--atol')} = {atol!r} is invalid: allowed {ATOL_MIN:g} "
                         f"<= atol <= {ATOL_MAX:g} (sqrt(g d); well below the creep velocity "
                         f"delta H + eps of the static region)")


def check_regularisation(delta: float, eps: float, name) -> None:
    """``delta >= DELTA_MIN`` and ``eps >= EPS_MIN`` (their upper ranges and
    finiteness are ChannelParams' checks)."""
    for dest, value, low in (("delta", delta, DELTA_MIN), ("eps", eps, EPS_MIN)):
        if isinstance(value, (int, float)) and 0 < value < low:
            raise InputError(f"{name(dest, '--' + dest)} = {value!r} is invalid: allowed a "
                             f"finite number >= {low:g} (the smallest value the model's "
                             f"arithmetic resolves)")


def check_backend_options(backend: str, options: dict, t_end: float, name,
                          dt_flag: str | None = None) -> dict:
    """The backend options, range-checked and converted
    (:func:`mol.check_options`) with the channel's tuning under them
    (:func:`~.solver_tuning.tuned`), plus what depends on the run: ``dt`` and
    ``first_step`` at most ``t_end``, and a fixed-step grid of at most
    ``max_steps`` steps.  Raises :class:`InputError` naming the option
    (``dt_flag``: how ``dt`` was given, default ``--option dt``)."""
    option = name("option", "--option")
    dt_flag = dt_flag or f"{option} dt"
    from .ranks import world
    from .solver_tuning import tuned

    comm = world() if backend == "petsc" else None
    # the channel's tuning under the options given (mol's defaults are the libraries')
    options = tuned(backend, options) if backend in mol.METHODS else dict(options)
    try:
        # checked against the ranks the run will have (the partition options)
        options = mol.check_options(backend, {**options, **({"comm": comm} if comm else {})},
                                    span=t_end)
        options.pop("comm", None)
    except mol.UnknownOptionError as exc:
        flag = name("petsc", "--petsc") if "PETSc" in str(exc) else option
        raise InputError(f"{flag}: {exc}") from None
    except mol.BackendUnavailableError as exc:
        raise InputError(f"{name('backend', '--backend')} {backend}: {exc}") from None
    for key in ("dt", "first_step"):
        value = options.get(key)
        if value is not None and value > t_end:
            flag = dt_flag if key == "dt" else f"{option} first_step"
            raise InputError(f"{flag} = {value!r} is invalid: allowed "
                             f"{'0 <' if key == 'dt' else '0 <='} {key} <= t-end ({t_end:g})")
    if backend in mol.FIXED_STEP_METHODS and options.get("dt"):
        limit = options.get("max_steps", mol.backend_options(backend)["max_steps"])
        steps = t_end / options["dt"]
        if steps > limit:
            raise InputError(f"{dt_flag} = {options['dt']!r} needs {steps:.3g} steps "
                             f"to t-end ({t_end:g}): allowed dt >= t-end / max_steps = "
                             f"{t_end / limit:.3g} (max_steps = {limit}, {option} max_steps=N "
                             f"to change it)")
    return options


def warn_shallow(params: ChannelParams, angles) -> None:
    """A given depth below the flowing-depth estimate z_c runs, but the
    bottom then shapes the flow: say so on stderr."""
    if params.depth is None:
        return
    flowing = [params.with_(angle_deg=a).flowing_depth_estimate for a in angles]
    zc = max((z for z in flowing if math.isfinite(z)), default=0.0)
    if params.depth < zc:
        print(f"granular-flow: warning: the depth H = {params.depth:g} d is below the "
              f"flowing-depth estimate z_c = W (tan theta - mu_s) / mu_w = {zc:.3g} d: the "
              f"bottom then shapes the flow (the automatic depth is max(2 z_c + 10, 20))",
              file=sys.stderr)
