"""The command line's arguments: the parser of every subcommand, and the
flags a command line actually gave as a :class:`~.config.RunConfig`.

Every flag that a scene key can also set defaults to ``None``, so that
"given" is "not None" and a scene fills exactly the rest.  Units as in the
help texts: lengths in d, times in sqrt(d/g), angles in degrees."""
from __future__ import annotations

import argparse
import math
import re

import mol

from ..app.config import FIELD_OF, RunConfig, from_inputs
from ..errors import InputError
from ..model.observables import OBSERVABLE_NAMES
from ..app.options import parse_option
from ..app.output_folder import path_type
from ..model.params import (DEFAULT_BED_SPACING, DEFAULT_CENTRE_SPACING, DEFAULT_DELTA,
                            DEFAULT_EPS, DEFAULT_GROWTH, DEFAULT_SPACING, DEFAULT_SURFACE_SPACING,
                            DEFAULT_WALL_SPACING)
from ..app.solver_tuning import DEFAULT_ATOL, DEFAULT_BACKEND, DEFAULT_RTOL
from ..app.config import FORMATS
from ..app.scene import SceneError, read_scene

#: ``--depth auto``: given, and automatic (``None`` would read as not given).
AUTO = "auto"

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
        return AUTO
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


#: The help sections of the scene's flags, in the order ``--help`` shows them.
GROUP_TITLES = {"inclination": "inclination", "model": "model (channel and material)",
                "numerics": "numerics (grid, regularisation, integrator)",
                "output": "output"}
GROUP_OF = {
    **{f: "inclination" for f in ("--angle", "--angles", "--angle-step", "--angle-ramp")},
    **{f: "model" for f in ("--depth", "--width", "--mu-s", "--mu-2", "--mu-w", "--I0",
                            "--phi", "--walls", "--full-channel")},
    **{f: "numerics" for f in ("--backend", "--rtol", "--atol", "--grid", "--spacing",
                               "--surface-spacing", "--wall-spacing", "--centre-spacing",
                               "--bed-spacing", "--growth", "--refine", "--delta", "--eps",
                               "--dt", "--option", "--form", "--petsc", "--max-unknowns",
                               "--reduce", "--force", "--target-error", "--error-estimate",
                               "--initial", "--initial-time")},
    **{f: "output" for f in ("--t-end", "--observables", "--fields", "--formats", "--no-plots",
                             "--log-time", "--plot-format", "--plots",
                             "--quiet", "--out", "--overwrite", "--stop-steady",
                             "--no-stop-steady", "--steady-window", "--jobs", "--executor")},
}


class _Grouped:
    """A parser whose flags go into the help sections of :data:`GROUP_OF`
    (the others into the parser's own), so that ``--help`` reads by topic."""

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser
        self.groups = {name: parser.add_argument_group(title)
                       for name, title in GROUP_TITLES.items()}

    def add_argument(self, *flags, **kwargs):
        name = GROUP_OF.get(flags[0]) if flags else None
        target = self.groups[name] if name else self.parser
        return target.add_argument(*flags, **kwargs)

    def set_defaults(self, **kwargs) -> None:
        self.parser.set_defaults(**kwargs)


