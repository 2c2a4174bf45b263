"""PETSc TS over several MPI ranks: one solve of a grid system whose
unknowns are partitioned by a DMDA (:mod:`mol.distributed`).

Each rank owns a rectangular patch of the (y, z) grid.  Before every
evaluation the ghosted local vector is refreshed from the neighbours
(``DMGlobalToLocal``, a halo of ``width`` cells: the larger of the system's
``stencil_width`` and the reach of its pattern); the rank's local system
gives the residual of its owned cells and the Jacobian values of its owned
rows, which fill its rows of the distributed AIJ matrix through
``MatSetValuesCOO`` (preallocated once from the local pattern in the DMDA's
local numbering, ``MatSetPreallocationCOOLocal``).

Linear solver.  PETSc's own LU is sequential, so under MPI a run that names
no ``-ksp_type`` or ``-pc_type`` gets :data:`DISTRIBUTED_LINEAR_SOLVER`:
GMRES preconditioned by additive Schwarz (each rank's patch grown by 4
cells, solved by LU), to a relative residual of 1e-10, so that the Newton
iterates are those of the serial LU to round-off (docs/parallel.md has the
measurements behind the choice).

Failures.  Every collective call happens on every rank in the same order.
An exception inside a callback on one rank does not leave the others
waiting: that rank hands PETSc NaN (its norms turn NaN on every rank, so the
nonlinear solve fails everywhere) and the exception is kept; at an output
time one reduction carries every rank's error and stop flags, so all ranks
stop together.  After the solve the ranks exchange what went wrong: the rank
that failed raises its own exception, the others :class:`RankFailure` with
its message.
"""
from __future__ import annotations

from time import perf_counter

import numpy as np

from ..distributed import Patch, comm_size, mpi_comm, stencil_reach
from .base import BackendOutcome
from .petsc_options import (STEP_OPTIONS, OptionScope, PetscOptionError, petsc_reason,
                            resolve_form)

#: The linear solver of a distributed run that names none (see the module
#: docstring).
DISTRIBUTED_LINEAR_SOLVER = [("ksp_type", "gmres"), ("pc_type", "asm"), ("pc_asm_overlap", "4"),
                             ("sub_pc_type", "lu"), ("ksp_rtol", "1e-10")]
#: Options that shape the partition (read by the DMDA).
PARTITION_OPTIONS = {"da_processors_x", "da_processors_y"}


def check_partition_options(PETSc, comm, pairs) -> None:
    """``-da_processors_x/y`` tried on a small DMDA over ``comm`` (every rank
    checks the same options, so this collective call is on every rank)."""
    shaping = [(n, v) for n, v in pairs if n in PARTITION_OPTIONS]
    size = comm_size(comm)
    with OptionScope(PETSc, shaping) as scope:
        dm = PETSc.DMDA().create(dim=2, sizes=(4 * size, 4 * size), dof=1, stencil_width=1,
                                 comm=comm, setup=False)
        try:
            dm.setOptionsPrefix(scope.prefix)
            dm.setFromOptions()
            dm.setUp()
        except PETSc.Error as exc:
            given = " ".join(f"-{n} {v}" for n, v in shaping)
            raise PetscOptionError(f"PETSc rejected {given!r} on {size} ranks: "
                                   f"{petsc_reason(exc)}; allowed processor counts whose "
                                   f"product is {size}") from None
        finally:
            dm.destroy()


#: Preconditioners whose PETSc implementation works on one process only
#: (a parallel one needs an external package: -pc_factor_mat_solver_type).
SEQUENTIAL_PCS = {"lu", "ilu", "cholesky", "icc"}


