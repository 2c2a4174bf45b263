"""``linear_solver=sparse-gmres``: GMRES preconditioned by SuperLU's LU of the
iteration matrix in a fill-reducing ordering computed once for the pattern
(:class:`mol.backends.fixed_order_lu.FixedOrderLU`).  Its factors solve
exactly, its runs give the band solver's solution within tolerance on a
2-D reaction-diffusion grid, the ordering is computed once per run (a spy on
the ordering and on SuperLU's calls), and refused options name the
parameter and what is allowed."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

import mol
from mol import SparsityPattern
from mol.backends import fixed_order_lu
from mol.backends.fixed_order_lu import FixedOrderLU


def grid_pattern(ny: int, nz: int, far: bool = False) -> SparsityPattern:
    """The 5-point stencil on ``ny x nz`` cells, ``y`` fastest (bandwidths
    ``ny``); ``far`` adds one entry coupling the first and last unknowns."""
    i, k = np.meshgrid(np.arange(ny), np.arange(nz), indexing="ij")
    i, k = i.ravel(), k.ravel()
    rows, cols = [i + ny * k], [i + ny * k]
    for di, dk in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        ok = (i + di >= 0) & (i + di < ny) & (k + dk >= 0) & (k + dk < nz)
        rows.append((i + ny * k)[ok])
        cols.append((i + di + ny * (k + dk))[ok])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    n = ny * nz
    if far:
        rows, cols = np.append(rows, [n - 1, 0]), np.append(cols, [0, n - 1])
    return SparsityPattern.from_coo(n, rows, cols)


class ReactionDiffusion(mol.SemiDiscreteSystem):
    """``u' = D lap(u) - u^3 + s(y, z)`` on the unit square, ``ny x nz``
    cells, zero-flux walls (dimensionless; ``D = 1``): stiff (the diffusion's
    eigenvalues reach ``-8 D / h^2``) and nonlinear, with the 5-point
    pattern."""

    def __init__(self, ny: int = 12, nz: int = 15) -> None:
        self.ny, self.nz, self.n = ny, nz, ny * nz
        self.pattern = grid_pattern(ny, nz)
        h2 = (1.0 / ny) ** -2, (1.0 / nz) ** -2
        i, k = np.meshgrid(np.arange(ny), np.arange(nz), indexing="ij")
        i, k = i.ravel(), k.ravel()
        rows, cols, vals = [], [], []
        for di, dk, w in ((1, 0, h2[0]), (-1, 0, h2[0]), (0, 1, h2[1]), (0, -1, h2[1])):
            ok = (i + di >= 0) & (i + di < ny) & (k + dk >= 0) & (k + dk < nz)
            me, other = (i + ny * k)[ok], (i + di + ny * (k + dk))[ok]
            rows += [me, me]
            cols += [other, me]
            vals += [np.full(me.size, w), np.full(me.size, -w)]
        self.rows, self.cols = np.concatenate(rows), np.concatenate(cols)
        self.vals = np.concatenate(vals)
        self.lap_slots = self.pattern.slots(self.rows, self.cols)
        self.diag = self.pattern.slots(np.arange(self.n), np.arange(self.n))
        self.source = 50.0 * np.sin(np.pi * (i + 0.5) / ny) * np.cos(np.pi * (k + 0.5) / nz)
        self.L = self.pattern.to_csc(np.bincount(self.lap_slots, self.vals,
                                                 minlength=self.pattern.nnz))

    def rhs(self, t, u):
        return self.L @ u - u ** 3 + self.source

    def jacobian(self, t, u):
        values = np.bincount(self.lap_slots, self.vals, minlength=self.pattern.nnz)
        values[self.diag] -= 3.0 * u ** 2
        return values

    def initial_state(self):
        return np.zeros(self.n)

    def observables(self, t, u):
        return {"u": np.array(u)}


TIMES = np.linspace(0.0, 1.0, 11)


@pytest.mark.parametrize("far", [False, True])
def test_the_fixed_order_lu_solves_exactly_in_its_one_ordering(far):
    """``D - hg J`` for two Jacobians and two ``hg``, with a diagonal holding
    zeros (a DAE's mass matrix): the solves equal the dense solve to
    round-off, and every factorisation uses the ordering made at the start."""
    rng = np.random.default_rng(3)
    pattern = grid_pattern(7, 9, far=far)
    lu = FixedOrderLU(pattern)
    assert sorted(lu.order) == list(range(pattern.n))           # a permutation
    mass = np.ones(pattern.n)
    mass[::5] = 0.0
    for hg in (0.3, 2.0):
        values = rng.standard_normal(pattern.nnz)
        values[pattern.slots(np.arange(pattern.n), np.arange(pattern.n))] -= 6.0
        lu.factor(values, hg, diagonal=mass)
        b = rng.standard_normal(pattern.n)
        dense = np.diag(mass) - hg * pattern.to_csc(values).toarray()
        np.testing.assert_allclose(lu.solve(b), np.linalg.solve(dense, b), rtol=1e-10, atol=1e-12)
    assert lu.n_factor == 2 and lu.n_orderings == 1
    assert lu.bytes == fixed_order_lu.ENTRY_BYTES * lu.fill > 0


@pytest.mark.parametrize("method", ["ida", "cvode"])
def test_sparse_gmres_gives_the_band_solution(method):
    """The reaction-diffusion run (180 unknowns, bandwidths 12) with the band
    LU and with sparse-gmres: the same solution within the tolerance."""
    tol = dict(rtol=1e-8, atol=1e-10)
    band = mol.solve(ReactionDiffusion(), TIMES, method=method, linear_solver="band", **tol)
    gmres = mol.solve(ReactionDiffusion(), TIMES, method=method, linear_solver="sparse-gmres",
                      **tol)
    assert band.success and gmres.success, (band.message, gmres.message)
    assert "sparse LU" in gmres.info["linear_solver"]
    assert gmres.stats.n_lin_setups > 1
    u_band, u_gmres = band["u"], gmres["u"]
    assert np.max(np.abs(u_band[-1])) > 0.1                      # it has moved from rest
    np.testing.assert_allclose(u_gmres, u_band, rtol=1e-6, atol=1e-8)


def test_sparse_gmres_takes_band_gmres_steps():
    """Both precondition IDA's GMRES by an exact LU of the same matrix, so
    every Newton system is solved alike: the same steps and set-ups, and
    solutions equal to round-off (an inexact LU would change the steps)."""
    tol = dict(rtol=1e-8, atol=1e-10)
    band = mol.solve(ReactionDiffusion(), TIMES, method="ida", linear_solver="band-gmres", **tol)
    sparse = mol.solve(ReactionDiffusion(), TIMES, method="ida", linear_solver="sparse-gmres",
                       **tol)
    assert (sparse.stats.n_steps, sparse.stats.n_lin_setups) == (band.stats.n_steps,
                                                                 band.stats.n_lin_setups)
    np.testing.assert_allclose(sparse["u"], band["u"], rtol=0, atol=1e-9)


def test_the_ordering_is_computed_once_per_run(monkeypatch):
    """Spies on the ordering and on SuperLU: one ordering for the run, and
    every factorisation of the run's set-ups in the natural order of the
    ordered matrix (SuperLU computes no ordering of its own there)."""
    orderings, specs = [], []
    ordering, splu = fixed_order_lu.fill_reducing_order, spla.splu

    def spy_ordering(matrix):
        orderings.append(matrix.shape)
        return ordering(matrix)

    def spy_splu(matrix, permc_spec=None, **kw):
        specs.append(permc_spec)
        return splu(matrix, permc_spec=permc_spec, **kw)

    monkeypatch.setattr(fixed_order_lu, "fill_reducing_order", spy_ordering)
    monkeypatch.setattr(spla, "splu", spy_splu)
    sol = mol.solve(ReactionDiffusion(), TIMES, method="ida", linear_solver="sparse-gmres",
                    rtol=1e-8, atol=1e-10)
    assert sol.success
    setups = sol.stats.n_lin_setups
    assert setups >= 5
    assert orderings == [(180, 180)]
    assert specs.count(fixed_order_lu.ORDERING) == 1
    assert specs.count("NATURAL") == setups == len(specs) - 1


def test_refused_options_name_the_parameter_and_what_is_allowed():
    # the factors of 180 unknowns take some 30 kB: a bound of 1,000 bytes refuses
    with pytest.raises(mol.UnknownOptionError,
                       match=r"sparse-gmres needs 0\.0\d+ MB .*lu_max_bytes = 1000"):
        mol.solve(ReactionDiffusion(), TIMES, method="ida", linear_solver="sparse-gmres",
                  lu_max_bytes=1000)
    assert mol.solve(ReactionDiffusion(), TIMES[:3], method="ida",
                     linear_solver="sparse-gmres", lu_max_bytes=10 ** 6).success
    with pytest.raises(mol.UnknownOptionError, match=r"lu_max_bytes.*integer >= 1"):
        mol.check_options("ida", {"lu_max_bytes": 0})
    with pytest.raises(mol.UnknownOptionError, match=r"linear_solver.*sparse-gmres"):
        mol.check_options("ida", {"linear_solver": "superlu"})
    with pytest.raises(mol.UnknownOptionError,
                       match=r"sparse-gmres is invalid with jacobian = saved.*jacobian = current"):
        mol.check_options("cvode", {"linear_solver": "sparse-gmres", "jacobian": "saved"})


def test_auto_takes_the_band_lu_up_to_its_limit_and_sparse_gmres_above():
    """IDA's ``auto``: the direct band LU within ``band_max_unknowns``,
    sparse-gmres above it, and SuperLU_MT when sparse-gmres's factors would
    pass ``lu_max_bytes`` (auto is never refused)."""
    short = TIMES[:3]
    within = mol.solve(ReactionDiffusion(), short, method="ida")
    assert within.info["linear_solver"].startswith("band (")
    above = mol.solve(ReactionDiffusion(), short, method="ida", band_max_unknowns=100)
    assert above.info["linear_solver"].startswith("sparse-gmres")
    capped = mol.solve(ReactionDiffusion(), short, method="ida", band_max_unknowns=100,
                       lu_max_bytes=1000)
    assert capped.success and capped.info["linear_solver"].startswith("sparse (")
    # CVODE's preconditioner (jacobian = current): the band LU within the
    # limit, the sparse LU in its one ordering above
    cvode = {k: mol.solve(ReactionDiffusion(), short, method="cvode", band_max_unknowns=k)
             for k in (6000, 100)}
    assert "band LU" in cvode[6000].info["linear_solver"]
    assert "sparse LU" in cvode[100].info["linear_solver"]
    # CVODE's direct solvers (its saved Jacobian) keep SuperLU_MT above the limit
    saved = mol.solve(ReactionDiffusion(), short, method="cvode", jacobian="saved",
                      band_max_unknowns=100)
    assert saved.info["linear_solver"].startswith("sparse (")
