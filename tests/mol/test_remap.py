"""The conservative remap between tensor-product grids (mol.remap): the
integral is kept, a linear field is reproduced, the same grid is the
identity, no new extrema, and second-order convergence on graded grids."""
from __future__ import annotations

import numpy as np
import pytest

from mol.grid import Grid2D, graded_faces
from mol.remap import limited_slopes, remap, remap_1d


def averages(faces, primitive):
    """Exact cell averages of the function whose antiderivative is ``primitive``."""
    f = np.asarray(faces)
    return (primitive(f[1:]) - primitive(f[:-1])) / np.diff(f)


GRADED = graded_faces(30.0, 0.05, 1.0, 1.2, layers=[(12.0, 0.125)])


@pytest.mark.parametrize("target", [np.linspace(0, 30, 41), np.linspace(0, 30, 403),
                                    graded_faces(30.0, 0.02, 0.5, 1.1)])
def test_the_integral_is_kept_and_a_linear_field_reproduced(target):
    v = np.exp(-0.1 * (0.5 * (GRADED[1:] + GRADED[:-1])))
    out = remap_1d(GRADED, v, target, "even", "odd")
    assert abs(out @ np.diff(target) / (v @ np.diff(GRADED)) - 1) < 1e-13
    lin = averages(GRADED, lambda z: 2 * z + 0.15 * z ** 2)           # 2 + 0.3 z
    got = remap_1d(GRADED, lin, target)
    assert np.abs(got - averages(target, lambda z: 2 * z + 0.15 * z ** 2)).max() < 1e-11


def test_the_same_grid_is_the_identity():
    g = Grid2D.from_faces(graded_faces(9.5, 0.1, 0.75, 1.2, reverse=True), GRADED)
    v = np.random.default_rng(1).random((g.nz, g.ny))
    assert np.array_equal(remap(g, v, g), v)
    # the arithmetic itself is the identity to rounding
    shifted = GRADED.copy()
    shifted[1:-1] *= 1 + 1e-15
    assert np.abs(remap_1d(GRADED, v[:, 0], shifted) - v[:, 0]).max() < 1e-12


def test_no_new_extrema_and_rest_beyond_the_source():
    z = np.linspace(0, 10, 21)
    step = np.where(0.5 * (z[1:] + z[:-1]) < 4, 1.0, 0.0)    # a front: V >= 0, at most 1
    out = remap_1d(z, step, np.linspace(0, 15, 37), "even", "odd")
    assert out.min() >= 0 and out.max() <= 1
    assert np.all(out[np.linspace(0, 15, 37)[:-1] >= 10] == 0)  # beyond the source: rest
    s = limited_slopes(z, step, "even", "odd")
    assert s[0] == 0 and s[-1] == 0


def test_second_order_on_graded_grids():
    prim = lambda z: 5 * np.sin(z / 5) + z      # V = cos(z / 5) + 1
    target = np.linspace(0, 30, 61)
    errs = []
    for r in (1, 2, 4):
        src = graded_faces(30.0, 0.2 / r, 2.0 / r, 1.3 ** (1 / r), layers=[(12.0, 0.5 / r)])
        errs.append(np.abs(remap_1d(src, averages(src, prim), target, "even", "linear")
                           - averages(target, prim)).max())
    assert errs[0] / errs[1] > 3 and errs[1] / errs[2] > 3, errs


def test_a_two_dimensional_remap_keeps_the_integral_over_the_common_extent():
    a = Grid2D.from_faces(graded_faces(9.5, 0.1, 0.75, 1.2, reverse=True), GRADED)
    b = Grid2D(ny=12, nz=50, y_lo=0, y_hi=9.5, z_lo=0, z_hi=30)
    yc, zc = np.meshgrid(a.y_centres, a.z_centres)
    v = np.exp(-zc / 4) * (1 - 0.02 * yc ** 2)
    out = remap(a, v, b, ends=(("even", "odd"), ("even", "linear")))
    assert out.shape == (50, 12)
    total = lambda g, w: float(g.z_widths @ w @ g.y_widths)
    assert abs(total(b, out) / total(a, v) - 1) < 1e-13
