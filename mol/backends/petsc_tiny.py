"""What :func:`mol.backends.petsc_ts.validate` runs the user's PETSc options
on before a run: a tiny system, with PETSc's printing discarded."""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys

import numpy as np

from ..grid import Grid2D
from ..sparsity import SparsityPattern
from ..system import SemiDiscreteSystem


@contextlib.contextmanager
def stdout_discarded():
    """Point file descriptor 1 at /dev/null (PETSc prints from C)."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class TinySystem(SemiDiscreteSystem):
    """u' = -u on a 3 x 3 grid with the box pattern: enough for PETSc to read
    every option that a real run would read."""

    def __init__(self) -> None:

        self.grid = Grid2D(3, 3, 0.0, 1.0, 0.0, 1.0)
        self.n = 9
        self.pattern = SparsityPattern.box_stencil(self.grid, 1)
        self._diag = self.pattern.slots(np.arange(9), np.arange(9))

    def rhs(self, t, u):
        return -np.asarray(u)

    def jacobian(self, t, u):
        vals = np.zeros(self.pattern.nnz)
        vals[self._diag] = -1.0
        return vals
