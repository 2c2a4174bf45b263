"""Cases of the distributed channel, run under ``mpiexec -n 2`` by
test_channel_distributed.py: each prints one JSON line from rank 0.

    python mpi_channel_cases.py agreement '[[6, 6], [16]]'   # ownership or null
    python mpi_channel_cases.py jacobian
    python mpi_channel_cases.py rank_failure
"""
from __future__ import annotations

import json
import sys

import numpy as np
from mpi4py import MPI

import mol
from problems.granular.app.solver_tuning import tuned
from problems.granular.model.channel import GranularChannel
from problems.granular.model.channel_local import LocalChannel
from problems.granular.model.params import ChannelParams

COMM = MPI.COMM_WORLD
PARAMS = ChannelParams(angle_deg=28.0, ny=12, nz=16)
TIMES = np.array([0.0, 0.5, 1.0, 2.0, 5.0])


def say(result: dict) -> None:
    if COMM.rank == 0:
        print(json.dumps(result), flush=True)


def agreement(ownership) -> None:
    """Vs(t), Q(t) and the profiles of the distributed run against the
    serial run (both PETSc BDF, the same tolerances)."""
    options = {} if ownership is None else {"ownership": ownership}
    dist = mol.solve(GranularChannel(PARAMS), TIMES, method="petsc", rtol=1e-6, atol=1e-9,
                     comm=COMM, **tuned("petsc", options))
    serial = mol.solve(GranularChannel(PARAMS), TIMES, method="petsc", rtol=1e-6, atol=1e-9,
                       **tuned("petsc"))
    out = {"success": bool(dist.success), "partition": dist.info.get("partition"),
           "steps": [dist.stats.n_steps, serial.stats.n_steps]}
    for k in ("Vs", "Q", "V_wall", "V_centre", "z_front", "h"):
        a, b = np.asarray(dist[k], float)[1:], np.asarray(serial[k], float)[1:]
        out[k] = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
    say(out)


def jacobian() -> None:
    """The distributed matrix, row by row, against the serial Jacobian at a
    flowing state (every rank computes the same state serially first)."""
    from petsc4py import PETSc
    from mol.backends.petsc_mpi import partition

    whole = GranularChannel(PARAMS)
    u = mol.solve(whole, [0.0, 2.0], method="ida", rtol=1e-8, atol=1e-10).u_final
    serial = whole.pattern.to_csc(whole.jacobian(2.0, u)).tocsr()
    dm, patch, _ = partition(PETSc, whole, COMM, "jt_")
    local = whole.distributed(patch)
    J = dm.createMat()
    J.setPreallocationCOOLocal(local.jacobian_rows.astype(PETSc.IntType),
                               local.jacobian_cols.astype(PETSc.IntType))
    seen = dm.createLocalVec()
    seen.setArray(u[patch.seen])
    J.setValuesCOO(local.jacobian(2.0, seen.getArray(readonly=True)))
    ao = dm.getAO()
    r0, r1 = J.getOwnershipRange()
    worst, entries, missing = 0.0, 0, 0
    scale = np.abs(serial.data).max()
    natural_rows = ao.petsc2app(np.arange(r0, r1, dtype=PETSc.IntType))
    for petsc_row, row in zip(range(r0, r1), natural_rows):
        cols, vals = J.getRow(petsc_row)
        cols = ao.petsc2app(np.asarray(cols, dtype=PETSc.IntType))
        ref = serial.getrow(int(row))
        ref_map = dict(zip(ref.indices.tolist(), ref.data.tolist()))
        got = dict(zip(cols.tolist(), vals.tolist()))
        for c in set(ref_map) | set(got):
            if c not in got or c not in ref_map:
                missing += 1
                continue
            worst = max(worst, abs(got[c] - ref_map[c]) / scale)
            entries += 1
    entries = COMM.allreduce(entries)
    missing = COMM.allreduce(missing)
    worst = COMM.allreduce(worst, op=MPI.MAX)
    say({"entries": entries, "serial_nnz": int(serial.nnz), "missing": missing,
         "worst": worst, "global_rows": J.getSize()[0]})


class _FailsOnRank1(LocalChannel):
    def rhs(self, t, u_seen):
        if COMM.rank == 1 and t > 0.5:
            raise ArithmeticError("made to fail on rank 1")
        return super().rhs(t, u_seen)


class _Failing(GranularChannel):
    def distributed(self, patch):
        return _FailsOnRank1(self, patch)


def rank_failure() -> None:
    """An exception on one rank only ends the solve on both, without a
    hang: rank 1 raises its own, rank 0 a RankFailure with its message."""
    from mol.backends.petsc_mpi import RankFailure

    try:
        mol.solve(_Failing(PARAMS), TIMES, method="petsc", rtol=1e-6, atol=1e-9, comm=COMM)
        got = "no exception"
    except RankFailure as exc:
        got = f"RankFailure: {exc}"
    except ArithmeticError as exc:
        got = f"ArithmeticError: {exc}"
    said = COMM.gather(got)
    say({"said": said})


def api() -> None:
    """problems.granular.run(..., comm=COMM): every rank gets the whole
    result, equal to the run in one process; with out it is refused."""
    import problems.granular as granular
    from problems.granular.errors import InputError

    settings = dict(angle=28, grid=(12, 16), t_end=5, backend="petsc")
    dist = granular.run(**settings, comm=COMM)
    serial = granular.run(**settings)
    rel = max(float(np.max(np.abs(dist.solution[k] - serial.solution[k])[1:]
                          / np.abs(serial.solution[k][1:]))) for k in ("Vs", "Q"))
    ranks_rel = COMM.allreduce(rel, op=MPI.MAX)
    try:
        granular.run(**settings, comm=COMM, out="never_written")
        refused = None
    except InputError as exc:
        refused = str(exc)
    say({"rel": ranks_rel, "mpi_ranks": dist.solution.info.get("mpi_ranks"),
         "refused": refused})


if __name__ == "__main__":
    case = sys.argv[1]
    if case == "agreement":
        agreement(json.loads(sys.argv[2]) if len(sys.argv) > 2 else None)
    else:
        globals()[case]()
