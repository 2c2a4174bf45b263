"""Estimated durations of the long commands (``study``, ``sweep``,
``stress``, ``reproduce``, ``budget``), from a measured cost model.

One solve of a system of ``n`` unknowns to ``t_end`` (sqrt(d/g)) costs

    seconds = per_solve + per_step[method] * n * steps

with ``steps = t_end / dt`` for a fixed-step method and, for an adaptive
one, ``steps_1e6[method] * (rtol / 1e-6) ** -rtol_slope[method] *
(t_end / 200) ** t_exponent`` (the steps to t = 200 at rtol 1e-6 on the
default grid at 28 deg, fewer at a looser tolerance and a shorter time: most
steps go to the onset from rest); ``per_solve`` is a solve's fixed part
(building the system, starting the integrator).  A fresh process costs ``process_seconds``
(imports and compiled kernels) once.  The coefficients are measured by
``scripts/cost_model.py`` (IDA's fitted to the runs of the error model,
``data/error_model.json``; the others timed on the default scene) and stored
in ``data/cost_model.json`` with the date, the machine class and the command.

It is an estimate: the steps depend on the angle and the grid, the time per
step on the machine and its load; measured against whole commands it is
within a factor of about 3.  Methods it has no measurement for (PETSc where
petsc4py was missing) get IDA's coefficients times :data:`UNMEASURED_FACTOR`.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

#: The cost model's file in the package.
MODEL_PATH = Path(__file__).resolve().parents[1] / "data" / "cost_model.json"
#: A method without a measurement costs this many times IDA (PETSc's BDF took
#: 0.46 to 5.2 times IDA's time at the same setting in the 28 deg study).
UNMEASURED_FACTOR = 2.0
#: The explicit methods above this step (sqrt(d/g)) are past their stability
#: limit on the channel's grids (below 1e-3 on every grid of the study), and
#: stop as unstable within :data:`UNSTABLE_STEPS` steps (the limit is
#: re-checked every 10 steps).
EXPLICIT = ("euler", "rk4")
EXPLICIT_STABLE_DT = 1e-3
UNSTABLE_STEPS = 100
#: The t_end and rtol the adaptive step counts are given at.
T_REF = 200.0
RTOL_REF = 1e-6


def unknowns(params, reduce: bool = False) -> int:
    """The unknowns of ``params``' (a ChannelParams) 2-D system (the 1-D
    column with ``reduce`` when the walls carry no friction)."""
    if reduce and params.mu_w == 0:
        return params.cells_z
    across = 2 * params.cells_y if params.full_channel else params.cells_y
    return across * params.cells_z


@lru_cache(maxsize=2)
def model(path: str | None = None) -> dict:
    """The stored coefficients (see the module docstring)."""
    return json.loads(Path(path or MODEL_PATH).read_text())


def _method(name: str, m: dict) -> tuple[dict, float]:
    """A method's coefficients and the factor on them (1 where measured)."""
    base = name.split(":")[0]
    if base in m["methods"]:
        return m["methods"][base], 1.0
    return m["methods"]["ida"], UNMEASURED_FACTOR


def steps(method: str, t_end: float, *, rtol: float | None = None, dt: float | None = None,
          path: str | None = None) -> float:
    """Estimated steps of ``method`` to ``t_end`` (sqrt(d/g)) at ``rtol`` (adaptive)
    or with steps of ``dt`` (fixed-step)."""
    if dt is not None:
        n = math.ceil(t_end / dt - 1e-9)
        if method in EXPLICIT and dt > EXPLICIT_STABLE_DT:
            return min(n, UNSTABLE_STEPS)
        return n
    m = model(path)
    c, _ = _method(method, m)
    rtol = RTOL_REF if rtol is None else rtol
    return (c["steps_1e6"] * (rtol / RTOL_REF) ** -c["rtol_slope"]
            * (max(t_end, 1e-3) / T_REF) ** m["t_exponent"])


def solve_seconds(method: str, unknowns: float, t_end: float, *, rtol: float | None = None,
                  dt: float | None = None, path: str | None = None) -> float:
    """Estimated seconds of one solve (the module docstring's formula)."""
    m = model(path)
    c, factor = _method(method, m)
    return m.get("per_solve", 0.0) + factor * c["per_step"] * unknowns * steps(
        method, t_end, rtol=rtol, dt=dt, path=path)


def process_seconds(path: str | None = None) -> float:
    """Seconds a fresh process takes before its first solve (imports, kernels)."""
    return model(path)["process_seconds"]


def provenance(path: str | None = None) -> str:
    """Where the coefficients come from, in one phrase."""
    m = model(path)
    return f"cost model measured {m['measured']} on a {m['machine']}"


@dataclass
class Estimate:
    """A command's estimated duration: ``seconds`` in all, over ``runs``
    solves, the largest with ``unknowns`` unknowns, to ``t_end``; ``extra``
    says what else is counted (references, figures)."""

    seconds: float
    runs: int
    unknowns: int
    t_end: float
    extra: str = ""

    def line(self, command: str) -> str:
        extra = f"; {self.extra}" if self.extra else ""
        return (f"granular-flow {command}: estimated duration {duration(self.seconds)} "
                f"({self.runs} run{'s' if self.runs != 1 else ''}, up to {self.unknowns} "
                f"unknowns, t_end {self.t_end:g}{extra}; an estimate from the "
                f"{provenance()}, often off by a factor of 2 to 3)")


def duration(seconds: float) -> str:
    """``seconds`` in words: ``40 s``, ``3.5 min``, ``2.1 h``."""
    if not math.isfinite(seconds):
        return "unknown"
    if seconds < 90:
        return f"{max(seconds, 1):.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"
