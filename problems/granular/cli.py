"""Command line: ``granular-flow run`` (one angle), ``granular-flow sweep``,
``granular-flow reference`` and ``granular-flow study`` (``study_cli.py``).

Exit status: 0 done, 1 the integration failed (partial outputs are written and
say so), 2 bad input (nothing is written).
"""
from __future__ import annotations

import argparse
import ast
import math
import multiprocessing
import re
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

import mol

from .params import DEFAULT_DELTA, DEFAULT_EPS, ChannelParams, ParameterError

PAPER_ANGLES = (26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15)


#: ChannelParams names whose command-line flag is spelled differently.
_FLAG_OF_PARAMETER = {"ny": "grid", "nz": "grid"}


class InputError(ValueError):
    pass


def _grid(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(
            f"--grid {text!r} is malformed: expected NYxNZ, two positive integers (e.g. 19x80)")
    return int(m.group(1)), int(m.group(2))


def _angle_step(text: str) -> tuple[float, float]:
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*:\s*([0-9.eE+-]+)\s*", text)
    try:
        t, deg = float(m.group(1)), float(m.group(2))
    except (AttributeError, ValueError):
        raise argparse.ArgumentTypeError(
            f"--angle-step {text!r} is malformed: expected T:DEG, e.g. 200:20") from None
    return t, deg


def _option(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--option {text!r} is malformed: expected KEY=VALUE")
    key, value = text.split("=", 1)
    try:
        parsed = ast.literal_eval(value)
    except (ValueError, SyntaxError):
        parsed = value
    return key.strip(), parsed


def _add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", default="cvode",
                   help=f"integrator: {', '.join(mol.METHODS)} (default cvode)")
    p.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance (default 1e-6)")
    p.add_argument("--atol", type=float, default=1e-10, help="absolute tolerance (default 1e-10)")
    _add_scene_args(p)
    _add_solver_args(p)


def _add_scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--grid", type=_grid, default=None, metavar="NYxNZ",
                   help="cells across the half channel x over the depth (default: spacing <= 0.5 d)")
    p.add_argument("--depth", type=float, default=None, help="pile depth H in d (default from the scene)")
    p.add_argument("--width", type=float, default=19.0, help="channel width W in d (default 19)")
    p.add_argument("--t-end", type=float, default=200.0, help="final time in sqrt(d/g) (default 200)")
    p.add_argument("--delta", type=float, default=DEFAULT_DELTA,
                   help=f"yield regularisation (default {DEFAULT_DELTA:g})")
    p.add_argument("--eps", type=float, default=DEFAULT_EPS,
                   help=f"wall-friction regularisation (default {DEFAULT_EPS:g})")
    p.add_argument("--mu-s", type=float, default=None, help="static friction mu_s (default tan 20.9 deg)")
    p.add_argument("--mu-2", type=float, default=None, help="limit friction mu_2 (default tan 32.76 deg)")
    p.add_argument("--mu-w", type=float, default=None, help="wall friction mu_w (default tan 13.1 deg)")
    p.add_argument("--full-channel", action="store_true", help="discretise the full width (no symmetry)")


