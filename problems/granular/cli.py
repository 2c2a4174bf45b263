"""Command line: ``granular-flow run`` (one angle), ``granular-flow sweep``,
``granular-flow reference`` and ``granular-flow study`` (``study_cli.py``).

Exit status: 0 done, 1 the integration failed (partial outputs are written and
say so), 2 bad input (nothing is written).
"""
from __future__ import annotations

import argparse
import math
import re
import sys

import mol

from .command_params import input_label as _name
from .command_params import schedule_angles as _schedule_angles
from .command_params import scene_params
from .errors import InputError
from .observables import OBSERVABLE_NAMES, selected_observables
from .output_folder import path_type
from .options import check_backend_options, check_tolerances, parse_option, warn_shallow
from .params import (DEFAULT_ATOL, DEFAULT_BACKEND, DEFAULT_RTOL, DEFAULT_BED_SPACING, DEFAULT_CENTRE_SPACING, DEFAULT_DELTA, DEFAULT_EPS,
                     DEFAULT_GROWTH, DEFAULT_SPACING, DEFAULT_SURFACE_SPACING,
                     DEFAULT_WALL_SPACING, GRID_SIZES, ChannelParams, default_tolerances)
from .scene import FORMATS, SceneError, read_scene

PAPER_ANGLES = (26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15)


# InputError is defined in .errors; importing it here keeps `cli.InputError`.


def _grid(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(
            f"--grid {text!r} is malformed: expected NYxNZ, two positive integers (e.g. 19x80)")
    return int(m.group(1)), int(m.group(2))


def _depth(text: str):
    """``--depth``: a number of grain diameters, or ``auto``."""
    if text.strip().lower() == "auto":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--depth {text!r} is malformed: expected a number of d or auto") from None


def _angle_step(text: str) -> tuple[float, float]:
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*:\s*([0-9.eE+-]+)\s*", text)
    try:
        t, deg = float(m.group(1)), float(m.group(2))
    except (AttributeError, ValueError):
        raise argparse.ArgumentTypeError(
            f"--angle-step {text!r} is malformed: expected T:DEG, e.g. 200:20") from None
    return t, deg


def _add_output_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", nargs="?", default=None,
                   help="a scene file (TOML), or the name of a shipped scene (granular-flow "
                        "scenes); flags override its keys")
    p.add_argument("--observables", nargs="+", default=None, metavar="NAME",
                   help=f"observables to compute and keep (default all: {' '.join(OBSERVABLE_NAMES)}; "
                        f"Vs and Q always)")
    p.add_argument("--fields", type=_fields, default="none", metavar="none|all|T,T,...",
                   help="keep the full field V(y, z): never (default), at every output, or at "
                        "the listed times")
    p.add_argument("--formats", nargs="+", choices=FORMATS, default=list(FORMATS),
                   help="output formats beside run.json (default: csv netcdf)")
    p.add_argument("--force", action="store_true",
                   help="integrate even below the threshold tan(theta) <= mu_s (default: answer "
                        "'no flow' at once)")
    p.add_argument("--reduce", action=argparse.BooleanOptionalAction, default=True,
                   help="build the 1-D column when the walls carry no friction (default; "
                        "--no-reduce keeps the 2-D grid)")
    p.set_defaults(times=None, scene_name=None, scene_description=None)


def _fields(text: str):
    if text in ("none", "all"):
        return text
    try:
        times = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--fields {text!r} is malformed: expected none, all or times T,T,...") from None
    if any(not (math.isfinite(t) and t >= 0) for t in times):
        raise argparse.ArgumentTypeError(f"--fields {text!r}: allowed times >= 0")
    return sorted(set(times))


