"""Every check of a :class:`~.config.RunConfig` that can fail on input, in
one place, before anything is written.  An error is an :class:`InputError`
that names the scene key when the value came from the scene, else the flag.

Units: lengths in d, times in sqrt(d/g), angles in degrees."""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, replace

import mol

from .config import RunConfig
from ..errors import InputError
from ..model.observables import selected_observables
from .options import (T_END_MAX, T_END_MIN, check_backend_options, check_regularisation, check_tolerances,
                      warn_shallow)
from ..model.params import GRID_SIZES, ChannelParams, ParameterError
from .size_guard import check_size

#: ChannelParams names whose command-line flag is spelled differently.
_FLAG_OF_PARAMETER = {"ny": "grid", "nz": "grid"}
_ANGLE_REQUIRED = ("--angle is required: allowed degrees in (0, 90), or a scene file that sets "
                   "[inclination] angle")


@dataclass(frozen=True)
class Checked:
    """A checked configuration (tolerances and backend options resolved),
    the channel at each angle, and the --target-error choice (or ``None``)."""

    config: RunConfig
    params: tuple
    accuracy: object = None


def check_run(config: RunConfig, angles=None, *, sweep: bool = False) -> Checked:
    """The checks of ``run`` (``angles`` ``None``: the configuration's own
    angle) and ``sweep`` (``angles``: the sweep's)."""
    name = config.label
    warn_unused_sizes(config)
    accuracy = None
    if config.numerics.target_error is not None:
        if sweep:
            raise InputError(f"{name('target_error', '--target-error')} is for run: allowed "
                             f"there only (a sweep's angles would each need a grid of their own)")
        if config.inclination.angle is None:
            raise InputError(_ANGLE_REQUIRED)
        from .accuracy_options import choose_for_target

        accuracy = choose_for_target(config, name)
        config = config.replace(refine=accuracy.refine, rtol=accuracy.rtol, atol=accuracy.atol)
    config = replace(config, numerics=config.numerics.with_default_tolerances())
    if angles is None:
        if config.inclination.angle is None:
            raise InputError(_ANGLE_REQUIRED)
        angles = [config.inclination.angle]
    params = check_params(config, angles, sweep=sweep)
    config = replace(config, numerics=replace(config.numerics,
                                              solver_options=_check_solver(config)))
    _check_output(config)
    if config.numerics.error_estimate:
        _check_error_estimate(config, params[0], name)
    if config.numerics.initial is not None:
        if sweep:
            raise InputError(f"{name('initial', '--initial')} is for run: allowed there only")
        from .initial import load_initial

        load_initial(config, params[0], name)
    elif config.numerics.initial_time is not None:
        raise InputError(f"{name('initial_time', '--initial-time')} needs "
                         f"{name('initial', '--initial')}: allowed only with it")
    for p in params:
        warn_shallow(p, schedule_angles(config, p.angle_deg))
    return Checked(config, tuple(params), accuracy)


def _check_error_estimate(config: RunConfig, params, name) -> None:
    """``--error-estimate`` needs a grid that coarsens, an adaptive backend
    (its time part is the change at ten times the tolerance), output times
    from t = 1 (where it is reported) and a start from rest (the coarse grid
    has no stored state)."""
    import mol

    from .converged_table import ERROR_FROM

    flag = name("error_estimate", "--error-estimate")
    n = config.numerics
    if n.backend in mol.FIXED_STEP_METHODS:
        raise InputError(f"{flag}: its time part reruns at ten times the tolerance, which a "
                         f"fixed step does not have: allowed an adaptive backend (got "
                         f"{name('backend', '--backend')} {n.backend})")
    if n.initial is not None:
        raise InputError(f"{flag}: the coarser grid has no stored state to start from: "
                         f"allowed without {name('initial', '--initial')}")
    if not config.output.t_end > ERROR_FROM:
        raise InputError(f"{flag} is reported from t = {ERROR_FROM:g}: allowed with "
                         f"{name('t_end', '--t-end')} > {ERROR_FROM:g}")
    coarse = params.refined(0.5)
    # a uniform direction must halve to at least the smallest grid (2 x 3)
    if ((params.ny is not None and params.ny < ERROR_ESTIMATE_MIN_GRID[0])
            or (params.nz is not None and params.nz < ERROR_ESTIMATE_MIN_GRID[1])
            or (coarse.cells_y, coarse.cells_z) == (params.cells_y, params.cells_z)):
        raise InputError(f"{flag}: the grid ({params.cells_y}x{params.cells_z}) is too small to "
                         f"coarsen by 2: allowed a grid of at least "
                         f"{ERROR_ESTIMATE_MIN_GRID[0]} x {ERROR_ESTIMATE_MIN_GRID[1]} cells")


