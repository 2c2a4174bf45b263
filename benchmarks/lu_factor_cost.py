"""One factorisation of the channel's Newton matrix ``I - hg J`` by each LU
the backends use, side by side: LAPACK's band LU (``NewtonMatrix``'s
``band``) and SuperLU in the fill-reducing ordering computed once
(``FixedOrderLU``) at several SuperLU panel sizes.

    PYTHONPATH=. .venv/bin/python benchmarks/lu_factor_cost.py
        [--grids 52x192 64x235] [--rounds 9] [--panel-sizes 1 2 4 10]
    OPENBLAS_NUM_THREADS=1 PYTHONPATH=. .venv/bin/python benchmarks/lu_factor_cost.py

28 deg, half channel, ``ny x nz`` cells on equal spacing (9,984 and 15,040
unknowns by default: lower bandwidths 54 and 66, on either side of 64, where
LAPACK's ``dgbtrf`` turns to its blocked code), the Jacobian at rest,
``hg = 0.01``.  The LUs take turns in each of ``--rounds`` rounds; each row
gives the median CPU time (process, all threads) and wall time of one
factorisation in ms.  Set ``OPENBLAS_NUM_THREADS=1`` to see the band LU on
one thread.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main() -> None:
    from mol.backends import fixed_order_lu
    from mol.backends.newton_matrix import NewtonMatrix
    from problems.granular import ChannelParams, GranularChannel

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", nargs="+", default=["52x192", "64x235"])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--panel-sizes", type=int, nargs="+", default=[1, 2, 4, 10])
    args = ap.parse_args()
    print("| unknowns | lower bandwidth | LU | CPU [ms] | wall [ms] |")
    print("|---|---|---|---|---|")
    for grid in args.grids:
        ny, nz = (int(v) for v in grid.split("x"))
        system = GranularChannel(ChannelParams(28.0).with_(ny=ny, nz=nz))
        jac = np.asarray(system.jacobian(0.0, system.initial_state()), dtype=float)
        band = NewtonMatrix(system, "band")
        fixed = NewtonMatrix(system, "fixed-order")
        band.jac = fixed.jac = jac
        kinds = {"band (LAPACK dgbtrf)": (band, None)}
        kinds.update({f"fixed order, panel {p}": (fixed, p) for p in args.panel_sizes})
        times = {name: [] for name in kinds}
        for _ in range(args.rounds):
            for name, (matrix, panel) in kinds.items():
                if panel is not None:
                    fixed_order_lu.PANEL_SIZE = panel
                cpu, wall = time.process_time(), time.perf_counter()
                matrix.factor(0.01)
                times[name].append((time.process_time() - cpu, time.perf_counter() - wall))
        for name, measured in times.items():
            print(f"| {system.n} | {band.lower} | {name} | "
                  f"{1e3 * statistics.median(c for c, _ in measured):.1f} | "
                  f"{1e3 * statistics.median(w for _, w in measured):.1f} |", flush=True)


if __name__ == "__main__":
    main()