def check_parallel_solver(pairs, size: int) -> None:
    """Refuse a preconditioner that PETSc runs on one process only, before a
    run over ``size`` ranks starts."""
    given = dict(pairs)
    pc = given.get("pc_type")
    if pc in SEQUENTIAL_PCS and "pc_factor_mat_solver_type" not in given:
        raise PetscOptionError(
            f"PETSc option -pc_type {pc}: PETSc's own {pc.upper()} runs on one process, and "
            f"this run has {size} ranks; allowed on several ranks: -pc_type asm or bjacobi "
            f"with -sub_pc_type {pc} (each rank's block), gamg, redundant, or a parallel "
            f"package by -pc_factor_mat_solver_type")


class RankFailure(RuntimeError):
    """Another rank's exception, seen from this one."""


def with_linear_solver(pairs):
    """``pairs`` with :data:`DISTRIBUTED_LINEAR_SOLVER` first when they name
    neither a KSP nor a PC type."""
    names = {n for n, _ in pairs}
    if names & {"ksp_type", "pc_type"}:
        return list(pairs)
    return DISTRIBUTED_LINEAR_SOLVER + list(pairs)


def partition(PETSc, system, comm, prefix: str, ownership=None):
    """The DMDA of ``system.grid`` over ``comm`` and this rank's :class:`Patch`;
    ``ownership``: the cells per rank along y and z (default: PETSc's
    choice, or ``-da_processors_x/y``)."""
    grid = system.grid
    if grid is None or grid.ny * grid.nz != system.n:
        raise ValueError("a distributed solve needs a grid system (grid.ny * grid.nz == n)")
    width = max(int(system.stencil_width), stencil_reach(system.pattern, grid.ny))
    shape = {}
    if ownership is not None:
        ly, lz = ownership
        if sum(ly) != grid.ny or sum(lz) != grid.nz or len(ly) * len(lz) != mpi_comm(comm).Get_size():
            raise ValueError(f"ownership {ownership!r} does not partition the {grid.ny} x "
                             f"{grid.nz} grid over {mpi_comm(comm).Get_size()} ranks")
        if min(ly + lz) < width:
            raise ValueError(f"ownership {ownership!r}: every rank needs at least the halo "
                             f"width ({width}) of cells along y and z")
        shape = {"proc_sizes": (len(ly), len(lz)), "ownership_ranges": (ly, lz)}
    dm = PETSc.DMDA().create(dim=2, sizes=(grid.ny, grid.nz), dof=1, stencil_width=width,
                             stencil_type=PETSc.DMDA.StencilType.BOX, comm=comm, setup=False,
                             **shape)
    dm.setOptionsPrefix(prefix)
    dm.setFromOptions()
    dm.setUp()
    (i0, i1), (k0, k1) = dm.getRanges()
    (g0, g1), (h0, h1) = dm.getGhostRanges()
    c = mpi_comm(comm)
    patch = Patch(grid.ny, grid.nz, (i0, i1), (k0, k1), (g0, g1), (h0, h1),
                  int(c.Get_rank()), int(c.Get_size()))
    return dm, patch, width


class _KeepsFirstError:
    """``_guard(fn, *args)``: ``fn(*args)``, or ``None`` with the first
    exception kept in ``error`` instead of raised (see the module docstring:
    a rank never raises alone inside the solve)."""

    error: BaseException | None = None

    def _guard(self, fn, *args):
        try:
            return fn(*args)
        except BaseException as exc:
            if self.error is None:
                self.error = exc
            return None