def _add_model_args(p: argparse.ArgumentParser) -> None:
    _add_output_args(p)
    p.add_argument("--backend", default=DEFAULT_BACKEND,
                   help=f"integrator: {', '.join(mol.METHODS)} (default {DEFAULT_BACKEND})")
    p.add_argument("--rtol", type=float, default=None,
                   help=f"relative tolerance (default {DEFAULT_RTOL:g} for ida and petsc, "
                        f"1e-6 for the others)")
    p.add_argument("--atol", type=float, default=None,
                   help=f"absolute tolerance (default {DEFAULT_ATOL:g} for ida and petsc, "
                        f"1e-10 for the others)")
    _add_scene_args(p)
    _add_solver_args(p)


def _add_scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--grid", type=_grid, default=None, metavar="NYxNZ",
                   help="a uniform grid: cells across the half channel x over the depth "
                        "(default: the graded grid below)")
    for flag, default, what in (
            ("--spacing", DEFAULT_SPACING, "cell size through the flowing layer"),
            ("--surface-spacing", DEFAULT_SURFACE_SPACING, "cell size at the free surface"),
            ("--wall-spacing", DEFAULT_WALL_SPACING, "cell size at the side wall"),
            ("--centre-spacing", DEFAULT_CENTRE_SPACING, "cell size toward the symmetry plane"),
            ("--bed-spacing", DEFAULT_BED_SPACING, "largest cell size in the static bed")):
        p.add_argument(flag, type=float, default=default, metavar="D",
                       help=f"graded grid: {what}, in d (default {default:g})")
    p.add_argument("--growth", type=float, default=DEFAULT_GROWTH, metavar="G",
                   help=f"graded grid: largest ratio of neighbouring cells (default {DEFAULT_GROWTH:g})")
    p.add_argument("--refine", type=float, default=1.0, metavar="R",
                   help="the grid R times finer (every cell size / R; a uniform --grid gets R "
                        "times the cells; default 1)")
    p.add_argument("--depth", type=_depth, default=None,
                   help="pile depth H in d, or auto: max(2 z_c + 10, 20) d from the scene "
                        "(the default)")
    p.add_argument("--width", type=float, default=19.0, help="channel width W in d (default 19)")
    p.add_argument("--t-end", type=float, default=200.0, help="final time in sqrt(d/g) (default 200)")
    p.add_argument("--delta", type=float, default=DEFAULT_DELTA,
                   help=f"yield regularisation (default {DEFAULT_DELTA:g})")
    p.add_argument("--eps", type=float, default=DEFAULT_EPS,
                   help=f"wall-friction regularisation (default {DEFAULT_EPS:g})")
    p.add_argument("--mu-s", type=float, default=None, help="static friction mu_s (default tan 20.9 deg)")
    p.add_argument("--mu-2", type=float, default=None, help="limit friction mu_2 (default tan 32.76 deg)")
    p.add_argument("--mu-w", type=float, default=None, help="wall friction mu_w (default tan 13.1 deg)")
    p.add_argument("--I0", type=float, default=None, help="mu(I) constant I0 (default 0.279)")
    p.add_argument("--phi", type=float, default=None, help="volume fraction phi (default 0.6)")
    p.add_argument("--walls", action=argparse.BooleanOptionalAction, default=True,
                   help="side walls with Coulomb friction (--no-walls: none, i.e. mu_w = 0)")
    p.add_argument("--full-channel", action=argparse.BooleanOptionalAction, default=False,
                   help="discretise the full width instead of the half channel (default half)")
    p.add_argument("--max-unknowns", type=int, default=None, metavar="N",
                   help="allow systems of up to N unknowns (default: as many as half the "
                        "physical memory holds, by an upper estimate of the linear solver's)")


