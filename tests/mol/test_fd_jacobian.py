"""A system without a Jacobian of its own: every backend that needs one gets
the coloured finite-difference Jacobian of its right-hand side in its
pattern, gives the same answer as with the analytic one, and says so."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from mol.system import CountingSystem, has_analytic_jacobian


class _Reaction(mol.SemiDiscreteSystem):
    """``u_t = D lap(u) - u^2`` on a 4 x 5 grid, zero-flux walls: nonlinear,
    mildly stiff, with its analytic Jacobian in the box pattern."""

    observable_names = ("mean", "corner")

    def __init__(self, diffusion: float = 5.0) -> None:
        self.grid = mol.Grid2D(4, 5, 0.0, 1.0, 0.0, 1.25)
        self.n = self.grid.n
        self.pattern = mol.SparsityPattern.box_stencil(self.grid, 1)
        g = self.grid
        rows, cols, vals = [], [], []
        for k in range(g.nz):
            for i in range(g.ny):
                for di, dk, h in ((1, 0, g.dy), (-1, 0, g.dy), (0, 1, g.dz), (0, -1, g.dz)):
                    if 0 <= i + di < g.ny and 0 <= k + dk < g.nz:
                        c, nb = int(g.index(i, k)), int(g.index(i + di, k + dk))
                        rows += [c, c]
                        cols += [nb, c]
                        vals += [diffusion / h ** 2, -diffusion / h ** 2]
        import scipy.sparse as sp
        self.lap = sp.csr_matrix((vals, (rows, cols)), shape=(self.n, self.n))
        self._diag = self.pattern.slots(np.arange(self.n), np.arange(self.n))
        self._lap_values = np.zeros(self.pattern.nnz)
        coo = self.lap.tocoo()
        np.add.at(self._lap_values, self.pattern.slots(coo.row, coo.col), coo.data)

    def rhs(self, t, u):
        return self.lap @ u - u ** 2

    def jacobian(self, t, u):
        vals = self._lap_values.copy()
        vals[self._diag] -= 2 * u
        return vals

    def initial_state(self):
        y, z = np.meshgrid(self.grid.y_centres, self.grid.z_centres)
        return (1.0 + y + 2 * z).ravel()

    def observables(self, t, u):
        return {"mean": float(u.mean()), "corner": float(u[0])}


class _NoJacobian(_Reaction):
    """The same system with no Jacobian: the base class's placeholder."""

    jacobian = mol.SemiDiscreteSystem.jacobian


class _RaisesNotImplemented(_Reaction):
    def jacobian(self, t, u):
        raise NotImplementedError


def test_the_fd_jacobian_matches_the_analytic_one():
    system = _Reaction()
    u = system.initial_state()
    counted = CountingSystem(_NoJacobian())
    assert has_analytic_jacobian(system) and not has_analytic_jacobian(_NoJacobian())
    fd = counted.jacobian(0.0, u)
    np.testing.assert_allclose(fd, system.jacobian(0.0, u), rtol=1e-7, atol=1e-7)
    assert counted.n_jac == 1 and counted.n_rhs == 0
    assert counted.fd_colours == int(system.pattern.column_colouring().max()) + 1
    assert counted.fd_rhs == 2 * counted.fd_colours


@pytest.mark.parametrize("method,options", [("cvode", {}), ("ida", {}), ("petsc", {}),
                                            ("scipy-bdf", {}), ("beuler", {"dt": 0.002})])
def test_every_backend_solves_without_a_jacobian_and_says_so(method, options):
    times = np.linspace(0.0, 0.5, 6)
    rtol, atol = 1e-8, 1e-10
    exact = mol.solve(_Reaction(), times, method=method, rtol=rtol, atol=atol, **options)
    for system in (_NoJacobian(), _RaisesNotImplemented()):
        fd = mol.solve(system, times, method=method, rtol=rtol, atol=atol, **options)
        assert fd.success, fd.message
        assert fd.stats.n_jac > 0
        colours = int(system.pattern.column_colouring().max()) + 1
        assert fd.info["jacobian"] == f"coloured finite differences ({colours} colours)"
        assert fd.info["jacobian_fd_rhs_calls"] == 2 * colours * fd.stats.n_jac
        np.testing.assert_allclose(fd["mean"], exact["mean"], rtol=1e-6)
        np.testing.assert_allclose(fd["corner"], exact["corner"], rtol=1e-6)
    assert "jacobian" not in exact.info


def test_a_piecewise_solve_keeps_the_note():
    system = _NoJacobian()
    sol = mol.solve_piecewise([(system, 0.2), (system, 0.4)], np.linspace(0, 0.4, 5),
                              method="cvode")
    assert sol.success and sol.info["jacobian"].startswith("coloured finite differences")


def test_a_solution_as_a_dataset():
    system = _NoJacobian()
    times = np.linspace(0.0, 0.5, 6)
    sol = mol.solve(system, times, method="cvode", keep_fields=True)
    ds = sol.to_xarray(final_state=True, grid=False)
    np.testing.assert_array_equal(ds["time"], sol.t)
    np.testing.assert_array_equal(ds["mean"], sol["mean"])
    assert ds["mean"].dims == ("time",)
    np.testing.assert_array_equal(ds["u_final"], sol.fields[-1])
    assert ds["u"].dims == ("time", "unknown")
    assert ds.attrs["method"] == "cvode" and ds.attrs["success"] == 1
    assert ds.attrs["stats_n_jac"] == sol.stats.n_jac
    assert "coloured finite differences" in ds.attrs["info"]
    on_grid = sol.to_xarray(final_state=True, grid=system.grid)
    assert on_grid["u_final"].dims == ("z", "y")
    assert sol.to_xarray()["u"].dims == ("time", "z", "y")      # the system's grid by default
    np.testing.assert_array_equal(on_grid["u_final"].values.ravel(), sol.u_final)
    np.testing.assert_array_equal(on_grid["y"], system.grid.y_centres)
    bare = mol.solve(system, times, method="ida").to_xarray()
    assert set(bare.data_vars) == {"mean", "corner"}