class _Callbacks(_KeepsFirstError):
    """The functions TS calls, on this rank's patch.  An exception is kept
    (``error``) and the rank's output poisoned with NaN instead of raised."""

    def __init__(self, counted, local, dm, n_owned) -> None:
        self.counted = counted
        self.local = local
        self.dm = dm
        self.loc = dm.createLocalVec()
        self.n_owned = n_owned
        rows, cols = local.jacobian_rows, local.jacobian_cols
        self.diag = np.flatnonzero(rows == cols)

    def _seen(self, U):
        self.dm.globalToLocal(U, self.loc)
        return self.loc.getArray(readonly=True)

    def _rhs(self, t, U):
        u = self._seen(U)      # collective: before anything that may fail here
        if self.error is not None:
            return np.full(self.n_owned, np.nan)
        c = self.counted
        c.n_rhs += 1
        start = perf_counter()
        f = self._guard(self.local.rhs, t, u)
        c.rhs_time += perf_counter() - start
        return np.full(self.n_owned, np.nan) if f is None else f

    def _jac(self, t, U):
        u = self._seen(U)
        n = self.local.jacobian_rows.size
        if self.error is not None:
            return np.full(n, np.nan)
        c = self.counted
        c.n_jac += 1
        start = perf_counter()
        v = self._guard(self.local.jacobian, t, u)
        c.jac_time += perf_counter() - start
        return np.full(n, np.nan) if v is None else v

    def rhs_function(self, ts, t, U, F):
        F.setArray(self._rhs(t, U))

    def rhs_jacobian(self, ts, t, U, J, P):
        P.setValuesCOO(self._jac(t, U))

    def ifunction(self, ts, t, U, Udot, F):
        f = self._rhs(t, U)
        F.setArray(Udot.getArray(readonly=True) - f)

    def ijacobian(self, ts, t, U, Udot, shift, J, P):
        vals = -self._jac(t, U)
        vals[self.diag] += shift
        P.setValuesCOO(vals)


class _Outputs(_KeepsFirstError):
    """What the post-step hook records through: the local system's observables
    reduced over the ranks, then the recorder (and its observers) on every
    rank, then one reduction of the stop and error flags."""

    def __init__(self, recorder, local, cb, dm, comm, owned, n) -> None:
        self.recorder = recorder
        self.owned, self.n = owned, n
        self.local = local
        self.cb = cb
        self.comm = comm
        self.glob = dm.createGlobalVec()

    def step(self, t) -> None:
        self._guard(self.recorder.step, t)

    def _gathered(self, t, value):
        """The whole state on rank 0 (this rank's part elsewhere) when an
        observer keeps the state at ``t`` (``wants_state(t)``, the same on
        every rank), else this rank's owned part."""
        wanted = any(getattr(ob, "wants_state", lambda t: False)(t)
                     for ob in self.recorder.observers)
        if not wanted:
            return value
        parts = self.comm.gather((self.owned, np.array(value)), root=0)
        if self.comm.Get_rank() != 0:
            return value
        whole = np.empty(self.n)
        for cells, values in parts:
            whole[cells] = values
        return whole

    def record(self, t, value) -> bool:
        from mpi4py import MPI

        self.glob.setArray(value)
        u = self.cb._seen(self.glob)
        local = self.local
        parts = self._guard(local.observable_parts, t, u)
        sums = np.zeros(local.n_sum_parts + 1)
        maxima = np.full(local.n_max_parts, -np.inf)
        if parts is None:
            sums[-1] = 1.0
        else:
            sums[:-1], maxima[:] = parts
        self.comm.Allreduce(MPI.IN_PLACE, sums, op=MPI.SUM)
        self.comm.Allreduce(MPI.IN_PLACE, maxima, op=MPI.MAX)
        stop = False
        state = self._gathered(t, value)
        if sums[-1] == 0:
            obs = self._guard(local.observables_from_parts, t, sums[:-1], maxima)
            if obs is not None:
                stop = bool(self._guard(self.recorder.record, t, state, obs))
        flags = np.array([float(stop), float(self.error is not None or self.cb.error is not None)])
        self.comm.Allreduce(MPI.IN_PLACE, flags, op=MPI.MAX)
        return bool(flags.any())


def raise_any_failure(comm, errors) -> None:
    """Exchange the ranks' exceptions (``errors``: this rank's, or ``None``);
    if any rank has one, the first such rank raises it and the others
    :class:`RankFailure` with its message.  Collective."""
    mine = next((e for e in errors if e is not None), None)
    said = comm.allgather(None if mine is None else f"{type(mine).__name__}: {mine}")
    first = next((r for r, s in enumerate(said) if s is not None), None)
    if first is None:
        return
    if mine is not None and comm.Get_rank() == first:
        raise mine
    raise RankFailure(f"rank {first} of {len(said)} failed: {said[first]}")