def _add_solver_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dt", type=float, default=None,
                   help=f"step size in sqrt(d/g) for the fixed-step backends "
                        f"({', '.join(mol.FIXED_STEP_METHODS)}); required there")
    p.add_argument("--option", type=_option, action="append", default=[], metavar="KEY=VALUE",
                   help="backend option, repeatable (e.g. max_order=2)")
    p.add_argument("--form", choices=("ode", "dae"), default=None,
                   help="ode: wall-face velocities from the closure inside the RHS; dae: "
                        "wall-face velocities as algebraic unknowns (default dae for ida, "
                        "ode otherwise; dae needs ida or petsc)")
    p.add_argument("--petsc", default=None, metavar="OPTIONS",
                   help='PETSc options for --backend petsc, one quoted string, e.g. '
                        '"-ts_type rosw" or "-ts_type bdf -ts_bdf_order 3 -log_view"')
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="granular-flow",
        description="Onset of a granular surface flow in a narrow inclined channel "
                    "(mu(I) rheology, Coulomb side walls), integrated by the method of lines.")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one inclination angle")
    run.add_argument("--angle", type=float, required=True, help="inclination in degrees, in (0, 90)")
    run.add_argument("--out", type=Path, default=None,
                     help="output folder (default: a new folder theta_<angle> here)")
    run.add_argument("--angle-step", type=_angle_step, action="append", default=[],
                     metavar="T:DEG", help="at time T (sqrt(d/g)) the inclination jumps to DEG "
                                           "degrees; repeatable, increasing T")
    run.add_argument("--stop-steady", type=float, nargs="?", const=1e-4, default=None,
                     metavar="RATE", help="stop once Vs and Q change at relative rates below "
                                          "RATE per time unit (default 1e-4) over the last "
                                          "--steady-window")
    run.add_argument("--steady-window", type=float, default=20.0,
                     help="time window of --stop-steady in sqrt(d/g) (default 20)")
    _add_model_args(run)
    sweep = sub.add_parser("sweep", help="run several angles and plot them together")
    sweep.add_argument("--angles", type=float, nargs="+", default=list(PAPER_ANGLES),
                       help="inclinations in degrees (default: the paper's seven)")
    sweep.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    sweep.add_argument("--out", type=Path, default=Path("sweep"), help="output folder (default sweep)")
    _add_model_args(sweep)
    ref = sub.add_parser("reference", help="compute and cache the reference solutions of a scene")
    ref.add_argument("--angle", type=float, required=True, help="inclination in degrees, in (0, 90)")
    ref.add_argument("--kind", choices=("time", "refinement", "both"), default="both",
                     help="time: same grid, CVODE rtol 1e-11 checked against 1e-10; refinement: "
                          "grid x2 both ways, delta and eps / 10 (default both)")
    ref.add_argument("--cache", type=Path, default=None,
                     help="reference cache folder (default ~/.cache/granular-mol/references)")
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
    study.add_argument("--repeats", type=int, default=3,
                       help="runs per setting while a run takes < 2 s; the minimum time counts (default 3)")
    study.add_argument("--out", type=Path, default=None,
                       help="output folder (default: a new folder study_theta_<angle> here)")
    study.add_argument("--cache", type=Path, default=None,
                       help="reference cache folder (default ~/.cache/granular-mol/references)")
    study.add_argument("--quiet", action="store_true", help="no progress lines")
    _add_scene_args(study)
    budget = sub.add_parser("budget", help="error budget of a scene: time, space, "
                                           "regularisation, depth, each measured")
    budget.add_argument("--angle", type=float, required=True, help="inclination in degrees, in (0, 90)")
    budget.add_argument("--out", type=Path, default=None,
                        help="output folder (default: a new folder budget_theta_<angle> here)")
    budget.add_argument("--cache", type=Path, default=None,
                        help="reference cache folder (default ~/.cache/granular-mol/references)")
    _add_scene_args(budget)
    rep = sub.add_parser("reproduce", help="the paper's figures and its claims about the model, "
                                           "from the model")
    rep.add_argument("--out", type=Path, default=Path("reproduce"),
                     help="output folder (default reproduce)")
    rep.add_argument("--quick", action="store_true",
                     help="a 1 d grid (seconds) instead of the default 0.25 d grid (minutes)")
    rep.add_argument("--spacing", type=float, default=None,
                     help="grid spacing in d (default 0.25, or 1 with --quick)")
    rep.add_argument("--backend", default="ida",
                     help="adaptive integrator of the runs (default ida, on the ODE form)")
    rep.add_argument("--quiet", action="store_true", help="no progress lines")
    st = sub.add_parser("stress", help="the stiff and extreme cases on every backend")
    st.add_argument("--out", type=Path, default=Path("stress"), help="output folder (default stress)")
    st.add_argument("--quick", action="store_true", help="the fast cases on coarse grids")
    st.add_argument("--cases", nargs="+", default=None, metavar="TEXT",
                    help="only cases whose name or group contains one of these")
    st.add_argument("--backends", nargs="+", default=None, metavar="METHOD",
                    help="adaptive backends (default: cvode ida petsc scipy-bdf)")
    st.add_argument("--jobs", type=int, default=1,
                    help="parallel processes (default 1, so the times do not compete)")
    st.add_argument("--quiet", action="store_true", help="no progress lines")
    return parser