def _add_output_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", nargs="?", default=None,
                   help="a scene file (TOML), or the name of a shipped scene (granular-flow "
                        "scenes); flags override its keys")
    p.add_argument("--observables", nargs="+", default=None, metavar="NAME",
                   help=f"observables to compute and keep (default all: {' '.join(OBSERVABLE_NAMES)}; "
                        f"Vs and Q always)")
    p.add_argument("--fields", type=_fields, default=None, metavar="none|all|T,T,...",
                   help="keep the full field V(y, z): never (default), at every output, or at "
                        "the listed times")
    p.add_argument("--formats", nargs="+", choices=FORMATS, default=None,
                   help="output formats beside run.json (default: csv netcdf)")
    p.add_argument("--force", action="store_true", default=None,
                   help="integrate even below the threshold tan(theta) <= mu_s (default: answer "
                        "'no flow' at once)")
    p.add_argument("--reduce", action=argparse.BooleanOptionalAction, default=None,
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
    p.add_argument("--backend", default=None,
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
        p.add_argument(flag, type=float, default=None, metavar="D",
                       help=f"graded grid: {what}, in d (default {default:g})")
    p.add_argument("--growth", type=float, default=None, metavar="G",
                   help=f"graded grid: largest ratio of neighbouring cells (default {DEFAULT_GROWTH:g})")
    p.add_argument("--refine", type=float, default=None, metavar="R",
                   help="the grid R times finer (every cell size / R; a uniform --grid gets R "
                        "times the cells; default 1)")
    p.add_argument("--depth", type=_depth, default=None,
                   help="pile depth H in d, or auto: max(2 z_c + 10, 20) d from the scene "
                        "(the default)")
    p.add_argument("--width", type=float, default=None, help="channel width W in d (default 19)")
    p.add_argument("--t-end", type=float, default=None, help="final time in sqrt(d/g) (default 200)")
    p.add_argument("--delta", type=float, default=None,
                   help=f"yield regularisation (default {DEFAULT_DELTA:g})")
    p.add_argument("--eps", type=float, default=None,
                   help=f"wall-friction regularisation (default {DEFAULT_EPS:g})")
    p.add_argument("--mu-s", type=float, default=None, help="static friction mu_s (default tan 20.9 deg)")
    p.add_argument("--mu-2", type=float, default=None, help="limit friction mu_2 (default tan 32.76 deg)")
    p.add_argument("--mu-w", type=float, default=None, help="wall friction mu_w (default tan 13.1 deg)")
    p.add_argument("--I0", type=float, default=None, help="mu(I) constant I0 (default 0.279)")
    p.add_argument("--phi", type=float, default=None, help="volume fraction phi (default 0.6)")
    p.add_argument("--walls", action=argparse.BooleanOptionalAction, default=None,
                   help="side walls with Coulomb friction (--no-walls: none, i.e. mu_w = 0)")
    p.add_argument("--full-channel", action=argparse.BooleanOptionalAction, default=None,
                   help="discretise the full width instead of the half channel (default half)")
    p.add_argument("--max-unknowns", type=int, default=None, metavar="N",
                   help="allow systems of up to N unknowns (default: as many as half the "
                        "physical memory holds, at most 300,000 unknowns per process)")


def _add_solver_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dt", type=float, default=None,
                   help=f"step size in sqrt(d/g) for the fixed-step backends "
                        f"({', '.join(mol.FIXED_STEP_METHODS)}); required there")
    p.add_argument("--option", type=parse_option, action="append", default=None, metavar="KEY=VALUE",
                   help="backend option, repeatable (e.g. max_order=2)")
    p.add_argument("--form", choices=("ode", "dae"), default=None,
                   help="ode: wall-face velocities from the closure inside the RHS "
                        "(default); dae: wall-face velocities as algebraic unknowns (needs "
                        "ida or petsc)")
    p.add_argument("--petsc", default=None, metavar="OPTIONS",
                   help='PETSc options for --backend petsc, one quoted string, e.g. '
                        '"-ts_type rosw" or "-ts_type bdf -ts_bdf_order 3 -log_view"')
    p.add_argument("--no-plots", action="store_true", default=None, help="skip the figures")
    p.add_argument("--plots", dest="figures", choices=("summary", "all"), default=None,
                   help="which figures: summary (default: Vs, Q, h and lambda in one figure) "
                        "or all (also one per observable and the wall profiles)")
    p.add_argument("--log-time", action=argparse.BooleanOptionalAction, default=None,
                   help="the figures' time axis logarithmic (default: on; the onset from rest "
                        "is where the dynamics are)")
    p.add_argument("--plot-format", choices=("png", "pdf", "svg"), default=None,
                   help="the figures' file format (default png)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_out_args(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--out", type=path_type("--out"), default=None, metavar="DIR",
                   help=f"output folder, new or empty (default: {default}, with -2, -3, ... "
                        f"if it exists)")
    p.add_argument("--overwrite", action="store_true",
                   help="let --out be a folder that holds files: the files this command "
                        "writes are replaced, every other file is kept")


def add_executor_arg(p) -> None:
    """``--executor SPEC``: where a command's independent runs go
    (:mod:`~problems.granular.app.executor`)."""
    p.add_argument("--executor", default=None, metavar="SPEC",
                   help="where the runs go: local:N (N processes here; default local with "
                        "--jobs), dask:ADDRESS (a dask.distributed scheduler, e.g. "
                        "dask:tcp://host:8786) or mpi (under mpiexec -n N python -m "
                        "mpi4py.futures -m problems.granular.cli ...)")


def _add_cache_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache", type=path_type("--cache"), default=None, metavar="DIR",
                   help="reference cache folder (default ~/.cache/granular-mol/references)")


