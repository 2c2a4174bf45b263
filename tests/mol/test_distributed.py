"""The pieces of a distributed solve that need no MPI: a rank's patch, the
halo a pattern needs, and the restriction of an operator to a patch."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from mol import Grid2D, SparsityPattern
from mol.distributed import Patch, comm_size, restrict_rows, stencil_reach
from mol.option_specs import Ownership


def _patch():
    # a 5 x 4 grid; this rank owns columns 2..4 and rows 1..2, sees a halo of 1
    return Patch(5, 4, (2, 5), (1, 3), (1, 5), (0, 4), rank=1, size=4)


def test_patch_cells_in_natural_order():
    p = _patch()
    assert p.owned.tolist() == [7, 8, 9, 12, 13, 14]
    assert p.n_owned == 6 and p.n_seen == 16
    assert np.all(np.diff(p.seen) > 0)
    assert p.seen[p.owned_in_seen()].tolist() == p.owned.tolist()


@pytest.mark.parametrize("width", [1, 2, 3])
def test_the_reach_of_a_box_stencil_is_its_width(width):
    grid = Grid2D(7, 6, 0.0, 1.0, 0.0, 1.0)
    assert stencil_reach(SparsityPattern.box_stencil(grid, width), grid.ny) == width


def test_a_row_reaching_past_the_halo_is_refused():
    p = _patch()
    m = sp.lil_matrix((1, 20))
    m[0, 13] = 1.0
    assert restrict_rows(m, p, "G").shape == (1, 16)
    m[0, 19] = 1.0           # (i=4, k=3) is seen; (i=0, k=0) = 0 is not
    m[0, 0] = 1.0
    with pytest.raises(ValueError, match="G reaches beyond the halo"):
        restrict_rows(m, p, "G")


def test_no_communicator_is_one_rank():
    assert comm_size(None) == 1


def test_ownership_spec():
    assert Ownership()([[6, 6], [16]]) == ((6, 6), (16,))
    assert Ownership()(None) is None
    for bad in ([[0, 12], [16]], [[6, 6]], "6,6", [[], [16]]):
        with pytest.raises(ValueError, match="cells per rank"):
            Ownership()(bad)