def _add_solver_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dt", type=float, default=None,
                   help=f"step size in sqrt(d/g) for the fixed-step backends "
                        f"({', '.join(mol.FIXED_STEP_METHODS)}); required there")
    p.add_argument("--option", type=parse_option, action="append", default=[], metavar="KEY=VALUE",
                   help="backend option, repeatable (e.g. max_order=2)")
    p.add_argument("--form", choices=("ode", "dae"), default=None,
                   help="ode: wall-face velocities from the closure inside the RHS "
                        "(default); dae: wall-face velocities as algebraic unknowns (needs "
                        "ida or petsc)")
    p.add_argument("--petsc", default=None, metavar="OPTIONS",
                   help='PETSc options for --backend petsc, one quoted string, e.g. '
                        '"-ts_type rosw" or "-ts_type bdf -ts_bdf_order 3 -log_view"')
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_out_args(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--out", type=path_type("--out"), default=None, metavar="DIR",
                   help=f"output folder, new or empty (default: {default}, with -2, -3, ... "
                        f"if it exists)")
    p.add_argument("--overwrite", action="store_true",
                   help="let --out be a folder that holds files: the files this command "
                        "writes are replaced, every other file is kept")


def _add_cache_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache", type=path_type("--cache"), default=None, metavar="DIR",
                   help="reference cache folder (default ~/.cache/granular-mol/references)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="granular-flow",
        description="Onset of a granular surface flow in a narrow inclined channel "
                    "(mu(I) rheology, Coulomb side walls), integrated by the method of lines.")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one inclination angle")
    run.add_argument("--angle", type=float, default=None,
                     help="inclination in degrees, in (0, 90) (required without a scene)")
    _add_out_args(run, "a new folder here named after the scene, or theta_<angle>")
    run.add_argument("--angle-step", type=_angle_step, action="append", default=[],
                     metavar="T:DEG", help="at time T (sqrt(d/g)) the inclination jumps to DEG "
                                           "degrees; repeatable, increasing T")
    run.add_argument("--angle-ramp", type=_angle_step, action="append", default=[],
                     metavar="T:DEG", help="the inclination goes linearly from --angle at t = 0 "
                                           "to DEG degrees at time T, then on to the next "
                                           "T:DEG; repeatable, increasing T; not with "
                                           "--angle-step")
    run.add_argument("--stop-steady", type=float, nargs="?", const=1e-4, default=None,
                     metavar="RATE", help="stop once Vs and Q change at relative rates below "
                                          "RATE per time unit (default 1e-4) over the last "
                                          "--steady-window")
    run.add_argument("--no-stop-steady", dest="stop_steady", action="store_const", const=None,
                     help="run to t-end even if the scene says stop = \"steady\"")
    run.add_argument("--steady-window", type=float, default=20.0,
                     help="time window of --stop-steady in sqrt(d/g) (default 20)")
    run.add_argument("--target-error", type=float, default=None, metavar="E",
                     help="choose the grid and IDA's tolerance so that the error of Vs and Q "
                          "against the PDE is at most E (relative, from t = 1) by the measured "
                          "error model; the default scene at 26.1 to 32.15 deg")
    run.add_argument("--error-estimate", action="store_true",
                     help="estimate the run's error afterwards: again on the grid coarsened "
                          "by 2 and at 10 x rtol (run.json, Vs_error and Q_error in run.nc)")
    _add_model_args(run)
    sweep = sub.add_parser("sweep", help="run several angles and plot them together")
    sweep.add_argument("--angles", type=float, nargs="+", default=list(PAPER_ANGLES),
                       help="inclinations in degrees (default: the paper's seven)")
    sweep.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    _add_out_args(sweep, "a new folder sweep here")
    _add_model_args(sweep)
    ref = sub.add_parser("reference", help="compute and cache the reference solutions of a scene")
    ref.add_argument("--angle", type=float, required=True, help="inclination in degrees, in (0, 90)")
    ref.add_argument("--kind", choices=("time", "refinement", "both"), default="both",
                     help="time: same grid, CVODE rtol 1e-11 checked against 1e-10; refinement: "
                          "grid x2 both ways, delta and eps / 10 (default both)")
    _add_cache_arg(ref)
    _add_scene_args(ref)
    study = sub.add_parser("study", help="work-precision study: error against run time per method")
    study.add_argument("--angle", type=float, required=True, help="inclination in degrees, in (0, 90)")
    study.add_argument("--methods", nargs="+", default=None, metavar="METHOD",
                       help="adaptive methods (default: cvode ida petsc scipy-bdf; "
                            "petsc:OPTIONS for PETSc with options)")
    study.add_argument("--fixed", nargs="*", default=None, metavar="METHOD",
                       help="fixed-step methods (default: beuler bdf2 trbdf2 cn euler rk4)")
    study.add_argument("--tolerances", type=float, nargs="+", default=None, metavar="RTOL",
                       help="rtol ladder of the adaptive methods (default 1e-3 ... 1e-10; atol = 1e-4 rtol)")
    study.add_argument("--dts", type=float, nargs="+", default=None, metavar="DT",
                       help="step ladder of the fixed-step methods (default 0.2 0.1 0.05 0.025 0.0125)")
    study.add_argument("--grids", nargs="+", default=None, metavar="GRID",
                       help="grids to cross with the methods: xR (the scene's grid refined by R), "
                            "uniform:H (spacing H d) or NYxNZ (default: x0.5 x1 x1.4 x2)")
    study.add_argument("--repeats", type=int, default=3,
                       help="runs per setting while a run takes < 2 s; the minimum time counts (default 3)")
    _add_out_args(study, "a new folder study_theta_<angle> here")
    _add_cache_arg(study)
    study.add_argument("--quiet", action="store_true", help="no progress lines")
    _add_scene_args(study)
    budget = sub.add_parser("budget", help="error budget of a scene: time, space, "
                                           "regularisation, depth, each measured")
    budget.add_argument("--angle", type=float, required=True, help="inclination in degrees, in (0, 90)")
    _add_out_args(budget, "a new folder budget_theta_<angle> here")
    _add_cache_arg(budget)
    _add_scene_args(budget)
    rep = sub.add_parser("reproduce", help="the paper's figures and its claims about the model, "
                                           "from the model")
    _add_out_args(rep, "a new folder reproduce here")
    rep.add_argument("--quick", action="store_true",
                     help="a uniform 1 d grid (seconds) instead of the default graded grid")
    rep.add_argument("--spacing", type=float, default=None,
                     help="a uniform grid of this spacing in d (default: the graded default "
                          "grid; 1 with --quick)")
    rep.add_argument("--backend", default="ida",
                     help="adaptive integrator of the runs (default ida, on the ODE form)")
    rep.add_argument("--quiet", action="store_true", help="no progress lines")
    st = sub.add_parser("stress", help="the stiff and extreme cases on every backend")
    _add_out_args(st, "a new folder stress here")
    st.add_argument("--quick", action="store_true", help="the fast cases on coarse grids")
    st.add_argument("--cases", nargs="+", default=None, metavar="TEXT",
                    help="only cases whose name or group contains one of these")
    st.add_argument("--backends", nargs="+", default=None, metavar="METHOD",
                    help="adaptive backends (default: cvode ida petsc scipy-bdf)")
    st.add_argument("--jobs", type=int, default=1,
                    help="parallel processes (default 1, so the times do not compete)")
    st.add_argument("--quiet", action="store_true", help="no progress lines")
    sc = sub.add_parser("scenes", help="list the shipped scenes, or print one")
    sc.add_argument("name", nargs="?", default=None, help="print this scene's file")
    for p in sub.choices.values():
        p.add_argument("--debug", action="store_true",
                       help="show the Python traceback of an error (default: the message only)")
    parser.subcommands = sub.choices
    return parser


