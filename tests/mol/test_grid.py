"""Grid accessors that cannot be misread: a graded direction has no single
cell size, the rows holding a layer are named by where the layer lies, and
the flat cell ordering is ``k * ny + i``."""
from __future__ import annotations

import numpy as np
import pytest

from mol import Grid2D
from mol.grid import graded_faces


def graded():
    # fine (0.05) at z = 0, growing by 1.2 to 1.0 at z = 20; uniform in y
    return Grid2D.from_faces(np.linspace(0.0, 2.0, 5), graded_faces(20.0, 0.05, 1.0, 1.2))


def test_a_graded_direction_has_no_single_cell_size():
    g = graded()
    assert g.dy == pytest.approx(0.5)                  # uniform in y: one width
    with pytest.raises(ValueError, match="graded in z .*dz_cells.*dz_min.*dz_max.*row_heights"):
        g.dz
    assert g.dz_cells.shape == (g.nz,) and g.dz_cells.sum() == pytest.approx(20.0)
    assert g.dz_min == pytest.approx(g.dz_cells[0]) and g.dz_min < 0.06
    assert g.dz_max == pytest.approx(1.0, rel=0.02) and g.dz_max > 15 * g.dz_min


def test_row_heights_are_those_of_the_rows_holding_the_interval():
    g = graded()
    f = g.z_faces
    # an interval inside the first row: that row alone
    np.testing.assert_allclose(g.row_heights(0.0, 0.5 * f[1]), [f[1] - f[0]])
    # from the surface to just past the third face: rows 0, 1, 2
    np.testing.assert_allclose(g.row_heights(0.0, f[2] + 1e-9), np.diff(f)[:3])
    # the whole depth: every row; outside the grid: none
    assert g.row_heights(-1.0, 30.0).size == g.nz
    assert g.row_heights(25.0, 30.0).size == 0
    np.testing.assert_allclose(g.column_widths(0.1, 0.9), [0.5, 0.5])


def test_uniform_grid_keeps_its_sizes():
    g = Grid2D(4, 8, 0.0, 2.0, 0.0, 4.0)
    assert (g.dy, g.dz) == (0.5, 0.5)
    assert g.dy_min == g.dy_max == 0.5 and g.dz_min == g.dz_max == 0.5


def test_flat_index_runs_y_fastest():
    g = Grid2D(3, 2, 0.0, 3.0, 0.0, 2.0)
    u = np.arange(g.n, dtype=float)
    i, k = 2, 1
    assert g.index(i, k) == k * g.ny + i == 5
    assert u.reshape(g.nz, g.ny)[k, i] == u[g.index(i, k)]
    np.testing.assert_array_equal(g.index(np.arange(3), 0), [0, 1, 2])