#: The smallest uniform grid ``--error-estimate`` takes (across x over the
#: depth): coarsened by 2 it is the smallest grid there is, 2 x 3.
ERROR_ESTIMATE_MIN_GRID = (4, 6)


def _check_solver(config: RunConfig) -> dict:
    """Tolerances, backend, form, step size, PETSc options: the backend
    options as the backend takes them (with ``dt`` and ``petsc``)."""
    name, n, t_end = config.label, config.numerics, config.output.t_end
    check_tolerances(n.rtol, n.atol, name)
    backend = name("backend", "--backend")
    if n.backend not in mol.METHODS:
        raise InputError(f"{backend} {n.backend!r} is unknown: allowed {', '.join(mol.METHODS)}")
    options = dict(n.options)
    if n.form == "dae" and n.backend not in ("ida", "petsc"):
        raise InputError(f"{name('form', '--form')} dae needs an implicit DAE solver: allowed "
                         f"backend ida or petsc (got {backend} {n.backend})")
    t_end_text = f"t-end ({t_end:g}, {name('t_end', '--t-end')})"
    if n.dt is not None:
        if "dt" in options and options["dt"] != n.dt:
            raise InputError(f"{name('dt', '--dt')} {n.dt!r} and {name('option', '--option')} "
                             f"dt={options['dt']!r} conflict: allowed one step size, given once")
        if n.backend not in mol.FIXED_STEP_METHODS:
            raise InputError(f"{name('dt', '--dt')} is allowed only with a fixed-step backend "
                             f"({', '.join(mol.FIXED_STEP_METHODS)}); {backend} {n.backend} "
                             f"chooses its own steps")
        if not (math.isfinite(n.dt) and 0 < n.dt <= t_end):
            raise InputError(f"{name('dt', '--dt')} = {n.dt!r} is invalid: allowed "
                             f"0 < dt <= {t_end_text}")
        options["dt"] = n.dt
    elif n.backend in mol.FIXED_STEP_METHODS and "dt" not in options:
        raise InputError(f"{backend} {n.backend} is a fixed-step method: --dt (or [numerics] "
                         f"dt) is required, allowed 0 < dt <= t-end")
    if n.petsc is not None:
        if "petsc" in options and options["petsc"] != n.petsc:
            raise InputError(f"{name('petsc', '--petsc')} {n.petsc!r} and "
                             f"{name('option', '--option')} petsc={options['petsc']!r} conflict: "
                             f"allowed one PETSc options string, given once")
        if n.backend != "petsc":
            raise InputError(f"{name('petsc', '--petsc')} is only for --backend petsc (got "
                             f"{backend} {n.backend})")
        options["petsc"] = n.petsc
    return check_backend_options(n.backend, options, t_end, name,
                                 dt_flag=name("dt", "--dt") if n.dt is not None else None)