def describe(patch: Patch, dm, width: int) -> dict:
    """What ``run.json`` records of the partition: the number of ranks, the
    processor grid and the cells per processor along y and z."""
    px, pz = dm.getProcSizes()[:2]
    ly, lz = dm.getOwnershipRanges()[:2]
    return {"mpi_ranks": patch.size, "partition": {
        "processors_y": int(px), "processors_z": int(pz), "halo_width": width,
        "cells_y": [int(v) for v in ly], "cells_z": [int(v) for v in lz]}}


def run(PETSc, counted, times, u0, rtol, atol, options, recorder, pairs, comm,
        drive, first_step, scope_factory, configure_ts) -> BackendOutcome:
    """One distributed solve (called by :func:`mol.backends.petsc_ts.run`
    when its ``comm`` has more than one rank)."""
    system = counted.uncounted
    if getattr(system, "distributed", None) is None:
        raise ValueError(f"{type(system).__name__} has no distributed(patch) method: it can "
                         f"run in one process only")
    mask = system.algebraic_mask
    if mask is not None and np.any(mask):
        raise ValueError("a distributed solve takes an ODE system; this one has algebraic "
                         "components (a DAE), which run in one process")
    c = mpi_comm(comm)
    pairs = with_linear_solver(pairs)
    form = resolve_form(options["form"], pairs)
    t0, t_end = float(times[0]), float(times[-1])
    with scope_factory(pairs) as scope:
        dm, patch, width = partition(PETSc, system, comm, scope.prefix, options["ownership"])
        local = system.distributed(patch)
        J = dm.createMat()
        J.setOptionsPrefix(scope.prefix)
        J.setPreallocationCOOLocal(local.jacobian_rows.astype(PETSc.IntType),
                                   local.jacobian_cols.astype(PETSc.IntType))
        J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        J.setValuesCOO(np.zeros(local.jacobian_rows.size))
        cb = _Callbacks(counted, local, dm, patch.n_owned)
        ts = PETSc.TS().create(comm=comm)
        ts.setOptionsPrefix(scope.prefix)
        ts.setDM(dm)
        u = dm.createGlobalVec()
        owned = patch.owned

        def as_vec(x):
            v = u.duplicate()
            v.setArray(np.broadcast_to(np.asarray(x, float), (system.n,))[owned])
            return v

        configure_ts(PETSc, ts, u, cb, J, form, t0, rtol, atol, dae=False, as_vec=as_vec)
        ksp = ts.getSNES().getKSP()
        ksp.setType(PETSc.KSP.Type.GMRES)
        ts.setFromOptions()
        try:
            u.setArray(np.asarray(u0, float)[owned])
            ts.setMaxTime(t_end)
            ts.setMaxSteps(int(options["max_steps"]))
            if not {n for n, _ in pairs} & STEP_OPTIONS:
                ts.setTimeStep(float(options["first_step"]) or
                               first_step(system, t0, u0, rtol, atol, t_end - t0))
            outputs = _Outputs(recorder, local, cb, dm, c, owned, system.n)
            failed = None
            try:
                outcome = drive(PETSc, ts, u, cb, times, outputs)
            except BaseException as exc:      # every rank must reach the exchange below
                failed = exc
            raise_any_failure(c, [cb.error, outputs.error, failed])
            outcome.extra.update(form=form, ts_type=ts.getType(), **describe(patch, dm, width),
                                 petsc_options=" ".join(
                                     "-" + n + ("" if v is None else " " + v) for n, v in pairs),
                                 ksp_type=ksp.getType(), pc_type=ksp.getPC().getType())
            return outcome
        finally:
            ts.destroy()
            J.destroy()
            u.destroy()
            dm.destroy()
