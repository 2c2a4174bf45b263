"""Reference solutions and the work-precision study of the channel model.

* The *time reference* of a scene integrates the same semi-discrete system
  (same grid, same regularisation) with CVODE at rtol 1e-11, a decade below
  the study's tightest tolerance, and checks it against rtol 1e-10; the
  difference is its (upper) estimated error.
* The *refinement reference* integrates the scene on the grid refined by 2 in
  both directions with delta and eps divided by 10; its difference from the
  time reference estimates the space + regularisation error of the scene.
* The study runs every adaptive method over a tolerance ladder and every
  fixed-step method over a step ladder (factor 2) on the scene, and measures
  the error of ``Vs(t)`` and ``Q(t)`` against the time reference (norms in
  :mod:`mol.accuracy`) and the solve time.

Output times of the study are the paper's key times (0.5 to 200 sqrt(d/g)),
where ``Vs`` and ``Q`` are well above the creep level, so the relative error
is meaningful at every one of them.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import mol
from mol.accuracy import Reference, ReferenceCache, time_reference, work_point

from .channel import GranularChannel
from .params import ChannelParams
from .runner import KEY_TIMES

KEYS = ("Vs", "Q")
#: The time reference is CVODE at rtol 1e-11, a decade below the study's
#: tightest setting, checked against rtol 1e-10.
REFERENCE_RTOL = 1e-11
REFERENCE_ATOL = 1e-15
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


def study_times(t_end: float) -> np.ndarray:
    return np.unique(np.array([0.0] + [t for t in KEY_TIMES if t <= t_end] + [t_end]))


def default_cache() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "granular-mol" / "references"


def _definition(params: ChannelParams, times, kind: str, **extra) -> dict:
    return {"kind": kind, "system": GranularChannel(params).describe(),
            "times": [float(t) for t in times], **extra}


def get_time_reference(params: ChannelParams, times, cache: ReferenceCache):
    """The time reference of ``params`` at ``times`` (cached); returns
    ``(reference, was_cached)``."""
    definition = _definition(params, times, "time", rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL)
    return cache.get(definition, lambda: time_reference(
        lambda: GranularChannel(params), times, KEYS, rtol=10 * REFERENCE_RTOL,
        atol=10 * REFERENCE_ATOL))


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
        sol = mol.solve(GranularChannel(fine), times, rtol=rtol, atol=rtol * 1e-4)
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


def available(method: str) -> bool:
    if method.split(":")[0] != "petsc":
        return True
    try:
        import petsc4py  # noqa: F401
    except ImportError:
        return False
    return True


def run_study(params: ChannelParams, times, reference: Reference, *, adaptive=ADAPTIVE,
              fixed=FIXED, tolerances=TOLERANCES, steps=STEPS, repeats: int = 3,
              progress=None) -> list:
    """Every method at every setting; failures and unavailable methods stay in
    the list with their status."""
    points = []

    def make():
        return GranularChannel(params)

    for spec in adaptive:
        method, _, petsc = spec.partition(":")
        extra = {"petsc": petsc} if petsc else {}
        for rtol in tolerances:
            setting = f"rtol={rtol:.0e}"
            if not available(spec):
                points.append(_unavailable(spec, setting))
                continue
            points.append(work_point(make, times, method, setting, reference, KEYS, rtol=rtol,
                                     atol=rtol * 1e-4, repeats=repeats,
                                     max_steps=ADAPTIVE_MAX_STEPS, **extra))
            if progress:
                progress(points[-1])
    for method in fixed:
        for dt in steps:
            points.append(work_point(make, times, method, f"dt={dt:g}", reference, KEYS,
                                     rtol=FIXED_NEWTON_RTOL, atol=FIXED_NEWTON_RTOL * 1e-4,
                                     repeats=repeats, dt=dt))
            if progress:
                progress(points[-1])
    return points


def _unavailable(method: str, setting: str):
    from mol.accuracy import WorkPoint

    return WorkPoint(method=method, setting=setting, errors={}, seconds=float("nan"),
                     setup_seconds=float("nan"), repeats=0, steps=None, rhs_evals=0,
                     jac_evals=0, status="unavailable: petsc4py is not installed")