def _explicit_dests(argv: list[str]) -> set[str]:
    """The argument names the command line set itself (not by default): a
    second parse with every default suppressed."""
    parser = build_parser()
    dests = set()
    for sp in parser.subcommands.values():
        for action in sp._actions:
            action.default = argparse.SUPPRESS
            dests.add(action.dest)
    # set_defaults() values (times, scene_name, ...) are not flags: only actions count
    return set(vars(parser.parse_args(argv))) & dests


def _apply_scene(args, explicit: set[str]) -> None:
    """Fill ``args`` from the scene file where the command line said nothing;
    ``args.labels`` records where each value came from, for error messages."""
    args.labels = {}
    if args.scene is None:
        return
    try:
        scene = read_scene(args.scene)
    except SceneError as exc:
        raise InputError(str(exc)) from None
    values = dict(scene.values)
    if "plots" in values and "no_plots" not in explicit:
        args.no_plots = not values.pop("plots")
    values.pop("plots", None)
    stop, rate = values.pop("stop", None), values.pop("steady_rate", None)
    if stop is not None and "stop_steady" not in explicit:
        args.stop_steady = (rate if rate is not None else 1e-4) if stop == "steady" else None
        args.labels["stop_steady"] = scene.labels["stop"]
    if "option" in values:                       # merged key by key, flags win
        values["option"] = list({**dict(values["option"]), **dict(args.option)}.items())
        explicit = explicit - {"option"}
    for dest, value in values.items():
        if dest not in explicit:
            setattr(args, dest, value)
            args.labels[dest] = scene.labels[dest]