def _check_output(config: RunConfig) -> None:
    """The steady stop, the inclination history, the output and field
    times, the observables."""
    name, o, inc = config.label, config.output, config.inclination
    t_end = f"t-end ({o.t_end:g}, {name('t_end', '--t-end')})"
    rate = o.stop_steady
    if rate is not None and not (math.isfinite(rate) and 0 < rate < 1):
        raise InputError(f"{name('stop_steady', '--stop-steady')} = {rate!r} is invalid: "
                         f"allowed 0 < RATE < 1")
    window = o.steady_window
    # checked without the steady stop too: a value given is never dropped
    # silently
    if not (isinstance(window, (int, float)) and math.isfinite(window) and window > 0):
        raise InputError(f"{name('steady_window', '--steady-window')} = {window!r} is invalid: "
                         f"allowed a finite window > 0 (sqrt(d/g); < {t_end} with the "
                         f"steady stop)")
    if rate is not None and not window < o.t_end:
        raise InputError(f"{name('steady_window', '--steady-window')} = {window!r} is invalid: "
                         f"allowed 0 < window < {t_end}")
    if inc.steps and inc.ramp:
        raise InputError(f"{name('angle_step', '--angle-step')} and "
                         f"{name('angle_ramp', '--angle-ramp')}: allowed one of them (the "
                         f"inclination either jumps or ramps)")
    for dest, flag, steps in (("angle_step", "--angle-step", inc.steps),
                              ("angle_ramp", "--angle-ramp", inc.ramp)):
        times = [t for t, _ in steps]
        if steps and not (all(0 < t < o.t_end for t in times)
                          and all(b > a for a, b in zip(times, times[1:]))):
            raise InputError(f"{name(dest, flag)} times {times}: allowed increasing times in "
                             f"(0, {t_end})")
        for _, deg in steps:
            if not 0 < deg < 90:
                raise InputError(f"{name(dest, flag)} angle {deg!r} is invalid: allowed "
                                 f"degrees in the open interval (0, 90)")
    for dest, flag, listed in (("times", "[output] times", o.times),
                               ("fields", "--fields", o.fields)):
        if isinstance(listed, (list, tuple)) and listed and max(listed) > o.t_end:
            raise InputError(f"{name(dest, flag)} = {list(listed)}: allowed times in "
                             f"[0, {t_end}]")
    try:
        selected_observables(o.observables)
    except ValueError as exc:
        raise InputError(f"{name('observables', '--observables')}: {exc}") from None


def check_params(config: RunConfig, angles, scale: float = 1.0,
                 sweep: bool = False) -> list[ChannelParams]:
    """The channel at each angle (refined as asked); a parameter out of range
    is an :class:`InputError` naming its input.  The run's size is checked
    here too, before anything is built (:mod:`.size_guard`; ``scale``: the
    factor on the unknowns of the largest grid the command builds)."""
    name, t_end = config.label, config.output.t_end
    if not (math.isfinite(t_end) and T_END_MIN <= t_end <= T_END_MAX):
        raise InputError(f"{name('t_end', '--t-end')} = {t_end!r} is invalid: "
                         f"allowed {T_END_MIN:g} <= t-end <= {T_END_MAX:g} (sqrt(d/g))")
    limit = config.numerics.max_unknowns
    if limit is not None and limit < 1:
        raise InputError(f"--max-unknowns = {limit} is invalid: allowed an integer >= 1")
    try:
        params = [_params(config, a) for a in angles]
    except ParameterError as exc:
        _refuse_mu_s(config, exc)
        dest = "grid" if exc.name in ("ny", "nz") else exc.name
        flag = _FLAG_OF_PARAMETER.get(exc.name, exc.name.replace("_", "-"))
        if exc.name == "angle" and sweep:
            flag = "angles"
        raise InputError(f"{name(dest, '--' + flag)}: {exc}") from None
    check_regularisation(config.numerics.delta, config.numerics.eps, name)
    for p in params:
        check_size(p, schedule_angles(config, p.angle_deg), form=config.numerics.solve_form,
                   reduce=config.numerics.reduce, scale=scale, max_unknowns=limit, labels=name)
    return params