#: A negative number in any form float() reads: ``-1``, ``-.5``, ``-1e-3``,
#: ``-inf``, ``-nan``.  argparse's own pattern knows only the first two and
#: takes the others for unknown flags, so ``--angle -inf`` would be "expected
#: one argument" instead of the angle's range error.
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$",
                             re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """An argument parser that reads every negative number as a value and
    reports an error in two lines, the message and where the help is,
    instead of the whole usage (its subcommands' parsers are of this class
    too)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message: str):
        """``PROG: error: MESSAGE`` and ``see PROG --help`` on stderr, exit 2."""
        message = " ".join(str(message).split("\n"))
        self.exit(2, f"{self.prog}: error: {message}\nsee {self.prog} --help\n")


def _add_ensemble_parser(sub) -> None:
    """The ``ensemble`` subcommand's flags (the run's model and numerics
    flags, the sample's, the executor's)."""
    from ..app.ensemble_design import DESIGNS, PARAMETERS

    ens = _Grouped(sub.add_parser("ensemble", help="many runs over a sample of mu_w, mu_s, "
                                                   "mu_2, I0 and the angle, with sensitivities"))
    ens.add_argument("--vary", action="append", default=None, metavar="NAME=LOW:HIGH",
                     help=f"a parameter that varies between two bounds, repeatable; NAME one of "
                          f"{', '.join(PARAMETERS)} (each within the range run allows)")
    ens.add_argument("--design", choices=DESIGNS, default="lhs",
                     help="lhs: a Latin hypercube of --samples members (default); random: "
                          "--samples uniform members; grid: --levels values per parameter")
    ens.add_argument("--samples", type=int, default=16, metavar="N",
                     help="members of lhs and random (default 16)")
    ens.add_argument("--levels", type=int, default=3, metavar="N",
                     help="values per parameter of grid, from LOW to HIGH (default 3)")
    ens.add_argument("--seed", type=int, default=0, help="seed of lhs and random (default 0)")
    ens.add_argument("--angle", type=float, default=None,
                     help="inclination in degrees, in (0, 90), when it does not vary")
    ens.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    add_executor_arg(ens)
    _add_out_args(ens, "a new folder ensemble here")
    ens.add_argument("--resume", action="store_true",
                     help="continue the ensemble in --out DIR (the same design and "
                          "settings): its finished members are kept, the interrupted, not "
                          "run and lost ones run again, then its table is written anew")
    ens.add_argument("--rerun-failed", action="store_true",
                     help="with --resume: run again the members whose run failed by itself "
                          "too (kept failed otherwise)")
    _add_model_args(ens)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="granular-flow",
        description="Onset of a granular surface flow in a narrow inclined channel "
                    "(mu(I) rheology, Coulomb side walls), integrated by the method of lines.")
    from problems import __version__

    parser.add_argument("--version", action="version", version=f"granular-flow {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    run = _Grouped(sub.add_parser("run", help="run one inclination angle"))
    run.add_argument("--angle", type=float, default=None,
                     help="inclination in degrees, in (0, 90) (required without a scene)")
    _add_out_args(run, "a new folder here named after the scene, or theta_<angle>")
    run.add_argument("--angle-step", type=_angle_step, action="append", default=None,
                     metavar="T:DEG", help="at time T (sqrt(d/g)) the inclination jumps to DEG "
                                           "degrees; repeatable, increasing T")
    run.add_argument("--angle-ramp", type=_angle_step, action="append", default=None,
                     metavar="T:DEG", help="the inclination goes linearly from --angle at t = 0 "
                                           "to DEG degrees at time T, then on to the next "
                                           "T:DEG; repeatable, increasing T; not with "
                                           "--angle-step")
    run.add_argument("--stop-steady", type=float, nargs="?", const=1e-4, default=None,
                     metavar="RATE", help="stop once Vs and Q change at relative rates below "
                                          "RATE per time unit (default 1e-4) over the last "
                                          "--steady-window")
    run.add_argument("--no-stop-steady", dest="stop_steady", action="store_const", const=False,
                     help="run to t-end even if the scene says stop = \"steady\"")
    run.add_argument("--steady-window", type=float, default=None,
                     help="time window of --stop-steady in sqrt(d/g) (default 20)")
    run.add_argument("--target-error", type=float, default=None, metavar="E",
                     help="choose the grid and IDA's tolerance so that the error of Vs and Q "
                          "against the PDE is at most E (relative, from t = 1) by the measured "
                          "error model; the default scene at 26.1 to 32.15 deg")
    run.add_argument("--initial", default=None, metavar="RUN",
                     help="start from the field another run stored (a run folder or its "
                          "run.nc, made with --fields), at its last stored time or "
                          "--initial-time; remapped onto this run's grid if it differs")
    run.add_argument("--initial-time", type=float, default=None, metavar="T",
                     help="the stored field time --initial starts from (default the last)")
    run.add_argument("--error-estimate", action="store_true", default=None,
                     help="bracket the run's error afterwards: again on the grid coarsened "
                          "by 2 and by 4 and at 10 x rtol (run.json; Vs_error, Q_error and "
                          "their _low, _high in run.nc)")
    _add_model_args(run)
    sweep = _Grouped(sub.add_parser("sweep", help="run several angles and plot them together"))
    sweep.add_argument("--angles", type=float, nargs="+", default=list(PAPER_ANGLES),
                       help="inclinations in degrees (default: the paper's seven)")
    sweep.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    add_executor_arg(sweep)
    _add_out_args(sweep, "a new folder sweep here")
    _add_model_args(sweep)
    _add_ensemble_parser(sub)
    ref = sub.add_parser("reference", help="compute and cache the reference solutions of a scene")
    ref.add_argument("--angle", type=float, required=True, help="inclination in degrees, in (0, 90)")
    ref.add_argument("--kind", choices=("time", "refinement", "both"), default="both",
                     help="time: same grid, CVODE rtol 1e-11 checked against 1e-10; refinement: "
                          "grid x2 both ways, delta and eps / 10 (default both)")
    _add_cache_arg(ref)
    ref.add_argument("--quiet", action="store_true", help="no progress lines")
    _add_scene_args(ref)
    study = sub.add_parser("study", help="work-precision study: error against run time per method")
    study.add_argument("--angle", type=float, required=True, help="inclination in degrees, in (0, 90)")
    study.add_argument("--methods", "--backends", dest="methods", nargs="+", default=None,
                       metavar="METHOD",
                       help="adaptive methods (default: cvode ida petsc scipy-bdf; "
                            "NAME:KEY=VALUE,... with backend options, e.g. cvode:max_order=3; "
                            "petsc:OPTIONS for PETSc's options string)")
    study.add_argument("--fixed", nargs="*", default=None, metavar="METHOD",
                       help="fixed-step methods (default: beuler bdf2 trbdf2 cn euler rk4)")
    study.add_argument("--tolerances", type=float, nargs="+", default=None, metavar="RTOL",
                       help="rtol ladder of the adaptive methods (default 1e-3 ... 1e-10; atol = min(1e-4 rtol, 1e-8))")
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
    budget.add_argument("--quiet", action="store_true", help="no progress lines")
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
    st.add_argument("--backends", "--methods", dest="backends", nargs="+", default=None,
                    metavar="METHOD",
                    help="adaptive backends (default: cvode ida petsc scipy-bdf)")
    st.add_argument("--jobs", type=int, default=1,
                    help="parallel processes (default 1, so the times do not compete)")
    st.add_argument("--quiet", action="store_true", help="no progress lines")
    fit = sub.add_parser("fit", help="fit mu_w (and mu_s, mu_2, I0) to measured flow rates "
                                     "or time series, with uncertainties",
                         description="Fit the model's friction coefficients to measured flow "
                                     "rates or time series. Without --grid, --refine or a "
                                     "spacing, the grid is chosen from the data's sigma: the "
                                     "cheapest refinement of the default grid predicted within "
                                     "0.2 sigma of the PDE (docs/fit.md, 'Solver accuracy').")
    fit.add_argument("scene", nargs="?", default=None,
                     help="a scene file (TOML) or a shipped scene's name: the runs' settings "
                          "and the parameters not fitted")
    fit.add_argument("--data", required=True, metavar="FILE",
                     help="CSV: theta,Q[,sigma][,W] (steady flow rates) or "
                          "theta,t,Vs,Q[,sigma][,sigma_Vs][,sigma_Q][,W] (time series)")
    fit.add_argument("--units", choices=("model", "si"), default="model",
                     help="the data's units: model (t in sqrt(d/g), Vs in sqrt(g d), Q in "
                          "d sqrt(g d), W in d; the default) or si (s, m/s, m^2/s, m)")
    fit.add_argument("--params", nargs="+", default=["mu_w"], metavar="NAME",
                     help="parameters to fit: mu_w (default) and any of mu_s mu_2 I0")
    fit.add_argument("--bounds", nargs="+", default=None, metavar="NAME=LOW:HIGH",
                     help="bounds per parameter (default start/2 to 2 start)")
    fit.add_argument("--start", nargs="+", default=None, metavar="NAME=VALUE",
                     help="start value per parameter (default the scene's)")
    fit.add_argument("--jobs", type=int, default=1,
                     help="processes for the runs of an iteration (default 1: in this process)")
    add_executor_arg(fit)
    fit.add_argument("--max-evaluations", type=int, default=60, metavar="N",
                     help="most residual evaluations of the optimiser (default 60)")
    fit.add_argument("--jacobian", default="differences", metavar="KIND",
                     help="the residuals' Jacobian: differences (forward differences of "
                          "whole runs, the default) or sensitivities (PETSc's forward "
                          "sensitivities; --backend petsc)")
    fit.add_argument("--resume", action="store_true",
                     help="continue the interrupted fit in --out DIR (same data and options)")
    _add_out_args(fit, "a new folder fit here")
    fit.add_argument("--quiet", action="store_true", help="no progress lines")
    fit.add_argument("--backend", default=None,
                     help=f"integrator of the runs: {', '.join(mol.METHODS)} "
                          f"(default {DEFAULT_BACKEND})")
    fit.add_argument("--rtol", type=float, default=None,
                     help="the runs' starting relative tolerance (tightened until the "
                          "solver's error is below sigma / 10)")
    fit.add_argument("--atol", type=float, default=None, help="the runs' absolute tolerance")
    _add_scene_args(fit)
    sc = sub.add_parser("scenes", help="list the shipped scenes, or print one")
    sc.add_argument("name", nargs="?", default=None, help="print this scene's file")
    for p in sub.choices.values():
        p.add_argument("--debug", action="store_true",
                       help="show the Python traceback of an error (default: the message only)")
    parser.subcommands = sub.choices
    return parser


def config_of(args: argparse.Namespace) -> RunConfig:
    """The configuration of a parsed command line: its scene file (if any)
    under the flags it gave.  Raises :class:`InputError` on a scene that
    cannot be read."""
    given: dict = {}
    for key, value in getattr(args, "option", None) or ():
        if key in given and given[key] != value:
            raise InputError(f"--option {key}={given[key]!r} and --option {key}={value!r} "
                             f"conflict: allowed each key once (or with one value)")
        given[key] = value
    scene = None
    if getattr(args, "scene", None) is not None:
        try:
            scene = read_scene(args.scene)
        except SceneError as exc:
            raise InputError(str(exc)) from None
    flags = {}
    for dest in (*FIELD_OF, "no_plots"):
        value = getattr(args, dest, None)
        if value is None or dest in ("scene_name", "scene_description"):
            continue
        if dest == "no_plots":
            dest, value = "plots", not value
        elif dest == "stop_steady" and value is False:     # --no-stop-steady
            value = None
        elif dest == "depth" and value == AUTO:
            value = None
        flags[dest] = value
    return from_inputs(scene, flags)
