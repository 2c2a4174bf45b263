"""Reference solutions and the work-precision study of the channel model.

* The *time reference* of a scene integrates the same semi-discrete system
  (same grid, same regularisation) with CVODE a decade below the study's
  tightest tolerance (rtol 1e-11 at most), and checks it against a decade
  looser; the difference is its (upper) estimated error.
* The *refinement reference* integrates the scene on the grid refined by 2 in
  both directions with delta and eps divided by 10; its difference from the
  time reference estimates the space + regularisation error of the scene.
* The *converged solution* of the PDE (:mod:`.converged`): Richardson over
  the reference grid family, from the package's table or computed.
* The study crosses grids (:func:`grid_of`), adaptive methods over a
  tolerance ladder and fixed-step methods over a step ladder, and gives each
  run three errors of ``Vs(t)`` and ``Q(t)``: against the converged solution
  (*total*: space, time and regularisation), against its grid's time
  reference (*time*), and its grid's time reference against the converged
  solution (*space*).  The time errors use the norms of :mod:`mol.accuracy`
  over every output time after 0; the total and space errors are the largest
  relative error over the output times from t = 1 (:data:`.converged.ERROR_FROM`).

Output times of the study are those of the stored converged solution (0.5 to
200 sqrt(d/g)), where Vs and Q are well above the creep level.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import mol
from mol.accuracy import (WORK_COUNTERS, Reference, ReferenceCache, WorkPoint,
                          time_reference, work_point)

from ..app.error_model import atol_of
from ..app.solver_tuning import tuned
from . import converged as pde
from ..model.channel import GranularChannel
from ..model.params import ChannelParams

KEYS = ("Vs", "Q")
#: The time reference is CVODE a decade below the study's tightest tolerance,
#: at most rtol 1e-11 (a decade below the default ladder's 1e-10), checked
#: against a decade looser.
REFERENCE_RTOL = 1e-11
REFERENCE_ATOL = 1e-15
#: CVODE's options for the references: its saved Jacobian (direct band
#: solver, a Jacobian every few dozen steps).  At the references' tight
#: tolerances its Newton converges as well as on the current Jacobian (CVODE's
#: default, needed at loose ones) and costs a third: 28 deg, default grid,
#: rtol 1e-9, atol 1e-13, t = 0..200: 3,640 steps in 3.0 s against 3,591 in
#: 10.6 s, Vs(200) equal to 5e-9.
REFERENCE_OPTIONS = {"jacobian": "saved"}
#: Tolerance ladder of the adaptive methods and step ladder of the fixed-step ones.
TOLERANCES = tuple(10.0 ** -k for k in range(3, 11))
STEPS = (0.2, 0.1, 0.05, 0.025, 0.0125)
ADAPTIVE = ("cvode", "ida", "petsc", "scipy-bdf")
FIXED = ("beuler", "bdf2", "trbdf2", "cn", "euler", "rk4")
#: Newton tolerance of the fixed-step methods: far below their truncation error.
FIXED_NEWTON_RTOL = 1e-9
#: Step limit of the adaptive methods: 5x what the rtol 1e-10 reference needs
#: on the default scene (3964), so that a method crawling at tiny steps (CVODE
#: at rtol 1e-3) is a failure row instead of a run of hours.
ADAPTIVE_MAX_STEPS = 20_000


#: The study's grids unless told: the scene's grid coarsened by 2, as it is,
#: and refined by 1.4 and 2 (every cell size divided by the factor).
GRIDS = ("x0.5", "x1", "x1.4", "x2")
#: Refinement factors a grid of the study may have.
REFINE_RANGE = (0.1, 8.0)


def study_times(t_end: float) -> np.ndarray:
    """0, the converged solution's output times up to ``t_end``, and ``t_end``."""
    return np.unique(np.array([t for t in pde.TIMES if t <= t_end] + [t_end]))


def reference_rtol(tolerances) -> float:
    """The time reference's rtol: a decade below the tightest tolerance of
    the ladder, at most 1e-11 (a tighter one costs far more and estimates a
    time error nobody asks for)."""
    return max(REFERENCE_RTOL, min(tolerances, default=1e-10) / 10)


def grid_of(params: ChannelParams, spec: str) -> ChannelParams:
    """The scene ``params`` on the grid ``spec``: ``xR`` the scene's own grid
    refined by R (every cell size divided by R, :meth:`ChannelParams.refined`;
    ``x0.5`` coarsens), ``uniform:H`` a uniform grid of spacing H d, ``NYxNZ``
    a uniform grid of NY x NZ cells.  Raises ValueError naming the allowed
    forms."""
    text = spec.strip()
    try:
        if text.startswith("x"):
            factor = float(text[1:])
            if not (math.isfinite(factor) and REFINE_RANGE[0] <= factor <= REFINE_RANGE[1]):
                raise ValueError
            return params.refined(factor) if factor != 1 else params
        if text.startswith("uniform:"):
            h = float(text.split(":", 1)[1])
            if not (math.isfinite(h) and 0.01 <= h <= 10):
                raise ValueError
            return params.with_(ny=max(2, math.ceil(params.width / 2 / h - 1e-9)),
                                nz=max(3, math.ceil(params.H / h - 1e-9)))
        ny, nz = (int(v) for v in text.split("x"))
        if ny < 2 or nz < 3:
            raise ValueError
        return params.with_(ny=ny, nz=nz)
    except ValueError:
        raise ValueError(f"grid {spec!r} is invalid: allowed xR (the scene's grid refined by R, "
                         f"{REFINE_RANGE[0]:g} <= R <= {REFINE_RANGE[1]:g}), uniform:H (spacing "
                         f"H d, 0.01 <= H <= 10) or NYxNZ (NY >= 2, NZ >= 3)") from None