def _validate(args, angles) -> tuple[list[ChannelParams], dict]:
    """Every check that can fail on input, before anything is written.  An
    error names the flag, or the scene key when the value came from the scene."""
    def name(dest, flag):
        return _name(args, dest, flag)

    params = scene_params(args, angles)
    check_tolerances(args.rtol, args.atol, name)
    backend = name("backend", "--backend")
    if args.backend not in mol.METHODS:
        raise InputError(f"{backend} {args.backend!r} is unknown: allowed {', '.join(mol.METHODS)}")
    options = dict(args.option)
    if args.form == "dae" and args.backend not in ("ida", "petsc"):
        raise InputError(f"{name('form', '--form')} dae needs an implicit DAE solver: allowed "
                         f"backend ida or petsc (got {backend} {args.backend})")
    t_end = f"t-end ({args.t_end:g}, {name('t_end', '--t-end')})"
    if args.dt is not None:
        if args.backend not in mol.FIXED_STEP_METHODS:
            raise InputError(f"{name('dt', '--dt')} is allowed only with a fixed-step backend "
                             f"({', '.join(mol.FIXED_STEP_METHODS)}); {backend} {args.backend} "
                             f"chooses its own steps")
        if not (math.isfinite(args.dt) and 0 < args.dt <= args.t_end):
            raise InputError(f"{name('dt', '--dt')} = {args.dt!r} is invalid: allowed "
                             f"0 < dt <= {t_end}")
        options["dt"] = args.dt
    elif args.backend in mol.FIXED_STEP_METHODS and "dt" not in options:
        raise InputError(f"{backend} {args.backend} is a fixed-step method: --dt (or [numerics] "
                         f"dt) is required, allowed 0 < dt <= t-end")
    if args.petsc is not None:
        if args.backend != "petsc":
            raise InputError(f"{name('petsc', '--petsc')} is only for --backend petsc (got "
                             f"{backend} {args.backend})")
        options["petsc"] = args.petsc
    options = check_backend_options(args.backend, options, args.t_end, name,
                                    dt_flag=name("dt", "--dt") if args.dt is not None else None)
    rate = getattr(args, "stop_steady", None)
    if rate is not None and not (math.isfinite(rate) and 0 < rate < 1):
        raise InputError(f"{name('stop_steady', '--stop-steady')} = {rate!r} is invalid: "
                         f"allowed 0 < RATE < 1")
    window = getattr(args, "steady_window", 20.0)
    if rate is not None and not (math.isfinite(window) and 0 < window < args.t_end):
        raise InputError(f"{name('steady_window', '--steady-window')} = {window!r} is invalid: "
                         f"allowed 0 < window < {t_end}")
    if getattr(args, "angle_step", []) and getattr(args, "angle_ramp", []):
        raise InputError(f"{name('angle_step', '--angle-step')} and "
                         f"{name('angle_ramp', '--angle-ramp')}: allowed one of them (the "
                         f"inclination either jumps or ramps)")
    for dest, flag in (("angle_step", "--angle-step"), ("angle_ramp", "--angle-ramp")):
        steps = getattr(args, dest, [])
        times = [t for t, _ in steps]
        if steps and not (all(0 < t < args.t_end for t in times)
                          and all(b > a for a, b in zip(times, times[1:]))):
            raise InputError(f"{name(dest, flag)} times {times}: allowed increasing times in "
                             f"(0, {t_end})")
        for _, deg in steps:
            if not 0 < deg < 90:
                raise InputError(f"{name(dest, flag)} angle {deg!r} is invalid: allowed "
                                 f"degrees in the open interval (0, 90)")
    for dest, flag in (("times", "[output] times"), ("fields", "--fields")):
        listed = getattr(args, dest, None)
        if isinstance(listed, list) and listed and max(listed) > args.t_end:
            raise InputError(f"{name(dest, flag)} = {listed}: allowed times in [0, {t_end}]")
    try:
        selected_observables(getattr(args, "observables", None))
    except ValueError as exc:
        raise InputError(f"{name('observables', '--observables')}: {exc}") from None
    for p in params:
        warn_shallow(p, _schedule_angles(args, p.angle_deg))
    return params, options


