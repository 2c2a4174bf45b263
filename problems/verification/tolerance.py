"""What rtol buys on each adaptive backend: the global error per unit rtol
on two linear problems whose semi-discrete solution is known exactly.

``decay``
    ``u_i' = -k_i u_i`` with ``k = (1, 10, 1000)``, ``u(0) = 1``, to t = 2:
    a stiff diagonal system (the toolkit's linear test problem).
``heat``
    The heat equation ``u_t = u_yy + u_zz`` on the unit square with
    insulated walls, 16 x 16 cells, started from the sum of the Fourier
    modes (1, 1) and (5, 3), to t = 0.05.  Each cell-centred cosine mode is
    an eigenvector of the discrete Laplacian with eigenvalue
    ``-(4/h^2) (sin^2(pi a h/2) + sin^2(pi b h/2))``, so the solution of the
    semi-discrete system is exact: the error measured is the time
    integration's alone.

The error of a run is ``max |u - u_exact|`` over the output times and the
unknowns, divided by rtol (both problems start at a state of size 1; atol
is ``1e-6 rtol``, so the control is relative).  Units: none (the problems
are dimensionless).
"""
from __future__ import annotations

import numpy as np

import mol

#: The adaptive methods measured: label -> (mol method, options).
METHODS = {
    "cvode": ("cvode", {}),
    "ida": ("ida", {}),
    "scipy-bdf": ("scipy-bdf", {}),
    "scipy-radau": ("scipy-radau", {}),
    "scipy-lsoda": ("scipy-lsoda", {}),
    "petsc bdf": ("petsc", {}),
    "petsc bdf 4": ("petsc", {"petsc": "-ts_type bdf -ts_bdf_order 4"}),
    "petsc rosw": ("petsc", {"petsc": "-ts_type rosw"}),
    "petsc arkimex": ("petsc", {"petsc": "-ts_type arkimex"}),
}
#: The relative tolerances of the measurement.
RTOLS = (1e-4, 1e-6, 1e-8)


class Decay(mol.SemiDiscreteSystem):
    """``u' = -k u`` (diagonal), ``u(0) = 1``; exact ``exp(-k t)``."""

    observable_names = ("u",)

    def __init__(self, k=(1.0, 10.0, 1000.0)) -> None:
        self.k = np.asarray(k, dtype=float)
        self.n = self.k.size
        self.pattern = mol.SparsityPattern.from_coo(self.n, np.arange(self.n), np.arange(self.n))

    def rhs(self, t, u):
        return -self.k * u

    def jacobian(self, t, u):
        return -self.k.copy()

    def initial_state(self):
        return np.ones(self.n)

    def exact(self, t):
        return np.exp(-np.outer(np.atleast_1d(t), self.k))

    def observables(self, t, u):
        return {"u": np.array(u)}


class Heat(mol.SemiDiscreteSystem):
    """The 5-point heat equation on ``cells x cells`` (module docstring),
    with its constant Jacobian in a box-stencil pattern."""

    observable_names = ("u",)
    MODES = ((1, 1), (5, 3))

    def __init__(self, cells: int = 16) -> None:
        self.grid = mol.Grid2D(cells, cells, 0.0, 1.0, 0.0, 1.0)
        self.n, self.h = self.grid.n, 1.0 / cells
        self.pattern = mol.SparsityPattern.box_stencil(self.grid, 1)
        y, z = np.meshgrid(self.grid.y_centres, self.grid.z_centres)
        self.modes = [(np.cos(a * np.pi * y) * np.cos(b * np.pi * z)).ravel()
                      for a, b in self.MODES]
        self.rates = [4 / self.h ** 2 * (np.sin(a * np.pi * self.h / 2) ** 2 +
                                         np.sin(b * np.pi * self.h / 2) ** 2)
                      for a, b in self.MODES]
        # the Jacobian's values: the operator applied to unit vectors, once
        eye = np.eye(self.n)
        dense = np.array([self.rhs(0.0, e) for e in eye]).T
        self._jac = dense[self.pattern.indices, self.pattern.cols]

    def rhs(self, t, u):
        u = u.reshape(self.grid.nz, self.grid.ny)
        fy = np.pad(np.diff(u, axis=1), ((0, 0), (1, 1)))    # zero flux through the walls
        fz = np.pad(np.diff(u, axis=0), ((1, 1), (0, 0)))
        return ((np.diff(fy, axis=1) + np.diff(fz, axis=0)) / self.h ** 2).ravel()

    def jacobian(self, t, u):
        return self._jac.copy()

    def initial_state(self):
        return sum(self.modes)

    def exact(self, t):
        t = np.atleast_1d(t)[:, None]
        return sum(m[None, :] * np.exp(-r * t) for m, r in zip(self.modes, self.rates))

    def observables(self, t, u):
        return {"u": np.array(u)}


PROBLEMS = {"decay": (Decay, np.linspace(0.0, 2.0, 9)),
            "heat": (Heat, np.linspace(0.0, 0.05, 6))}


def error_per_rtol(problem: str, label: str, rtol: float) -> tuple[float, int]:
    """``(max |u - u_exact| / rtol, steps)`` of method ``label`` of
    :data:`METHODS` on ``problem`` of :data:`PROBLEMS` at ``rtol``
    (atol ``1e-6 rtol``).  Raises if the run fails."""
    make, times = PROBLEMS[problem]
    system = make()
    method, options = METHODS[label]
    sol = mol.solve(system, times, method=method, rtol=rtol, atol=1e-6 * rtol, throw=True,
                    **options)
    error = float(np.max(np.abs(sol["u"] - system.exact(times))))
    return error / rtol, int(sol.stats.n_steps)
