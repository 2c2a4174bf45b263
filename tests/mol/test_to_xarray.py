"""Array observables in a dataset: every axis named and with a coordinate,
from the system's declaration or the grid axis of the same length."""
from __future__ import annotations

import numpy as np
import pytest

import mol


class Profiles(mol.SemiDiscreteSystem):
    """du/dt = -u on a 3 x 5 grid with array observables along z, along y,
    along neither (4 values) and one declared by name."""

    def __init__(self, declared=None):
        self.grid = mol.Grid2D.from_faces([0.0, 1.0, 2.0, 4.0], np.linspace(0.0, 5.0, 6) ** 1.5)
        self.n = self.grid.n
        self.pattern = mol.SparsityPattern.box_stencil(self.grid, 1)
        self.observable_dims = declared or {"spectrum": ("mode",)}

    def rhs(self, t, u):
        return -u

    def initial_state(self):
        return np.ones(self.n)

    def observables(self, t, u):
        field = u.reshape(self.grid.nz, self.grid.ny)
        return {"total": float(u.sum()), "column": field[:, 0].copy(), "row": field[0].copy(),
                "quad": u[:4].copy(), "spectrum": np.abs(np.fft.rfft(field[:, 0]))[:2]}


def test_array_observables_get_named_dims_with_coordinates():
    system = Profiles()
    sol = mol.solve(system, np.linspace(0.0, 1.0, 3), method="cvode", rtol=1e-8, keep_fields=True)
    ds = sol.to_xarray()
    g = system.grid
    assert ds["total"].dims == ("time",)
    assert ds["column"].dims == ("time", "z") and ds["row"].dims == ("time", "y")
    np.testing.assert_allclose(ds["z"], g.z_centres)       # graded: the cells' centres
    np.testing.assert_allclose(ds["y"], g.y_centres)
    assert ds["quad"].dims == ("time", "quad_0")
    np.testing.assert_array_equal(ds["quad_0"], np.arange(4))
    assert ds["spectrum"].dims == ("time", "mode")
    assert ds["u"].dims == ("time", "z", "y")
    # selection by coordinate reads the same numbers as the solution
    np.testing.assert_allclose(ds["column"].sel(z=g.z_centres[2]).values,
                               sol["column"][:, 2])
    np.testing.assert_allclose(ds["column"].isel(time=-1), np.exp(-1.0), rtol=1e-6)
    for dim in ds.dims:
        assert dim in ds.coords, dim                          # no coordinate-less dimension


def test_a_declaration_that_does_not_fit_is_refused():
    sol = mol.solve(Profiles({"column": ("a", "b")}), [0.0, 0.1], method="cvode")
    with pytest.raises(ValueError, match="'column' has 1 axes besides time"):
        sol.to_xarray()
    sol = mol.solve(Profiles({"row": ("z",)}), [0.0, 0.1], method="cvode")
    with pytest.raises(ValueError, match="'row' has 3 values along 'z'; the grid's z axis has 5"):
        sol.to_xarray()