def _attach_petsc_value(argv: list[str]) -> list[str]:
    """``--petsc "-ts_type rosw"`` -> ``--petsc=-ts_type rosw``: argparse would
    take a value that starts with '-' for an option of its own."""
    out, it = [], iter(argv)
    for arg in it:
        value = next(it, None) if arg == "--petsc" else None
        out.append(arg if value is None else f"--petsc={value}")
    return out


def _warn_unused_sizes(args) -> None:
    """A uniform grid has no graded sizes: say so (on stderr) when some were
    set, by flag or scene key."""
    if not getattr(args, "grid", None):
        return
    unused = [k for k in GRID_SIZES
              if getattr(args, k, None) not in (None, getattr(ChannelParams, k))]
    if unused:
        names = ", ".join(_name(args, k, "--" + k.replace("_", "-")) for k in unused)
        print(f"granular-flow: warning: {names} not used: {_name(args, 'grid', '--grid')} gives "
              f"a uniform grid", file=sys.stderr)


def check_inputs(args, argv: list[str]) -> tuple[list[ChannelParams], dict]:
    """The input layer of ``run`` and ``sweep``: the scene file applied under
    the flags of ``argv`` (parsed into ``args``), then every check.  Returns
    the parameters at each angle and the backend options, or raises
    :class:`InputError`; nothing is written."""
    explicit = _explicit_dests(_attach_petsc_value(argv))
    _apply_scene(args, explicit)
    _warn_unused_sizes(args)
    args.accuracy = None
    if getattr(args, "target_error", None) is not None:
        if args.command != "run":
            raise InputError(f"{_name(args, 'target_error', '--target-error')} is for run: "
                             f"allowed there only (a sweep's angles would each need a grid "
                             f"of their own)")
        if args.angle is None:
            raise InputError("--angle is required: allowed degrees in (0, 90), or a scene file "
                             "that sets [inclination] angle")
        from .accuracy_options import choose_for_target

        args.accuracy = choose_for_target(args, explicit | set(args.labels),
                                          lambda dest, flag: _name(args, dest, flag))
    rtol, atol = default_tolerances(args.backend, args.form)
    args.rtol = rtol if args.rtol is None else args.rtol
    args.atol = atol if args.atol is None else args.atol
    if args.command == "run" and args.angle is None:
        raise InputError("--angle is required: allowed degrees in (0, 90), or a scene file "
                         "that sets [inclination] angle")
    angles = [args.angle] if args.command == "run" else list(args.angles)
    if args.command == "sweep":
        if args.jobs < 1:
            raise InputError(f"--jobs = {args.jobs} is invalid: allowed an integer >= 1")
        twice = sorted({a for a in angles if angles.count(a) > 1})
        if twice:
            raise InputError(f"--angles {' '.join(f'{a!r}' for a in twice)} given twice: "
                             f"allowed distinct angles (each has a folder of its own)")
    return _validate(args, angles)