def default_cache() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "granular-mol" / "references"


def _definition(params: ChannelParams, times, kind: str, **extra) -> dict:
    return {"kind": kind, "system": GranularChannel(params).describe(),
            "times": [float(t) for t in times], **extra}


def get_time_reference(params: ChannelParams, times, cache: ReferenceCache,
                       rtol: float = REFERENCE_RTOL):
    """The time reference of ``params`` at ``times`` at ``rtol`` (cached;
    checked at ``10 rtol``); returns ``(reference, was_cached)``."""
    atol = rtol * REFERENCE_ATOL / REFERENCE_RTOL
    definition = _definition(params, times, "time", rtol=rtol, atol=atol)
    return cache.get(definition, lambda: time_reference(
        lambda: GranularChannel(params), times, KEYS, rtol=10 * rtol, atol=10 * atol,
        **tuned("cvode", REFERENCE_OPTIONS)))


def refined(params: ChannelParams) -> ChannelParams:
    """The scene on the grid refined by 2 both ways, delta and eps / 10."""
    return params.refined(2.0).with_(delta=params.delta / 10, eps=params.eps / 10)


def get_refinement_reference(params: ChannelParams, times, cache: ReferenceCache,
                             rtol: float = 1e-9):
    """The refinement reference of ``params`` (cached), with the estimated
    space + regularisation error of the scene as its ``estimated_error``."""
    fine = refined(params)
    definition = _definition(params, times, "refinement", fine=fine.describe(), rtol=rtol)

    def compute() -> Reference:
        base, _ = get_time_reference(params, times, cache)
        sol = mol.solve(GranularChannel(fine), times, rtol=rtol, atol=rtol * 1e-4,
                        **tuned("cvode", REFERENCE_OPTIONS))
        if not sol.success:
            raise RuntimeError(f"the refinement reference failed: {sol.message}")
        return Reference(
            times=np.asarray(times, float), values={k: np.array(sol[k]) for k in KEYS},
            estimated_error={k: mol.accuracy.relative_errors(base[k], sol[k])["max_rel"]
                             for k in KEYS},
            how={"kind": "refinement", "grid": f"{fine.cells_y}x{fine.cells_z}",
                 "delta": fine.delta, "eps": fine.eps, "method": "cvode", "rtol": rtol,
                 "seconds": sol.stats.wall_time,
                 "estimate": "max_rel difference of the scene's time reference from this "
                             "refined run: the scene's space + regularisation error"})
    return cache.get(definition, compute)


def method_options(spec: str) -> tuple[str, dict]:
    """A study method ``NAME`` or ``NAME:OPTIONS``: ``petsc:-ts_type rosw``
    (PETSc's options string) or, for the other backends,
    ``cvode:max_order=3,max_steps=1e5`` (backend options, values as Python
    literals).  Returns ``(name, options)``; ValueError on a malformed one."""
    import ast

    name, colon, rest = spec.partition(":")
    if not colon:
        return name, {}
    if name == "petsc":
        return name, {"petsc": rest}
    options = {}
    for item in rest.split(","):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ValueError(f"{spec!r}: expected NAME:KEY=VALUE[,KEY=VALUE...]")
        try:
            options[key.strip()] = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError):
            options[key.strip()] = value.strip()
    return name, options


def available(method: str) -> bool:
    if method.split(":")[0] != "petsc":
        return True
    try:
        import petsc4py  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class GridEntry:
    """One grid of the study: its scene, time reference and space error
    (the time reference against the converged solution, per observable)."""

    spec: str
    params: ChannelParams
    unknowns: int
    reference: Reference
    space: dict

    @property
    def label(self) -> str:
        return f"{self.spec} ({self.params.cells_y}x{self.params.cells_z})"


@dataclass
class StudyRow:
    """One run of the study: its grid, the work point (time errors against
    the grid's time reference) and its total error against the converged
    solution (nan where the run failed)."""

    grid: GridEntry
    point: WorkPoint
    total: dict

    @property
    def space(self) -> dict:
        return self.grid.space

    def error(self, kind: str, key: str) -> float:
        """``kind``: ``"total"``, ``"space"`` or ``"time"`` (max_rel)."""
        if kind == "time":
            return self.point.error(key)
        if not self.point.ok:
            return math.nan
        return (self.total if kind == "total" else self.space)[key]

    @property
    def fixed(self) -> bool:
        return self.point.method.split(":")[0] in mol.FIXED_STEP_METHODS

    @property
    def counters(self) -> dict:
        """The run's :data:`COUNTERS` (None: not reported by the backend or
        the run did not happen)."""
        got = self.point.info.get("counters", {})
        return {name: got.get(name) for name in COUNTERS}

    @property
    def seconds_per_step(self) -> float:
        """Solve time / accepted steps: the implementation's cost of a step
        (nan without steps)."""
        steps = self.point.steps
        return self.point.seconds / steps if steps else math.nan


