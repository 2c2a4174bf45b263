"""The fit's Jacobian from forward sensitivities (``--jacobian
sensitivities``): one run per (theta, W) group gives the model values and
their derivatives in every fitted parameter at once, integrated by PETSc TS
alongside the solution (:mod:`mol.backends.petsc_sensitivity`), in place of
one perturbed run per parameter (:func:`.fit_model.relative_steps`).

PETSc's BDF (the product's PETSc method, ``-ts_type bdf -ts_bdf_order 4``)
has no forward sensitivity step, so the sensitivity runs alone use
Crank-Nicolson with PETSc's basic step adaptivity (mol's default for
sensitivities) at the fit's rtol and atol; the residuals stay those of the
fit's own runs.  The channel differentiates its right-hand side and its
observables in the parameters by central differences in each
(:mod:`..model.channel_parameters`).

Units: ``dVs/dp`` in sqrt(g d), ``dQ/dp`` in d sqrt(g d) per unit of each
(dimensionless) parameter; times in sqrt(d/g).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

#: The values of ``--jacobian``; the first is the default.
JACOBIANS = ("differences", "sensitivities")
#: The PETSc options of a sensitivity run: the backend's own default for
#: sensitivities (an empty string), whatever the fit's runs use.
SENSITIVITY_PETSC = ""


def sensitivity_config(config):
    """``config`` (a checked run configuration on the petsc backend) set up
    for a sensitivity run: ``sensitivities=True`` and the PETSc method of
    :data:`SENSITIVITY_PETSC`."""
    n = config.numerics
    options = {**(n.solver_options or {}), "petsc": SENSITIVITY_PETSC, "sensitivities": True}
    return dataclasses.replace(config, numerics=dataclasses.replace(n, solver_options=options,
                                                                    petsc=None))


def evaluate_sensitivity_run(task):
    """One sensitivity run (``task``: a checked configuration, its report
    times and the parameter names): ``{"Vs", "Q"}`` at those times and
    ``{"dVs", "dQ"}``, lists over the times of lists over the parameters,
    with the verdict, steps and seconds.  Module-level, for a process pool."""
    from ..app.runner import run

    config, times, names = task
    start = time.perf_counter()

    def differentiate(system, params, static):
        system.differentiate_in(names)
        return ()

    result = run(sensitivity_config(config), on_built=differentiate)
    sol = result.solution
    times = np.asarray(times, float)
    if sol is None:
        raise ValueError("a sensitivity run at rest (below the flow threshold) has no "
                         "sensitivities: allowed angles above the threshold")
    t = np.asarray(sol.t, float)
    out = {k: np.interp(times, t, np.asarray(sol[k], float)).tolist() for k in ("Vs", "Q")}
    for k in ("Vs", "Q"):
        d = np.asarray(sol.observable_sensitivities[k], float)        # (m, p)
        out["d" + k] = np.column_stack([np.interp(times, t, d[:, j])
                                        for j in range(d.shape[1])]).tolist()
    reached = bool(sol.success) and bool(t[-1] >= times[-1] - 1e-9 * max(1.0, times[-1]))
    return {**out, "verdict": result.verdict, "success": reached,
            "steps": int(getattr(sol.stats, "n_steps", 0) or 0),
            "seconds": time.perf_counter() - start, "message": str(sol.message),
            "ts_type": sol.info.get("ts_type")}