def _params(args, angle: float) -> ChannelParams:
    extra = {}
    for name in ("mu_s", "mu_2", "mu_w"):
        if getattr(args, name) is not None:
            extra[name] = getattr(args, name)
    ny, nz = args.grid if args.grid else (None, None)
    return ChannelParams(angle_deg=angle, width=args.width, depth=args.depth,
                         delta=args.delta, eps=args.eps, ny=ny, nz=nz,
                         full_channel=args.full_channel, **extra)


def _validate(args, angles) -> tuple[list[ChannelParams], dict]:
    """Every check that can fail on input, before anything is written."""
    params = scene_params(args, angles)
    for name, value in (("rtol", args.rtol), ("atol", args.atol)):
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"--{name} = {value!r} is invalid: allowed a finite number > 0")
    if args.rtol >= 1:
        raise InputError(f"--rtol = {args.rtol!r} is invalid: allowed 0 < rtol < 1")
    if args.backend not in mol.METHODS:
        raise InputError(f"--backend {args.backend!r} is unknown: allowed {', '.join(mol.METHODS)}")
    options = dict(args.option)
    if args.form == "dae" and args.backend not in ("ida", "petsc"):
        raise InputError(f"--form dae needs an implicit DAE solver: allowed --backend ida or "
                         f"petsc (got {args.backend})")
    if args.dt is not None:
        if args.backend not in mol.FIXED_STEP_METHODS:
            raise InputError(f"--dt is allowed only with a fixed-step backend "
                             f"({', '.join(mol.FIXED_STEP_METHODS)}); --backend {args.backend} "
                             f"chooses its own steps")
        if not (math.isfinite(args.dt) and 0 < args.dt <= args.t_end):
            raise InputError(f"--dt = {args.dt!r} is invalid: allowed 0 < dt <= t-end "
                             f"({args.t_end:g})")
        options["dt"] = args.dt
    elif args.backend in mol.FIXED_STEP_METHODS and "dt" not in options:
        raise InputError(f"--backend {args.backend} is a fixed-step method: --dt is required, "
                         f"allowed 0 < dt <= t-end")
    if args.petsc is not None:
        if args.backend != "petsc":
            raise InputError(f"--petsc is only for --backend petsc (got --backend {args.backend})")
        options["petsc"] = args.petsc
    try:
        mol.check_options(args.backend, options)
    except mol.UnknownOptionError as exc:
        flag = "--petsc" if "PETSc" in str(exc) else "--option"
        raise InputError(f"{flag}: {exc}") from None
    except mol.BackendUnavailableError as exc:
        raise InputError(f"--backend {args.backend}: {exc}") from None
    rate = getattr(args, "stop_steady", None)
    if rate is not None and not (math.isfinite(rate) and 0 < rate < 1):
        raise InputError(f"--stop-steady = {rate!r} is invalid: allowed 0 < RATE < 1")
    window = getattr(args, "steady_window", 20.0)
    if rate is not None and not (math.isfinite(window) and 0 < window < args.t_end):
        raise InputError(f"--steady-window = {window!r} is invalid: allowed 0 < window < t-end")
    steps = getattr(args, "angle_step", [])
    times = [t for t, _ in steps]
    if steps and not (all(0 < t < args.t_end for t in times)
                      and all(b > a for a, b in zip(times, times[1:]))):
        raise InputError(f"--angle-step times {times}: allowed increasing times in "
                         f"(0, t-end = {args.t_end:g})")
    for _, deg in steps:
        if not 0 < deg < 90:
            raise InputError(f"--angle-step angle {deg!r} is invalid: allowed degrees in the "
                             f"open interval (0, 90)")
    return params, options