def _refuse_mu_s(config: RunConfig, exc: ParameterError) -> None:
    """``mu_2 <= mu_s`` where only mu_s was given: an error naming mu_s and
    its own range (below mu_2), not mu_2, which the user did not set."""
    mu_s, mu_2 = config.material.mu_s, config.material.mu_2
    if exc.name != "mu_2" or "mu_s" not in config.given or "mu_2" in config.given:
        return
    if mu_2 is None:
        mu_2 = ChannelParams.__dataclass_fields__["mu_2"].default
    raise InputError(f"{config.label('mu_s', '--mu-s')}: mu_s = {mu_s!r} is invalid: allowed "
                     f"0 < mu_s < mu_2 = {mu_2:.6g}") from None


def _params(config: RunConfig, angle: float) -> ChannelParams:
    name, refine = config.label, config.numerics.refine
    if config.channel is not None:          # a program's channel, checked when it was made
        return config.channel.with_(angle_deg=angle)
    if not config.walls.present and config.walls.mu_w not in (None, 0):
        raise InputError(f"{name('mu_w', '--mu-w')} = {config.walls.mu_w!r} with "
                         f"{name('walls', '--no-walls')}: allowed mu_w = 0 or "
                         f"none (no walls, no wall friction)")
    check_fine_sizes(config)
    if not (isinstance(refine, (int, float)) and math.isfinite(refine) and 0.1 <= refine <= 64):
        raise InputError(f"{name('refine', '--refine')} = {refine!r} is invalid: "
                         f"allowed a factor in [0.1, 64]")
    params = config.channel_params(angle)
    if refine == 1:
        return params
    try:
        return params.refined(refine)
    except ParameterError as exc:
        raise InputError(f"{name('refine', '--refine')} = {refine!r} is invalid "
                         f"here: the refined grid's {exc}; allowed a factor that keeps every "
                         f"cell size in range") from None


#: The graded grid's fine sizes and the size each grows to.
FINE_SIZES = (("surface_spacing", "spacing", "at the free surface", "flowing layer's"),
              ("wall_spacing", "centre_spacing", "at the wall", "centre's"))


def check_fine_sizes(config: RunConfig) -> None:
    """A graded grid's cells grow from the fine size at the free surface (at
    the wall) to the layer's (the centre's) size: a fine size set above it
    contradicts the other and is an :class:`InputError` naming both.  A fine
    size left at its default follows a smaller coarse size (``min``)."""
    numerics = config.numerics
    if numerics.grid:
        return
    for fine, coarse, where, whose in FINE_SIZES:
        f, c = getattr(numerics, fine), getattr(numerics, coarse)
        if f in (None, getattr(ChannelParams, fine)) or not isinstance(f, (int, float)) \
                or not isinstance(c, (int, float)) or not f > c:
            continue
        flag_f = config.label(fine, "--" + fine.replace("_", "-"))
        flag_c = config.label(coarse, "--" + coarse.replace("_", "-"))
        raise InputError(f"{flag_f} = {f:g} d with {flag_c} = {c:g} d: the cell size {where} "
                         f"must not exceed the {whose}; allowed {flag_f} <= {flag_c}")


def schedule_angles(config: RunConfig, angle: float) -> list[float]:
    """The angles a run from ``angle`` passes through (the valid ones of its
    steps or ramp)."""
    changes = config.inclination.steps + config.inclination.ramp
    return [angle] + [a for _, a in changes if isinstance(a, float) and 0 < a < 90]


def warn_unused_sizes(config: RunConfig) -> None:
    """A uniform grid has no graded sizes: say so (on stderr) when some were
    set, by flag or scene key."""
    if not config.numerics.grid:
        return
    unused = [k for k in GRID_SIZES
              if getattr(config.numerics, k) not in (None, getattr(ChannelParams, k))]
    if unused:
        names = ", ".join(config.label(k, "--" + k.replace("_", "-")) for k in unused)
        print(f"granular-flow: warning: {names} not used: {config.label('grid', '--grid')} "
              f"gives a uniform grid", file=sys.stderr)
