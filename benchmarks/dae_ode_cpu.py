"""CPU time of the DAE form against the ODE form of the channel under IDA, both
forms in one run: 28 deg, default grid, t = 0..20, default IDA tolerances of
each form (:func:`~problems.granular.app.solver_tuning.default_tolerances`), the
median of ``--repeat`` solves each (process CPU seconds, this process only).
Then the CPU time of one residual evaluation of each form at the state
reached at t = 5 (best of 5 batches of 100 calls).

    .venv/bin/python benchmarks/dae_ode_cpu.py [--repeat 3] [--t-end 20]
        [--dae-linear-solvers sparse sparse-gmres]

``--dae-linear-solvers`` adds a row of the DAE form for each of IDA's linear
solvers named (the solvers taking turns in each of the ``--repeat`` rounds).
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

import mol
from problems.granular import ChannelParams, GranularChannel, GranularChannelDAE
from problems.granular.app.runner import output_times
from problems.granular.app.solver_tuning import default_tolerances


def cpu_of(build, form, times, repeat, **options):
    rtol, atol = default_tolerances("ida", form)
    seconds, sol = [], None
    for _ in range(repeat):
        system = build()
        start = time.process_time()
        sol = mol.solve(system, times, method="ida", rtol=rtol, atol=atol, **options)
        seconds.append(time.process_time() - start)
        assert sol.success, sol.message
    return statistics.median(seconds), sol, rtol


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--dae-linear-solvers", nargs="*", default=[])
    args = ap.parse_args()
    params = ChannelParams(28.0)
    times = output_times(args.t_end)
    mol.solve(GranularChannel(params), times[:3], method="ida")      # compile the kernels
    rows = {}
    for form, build in (("ode", lambda: GranularChannel(params)),
                        ("dae", lambda: GranularChannelDAE(params))):
        rows[form] = cpu_of(build, form, times, args.repeat)
    runs = {kind: [] for kind in args.dae_linear_solvers}
    for _ in range(args.repeat):
        for kind in runs:
            runs[kind].append(cpu_of(lambda: GranularChannelDAE(params), "dae", times, 1,
                                     linear_solver=kind))
    for kind, mine in runs.items():
        rows[f"dae, {kind}"] = (statistics.median(r[0] for r in mine), mine[-1][1],
                                mine[-1][2])
    print(f"28 deg, {params.cells_y}x{params.cells_z} cells, t = 0..{args.t_end:g}, IDA, "
          f"median of {args.repeat}\n")
    print("| form | rtol | CPU [s] | steps | RHS evals | Jacobians | Vs(t_end) |")
    print("|---|---|---|---|---|---|---|")
    for form, (cpu, sol, rtol) in rows.items():
        st = sol.stats
        print(f"| {form} | {rtol:g} | {cpu:.3f} | {st.n_steps} | {st.n_rhs} | {st.n_jac} "
              f"| {float(sol['Vs'][-1]):.7f} |")
    print(f"\nDAE/ODE CPU ratio: {rows['dae'][0] / rows['ode'][0]:.2f}\n")
    ode, dae = GranularChannel(params), GranularChannelDAE(params)
    u = mol.solve(ode, [0.0, 5.0], method="ida").u_final
    for form, f, x in (("ode", ode.rhs, u), ("dae", dae.rhs, dae.consistent_state(u))):
        print(f"one residual, {form} form: {1e6 * per_call(f, x):.0f} us")


def per_call(f, x, calls=100, batches=5) -> float:
    """CPU seconds of one ``f(0, x)``, the best of ``batches``."""
    f(0.0, x)
    best = math.inf
    for _ in range(batches):
        start = time.process_time()
        for _ in range(calls):
            f(0.0, x)
        best = min(best, (time.process_time() - start) / calls)
    return best


if __name__ == "__main__":
    main()