def scene_params(args, angles) -> list[ChannelParams]:
    """The scene at each angle; a parameter out of range is an
    :class:`InputError` naming its flag."""
    if not (math.isfinite(args.t_end) and args.t_end > 0):
        raise InputError(f"--t-end = {args.t_end!r} is invalid: allowed a finite number > 0")
    try:
        return [_params(args, a) for a in angles]
    except ParameterError as exc:
        flag = _FLAG_OF_PARAMETER.get(exc.name, exc.name.replace("_", "-"))
        raise InputError(f"--{flag}: {exc}") from None


def _new_folder(angle: float) -> Path:
    base = Path(f"theta_{angle:g}")
    path, j = base, 2
    while path.exists():
        path = Path(f"{base}-{j}")
        j += 1
    return path


def _run_one(params: ChannelParams, args_dict: dict, out: Path, command: list[str],
             progress: bool) -> tuple[float, bool, str, str, np.ndarray]:
    """Run, write into a temporary folder, move it into place."""
    from .runner import run, write_outputs

    result = run(params, backend=args_dict["backend"], rtol=args_dict["rtol"],
                 atol=args_dict["atol"], t_end=args_dict["t_end"],
                 options=args_dict["options"], progress=progress, form=args_dict["form"],
                 schedule=tuple(args_dict.get("schedule", ())),
                 stop_steady=args_dict.get("stop_steady"))
    tmp = out.with_name(f".{out.name}.partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    write_outputs(result, tmp, backend=args_dict["backend"], rtol=args_dict["rtol"],
                  atol=args_dict["atol"], command=command, plots=not args_dict["no_plots"])
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    sol = result.solution
    series = np.array([sol.t, sol["Vs"], sol["Q"], sol["h"]])
    return params.angle_deg, sol.success, sol.message, result.verdict, series


def _attach_petsc_value(argv: list[str]) -> list[str]:
    """``--petsc "-ts_type rosw"`` -> ``--petsc=-ts_type rosw``: argparse would
    take a value that starts with '-' for an option of its own."""
    out, it = [], iter(argv)
    for arg in it:
        value = next(it, None) if arg == "--petsc" else None
        out.append(arg if value is None else f"--petsc={value}")
    return out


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
    angles = [args.angle] if args.command == "run" else list(args.angles)
    try:
        if args.command == "sweep" and args.jobs < 1:
            raise InputError(f"--jobs = {args.jobs} is invalid: allowed an integer >= 1")
        params, options = _validate(args, angles)
    except InputError as exc:
        parser.error(str(exc))          # exit status 2, nothing written
    settings = {"backend": args.backend, "form": args.form, "rtol": args.rtol, "atol": args.atol,
                "t_end": args.t_end, "options": options, "no_plots": args.no_plots,
                "schedule": getattr(args, "angle_step", []),
                "stop_steady": (args.stop_steady, args.steady_window)
                if getattr(args, "stop_steady", None) is not None else None}
    progress = not args.quiet and sys.stderr.isatty()

    if args.command == "run":
        out = args.out or _new_folder(args.angle)
        angle, ok, message, verdict, _ = _run_one(params[0], settings, out, command, progress)
        print(f"theta = {angle:g} deg: {message}; {verdict}")
        print(f"outputs in {out}")
        if not ok:
            print(f"granular-flow: integration failed: {message} (partial outputs kept in {out})",
                  file=sys.stderr)
            return 1
        return 0

    from tqdm import tqdm

    from .plots import plot_sweep

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    series, failures = {}, []
    # spawn, not fork: forking a process whose BLAS or SuperLU threads hold
    # locks can deadlock the children.
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(_run_one, p, settings, out / f"theta_{p.angle_deg:g}", command, False)
                   for p in params]
        for fut in tqdm(as_completed(futures), total=len(futures), desc="angles",
                        disable=not progress, file=sys.stderr):
            angle, ok, message, verdict, data = fut.result()
            series[angle] = data
            print(f"theta = {angle:g} deg: {message}; {verdict}")
            if not ok:
                failures.append(angle)
    if not args.no_plots:
        plot_sweep(series, out)
    print(f"outputs in {out}")
    if failures:
        print(f"granular-flow: integration failed at {', '.join(f'{a:g}' for a in failures)} deg",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