def main(argv=None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(_attach_petsc_value(argv))
    command = ["granular-flow"] + argv
    if args.command in ("reference", "study", "budget", "reproduce", "stress"):
        from . import stress_report, study_cli

        module = stress_report if args.command == "stress" else study_cli
        handler = getattr(module, f"{args.command}_command")
        try:
            return handler(args, command)
        except InputError as exc:
            parser.error(str(exc))      # exit status 2, nothing written
    if args.command == "scenes":
        return _scenes_command(args)
    try:
        params, options = check_inputs(args, argv)
    except InputError as exc:
        parser.error(str(exc))          # exit status 2, nothing written
    from .scene import resolved_scene

    settings = {"backend": args.backend, "form": args.form, "rtol": args.rtol, "atol": args.atol,
                "t_end": args.t_end, "options": options, "no_plots": args.no_plots,
                "schedule": getattr(args, "angle_step", []),
                "ramp": getattr(args, "angle_ramp", []),
                "stop_steady": (args.stop_steady, args.steady_window)
                if getattr(args, "stop_steady", None) is not None else None,
                "observables": args.observables, "fields": args.fields, "formats": args.formats,
                "force": args.force, "reduce": args.reduce, "times": args.times,
                "accuracy": args.accuracy,
                "error_estimate": bool(getattr(args, "error_estimate", False))}
    progress = not args.quiet and sys.stderr.isatty()

    def scene_of(p):
        from .runner import with_schedule_depth

        one = argparse.Namespace(**{**vars(args), "angle": p.angle_deg})
        ran = with_schedule_depth(p, settings["schedule"] or settings["ramp"])
        return {**settings, "scene": resolved_scene(one, ran)}

    from .output_folder import claim_out, folder_label
    from .run_command import exit_status_of, report_run, run_one, run_sweep

    try:
        if args.command == "sweep":
            return run_sweep(args, params, scene_of, command, progress)
        folder = claim_out(args.out, overwrite=args.overwrite,
                           default=args.scene_name or f"theta_{folder_label(args.angle)}")
    except InputError as exc:
        parser.error(str(exc))          # exit status 2, nothing written
    with folder:
        folder.clear_known()
        try:
            outcome = run_one(params[0], scene_of(params[0]), folder.path, command, progress)
        except KeyboardInterrupt as exc:
            print(f"granular-flow: aborted; outputs up to there kept in {folder.path}",
                  file=sys.stderr)
            return exit_status_of(exc)
    return report_run(folder.path, outcome)


def _scenes_command(args) -> int:
    """List the shipped scenes, or print one."""
    from .scene import shipped_scenes

    scenes = shipped_scenes()
    if args.name is not None:
        if args.name not in scenes:
            print(f"granular-flow scenes: {args.name!r} is not a shipped scene: allowed "
                  f"{', '.join(scenes)}", file=sys.stderr)
            return 2
        print(scenes[args.name].read_text(), end="")
        return 0
    print(f"{'scene':<14} {'angle':>7}  description")
    for name, path in scenes.items():
        scene = read_scene(path)
        print(f"{name:<14} {scene.values['angle']:>7g}  {scene.values.get('scene_description', '')}")
    print("\nrun one with: granular-flow run NAME [flags]; print it with: granular-flow scenes NAME")
    return 0


if __name__ == "__main__":  # pragma: no cover
    from .entry import entry

    sys.exit(entry())
