"""Fill and factorisation time of the channel's iteration matrix under the
orderings and direct solvers at hand, side by side.

    .venv/bin/python benchmarks/lu_orderings.py [--spacings 0.5 0.25 0.125]

The matrix is ``I - gamma J`` with ``gamma = 0.05`` and ``J`` the exact
Jacobian of the default scene (28 deg, half channel) at the state IDA reaches
at t = 5 (a flowing layer over a static bed).  Unknowns are numbered with y
varying fastest, so the natural ordering is a band of width ``ny + 1``.
For each: nnz of the factors over nnz of the matrix (fill), the factorisation
time and one solve (minimum of 3 and mean of 20).  scipy's ``splu`` (SuperLU)
with its four column orderings; PETSc's LU with its orderings when petsc4py
is installed.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import mol
from problems.granular import ChannelParams, GranularChannel


def iteration_matrix(spacing: float):
    base = ChannelParams(28.0)
    system = GranularChannel(base.with_(ny=round(0.5 * base.width / spacing),
                                        nz=round(base.H / spacing)))
    sol = mol.solve(system, np.array([0.0, 5.0]), method="ida", rtol=1e-4, keep_fields=True)
    J = system.pattern.to_csc(system.jacobian(5.0, sol.fields[-1]))
    return system, (sp.identity(system.n, format="csc") - 0.05 * J).tocsc()


def scipy_rows(A):
    b = np.ones(A.shape[0])
    for order in ("NATURAL", "COLAMD", "MMD_AT_PLUS_A", "MMD_ATA"):
        factor = []
        for _ in range(3):
            start = time.perf_counter()
            lu = spla.splu(A, permc_spec=order)
            factor.append(time.perf_counter() - start)
        start = time.perf_counter()
        for _ in range(20):
            lu.solve(b)
        yield (f"scipy splu {order}", (lu.L.nnz + lu.U.nnz) / A.nnz, min(factor),
               (time.perf_counter() - start) / 20)


def petsc_rows(A):
    try:
        from petsc4py import PETSc
    except ImportError:
        return
    M = PETSc.Mat().createAIJ(size=A.shape, csr=(A.tocsr().indptr, A.tocsr().indices,
                                                 A.tocsr().data), comm=PETSc.COMM_SELF)
    b, x = M.createVecs()
    b.set(1.0)
    for order in ("natural", "nd", "rcm", "qmd", "1wd"):
        factor = []
        for _ in range(3):
            ksp = PETSc.KSP().create(comm=PETSc.COMM_SELF)
            ksp.setOperators(M)
            ksp.setType("preonly")
            pc = ksp.getPC()
            pc.setType("lu")
            pc.setFactorOrdering(order)
            start = time.perf_counter()
            ksp.setUp()
            factor.append(time.perf_counter() - start)
        nnz = pc.getFactorMatrix().getInfo()["nz_used"]
        start = time.perf_counter()
        for _ in range(20):
            ksp.solve(b, x)
        yield f"PETSc LU {order}", nnz / A.nnz, min(factor), (time.perf_counter() - start) / 20


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacings", type=float, nargs="+", default=[0.5, 0.25, 0.125])
    args = ap.parse_args()
    print("| unknowns | solver, ordering | fill nnz(LU)/nnz(A) | factor [ms] | solve [ms] |")
    print("|---|---|---|---|---|")
    for spacing in args.spacings:
        system, A = iteration_matrix(spacing)
        for name, fill, factor, solve in [*scipy_rows(A), *petsc_rows(A)]:
            print(f"| {system.n} ({system.grid.ny}x{system.grid.nz}) | {name} | {fill:.1f} | "
                  f"{1e3 * factor:.1f} | {1e3 * solve:.2f} |", flush=True)


if __name__ == "__main__":
    main()
