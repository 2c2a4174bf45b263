"""dQ/dmu_w at 28 deg from PETSc's forward sensitivities against forward
finite differences of whole runs over a sweep of steps (docs/fit.md
"Forward sensitivities").

    PYTHONPATH=. .venv/bin/python benchmarks/fit_sensitivities.py [--rtol 1e-6]
        [--grid 4x12] [--t-end 100] [--reference-rtol 1e-8]

The fit's case: steady Q at 28 deg (Q at t_end, the steady stop off), mu_w
at the scene's value, the grid fixed as the fit fixes it (bounds mu_w/2 to
2 mu_w).  Printed: Q and dQ/dmu_w of the sensitivity run (Crank-Nicolson,
the sensitivities' method) at ``--rtol`` and at ``--reference-rtol``, then
for each relative step h the forward difference (Q(mu_w + h mu_w) -
Q(mu_w)) / (h mu_w) of runs with the same method (cn) and with the fit's
PETSc method (bdf4), and their distance to the reference: the V of
truncation (large h) and rounding (small h).  Wall times are of this
process (the sensitivity run includes the channel's differences in mu_w).  Units: Q in d sqrt(g d),
dQ/dmu_w in d sqrt(g d) per unit mu_w.
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from problems.granular.app.api import configure
from problems.granular.app.validate import check_run
from problems.granular.studies.fit_model import evaluate_run, fixed_channel
from problems.granular.studies.fit_sensitivity import (SENSITIVITY_PETSC,
                                                       evaluate_sensitivity_run)

STEPS = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13)
THETA = 28.0


def case(rtol: float, grid, t_end: float):
    """The fit's run configuration at 28 deg and the report time ``t_end``."""
    base = configure(None, angle=THETA, grid=grid, t_end=t_end, backend="petsc", rtol=rtol,
                     atol=rtol * 1e-4)
    base = base.replace(stop_steady=None, observables=("Vs", "Q"), fields="none", plots=False,
                        times=(t_end,))
    checked = check_run(base)
    mu = checked.params[0].mu_w
    channel = fixed_channel(checked.params[0], THETA, {"mu_w": (mu / 2, 2 * mu)},
                            depth_given=False)
    return checked.config.with_channel(channel), mu


def with_method(config, petsc: str | None):
    if petsc is None:
        return config
    n = config.numerics
    return dataclasses.replace(config, numerics=dataclasses.replace(
        n, petsc=None, solver_options={**n.solver_options, "petsc": petsc}))


def q_at(config, mu_w: float, t_end: float, out=None) -> float:
    run_config = config.with_channel(config.channel.with_(mu_w=mu_w))
    run = evaluate_run((run_config, [t_end]))
    if out is not None:
        out.append(run)
    return run["Q"][0]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--reference-rtol", type=float, default=1e-8)
    ap.add_argument("--grid", default="4x12")
    ap.add_argument("--t-end", type=float, default=100.0)
    args = ap.parse_args(argv)
    grid = tuple(int(v) for v in args.grid.split("x"))
    config, mu = case(args.rtol, grid, args.t_end)
    ref_config, _ = case(args.reference_rtol, grid, args.t_end)
    start = time.perf_counter()
    sens = evaluate_sensitivity_run((config, [args.t_end], ("mu_w",)))
    seconds = time.perf_counter() - start
    ref = evaluate_sensitivity_run((ref_config, [args.t_end], ("mu_w",)))
    d, d_ref = sens["dQ"][0][0], ref["dQ"][0][0]
    print(f"theta {THETA:g} deg, grid {args.grid}, t_end {args.t_end:g}, mu_w {mu:.6g}")
    print(f"sensitivities (cn) rtol {args.rtol:g}: Q = {sens['Q'][0]:.8g}, dQ/dmu_w = {d:.8g} "
          f"({sens['steps']} steps, {seconds:.1f} s)")
    print(f"sensitivities (cn) rtol {args.reference_rtol:g}: Q = {ref['Q'][0]:.8g}, "
          f"dQ/dmu_w = {d_ref:.8g} ({ref['steps']} steps)")
    print(f"relative distance at rtol {args.rtol:g} to the reference: {abs(d - d_ref) / abs(d_ref):.2e}")
    methods = {"cn": "-ts_type cn -ts_adapt_type basic" if SENSITIVITY_PETSC == "" else
               SENSITIVITY_PETSC, "bdf4": None}
    plain = {k: [] for k in methods}
    base = {k: q_at(with_method(config, p), mu, args.t_end, plain[k]) for k, p in methods.items()}
    for k, (run,) in plain.items():
        print(f"one run without sensitivities ({k}): Q = {run['Q'][0]:.8g}, {run['steps']} steps, "
              f"{run['seconds']:.1f} s")
    print(f"{'h/mu_w':>8} " + " ".join(f"{'FD ' + k:>14} {'rel. to ref':>11}" for k in methods))
    for h in STEPS:
        row = []
        for k, p in methods.items():
            fd = (q_at(with_method(config, p), mu * (1 + h), args.t_end) - base[k]) / (h * mu)
            row.append(f"{fd:14.8g} {abs(fd - d_ref) / abs(d_ref):11.2e}")
        print(f"{h:8.0e} " + " ".join(row), flush=True)


if __name__ == "__main__":
    main()