def prepare_grids(params: ChannelParams, specs, times, cache: ReferenceCache,
                  converged_ref: pde.Converged, ref_rtol: float, progress=None) -> list:
    """Each grid's scene, time reference (cached) and space error."""
    grids = []
    for spec in specs:
        p = grid_of(params, spec)
        if progress:
            progress(f"time reference on {spec} ({p.cells_y}x{p.cells_z})")
        ref, _ = get_time_reference(p, times, cache, rtol=ref_rtol)
        space = pde.pde_errors(ref.values, converged_ref)
        grids.append(GridEntry(spec=spec, params=p, unknowns=p.cells_y * p.cells_z,
                               reference=ref, space=space))
    return grids


def run_study(grids, times, converged_ref: pde.Converged, *, adaptive=ADAPTIVE, fixed=FIXED,
              tolerances=TOLERANCES, steps=STEPS, repeats: int = 3, progress=None) -> list:
    """Every method at every setting on every grid (:class:`StudyRow`s);
    failures and unavailable methods stay in the list with their status.
    The grids run from the fewest unknowns up, and a (method, setting) that
    failed on a grid is not run on the finer ones (a row "skipped: failed on
    ..."), where it would cost more to fail again (measured at 28 deg: CVODE at
    rtol 1e-3 fails at the onset on x0.5 after 21 s, on x1 after 78 s, and
    longer on each finer grid).  A setting that would succeed only on a finer
    grid is then not seen: give that grid alone in ``--grids`` to try it."""
    rows = []
    failed: dict = {}                       # (method, setting) -> the grid it failed on
    for grid in sorted(grids, key=lambda g: g.unknowns):
        def make(p=grid.params):
            return GranularChannel(p)

        settings = []
        for spec in adaptive:
            _, extra = method_options(spec)
            for rtol in tolerances:
                # the method's own options win over the study's step limit
                # atol = 1e-4 rtol, at most the command line's bound below the
                # creep scale: above it (1e-7 at rtol 1e-3) the creeping cells are
                # not resolved and CVODE crawls (x0.5, 28 deg: 20,000 steps to
                # t = 35.8, against 362 steps to t = 200 at 1e-8)
                settings.append((spec, f"rtol={rtol:.0e}", {
                    "rtol": rtol, "atol": atol_of(rtol), "max_steps": ADAPTIVE_MAX_STEPS,
                    **extra}))
        for method in fixed:
            for dt in steps:
                settings.append((method, f"dt={dt:g}", dict(
                    rtol=FIXED_NEWTON_RTOL, atol=FIXED_NEWTON_RTOL * 1e-4, dt=dt)))
        for spec, setting, options in settings:
            if not available(spec):
                point = _unavailable(spec, setting)
            elif (spec, setting) in failed:
                point = _unavailable(spec, setting,
                                     f"skipped: failed on the coarser grid {failed[spec, setting]}")
            else:
                point = measure(make, times, spec.split(":")[0], setting, grid.reference,
                                repeats=repeats, **options)
                if spec != point.method:
                    point.method = spec
                if not point.ok:
                    failed[spec, setting] = grid.label
            total = (pde.pde_errors(point.values, converged_ref) if point.ok
                     else {k: math.nan for k in KEYS})
            rows.append(StudyRow(grid=grid, point=point, total=total))
            if progress:
                progress(rows[-1])
    return rows


#: Counters of :class:`mol.SolverStats` the study keeps per run, in table order.
COUNTERS = WORK_COUNTERS
#: A run is repeated while it takes less than this (seconds; the solve time is
#: the minimum of the repeats), as :func:`mol.accuracy.work_point` does.
REPEAT_BELOW = 2.0


def measure(make_system, times, method: str, setting: str, reference: Reference, *,
            repeats: int = 3, **options) -> WorkPoint:
    """:func:`mol.accuracy.work_point` of the study's :data:`KEYS` with the
    channel's tuning of ``method`` under ``options`` (which hold rtol and
    atol, or dt); the run's :data:`COUNTERS` are in ``info["counters"]``."""
    return work_point(make_system, times, method, setting, reference, KEYS, repeats=repeats,
                      repeat_below=REPEAT_BELOW, **tuned(method, options))


def _unavailable(method: str, setting: str,
                 status: str = "unavailable: petsc4py is not installed"):
    return WorkPoint(method=method, setting=setting, errors={}, seconds=float("nan"),
                     setup_seconds=float("nan"), repeats=0, steps=None, rhs_evals=0,
                     jac_evals=0, status=status)
