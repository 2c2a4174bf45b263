"""The heat equation u_t = u_yy + u_zz on the unit square with insulated
walls, on mol alone: a finite-volume system with its grid and pattern and no
Jacobian (the backends build the coloured finite-difference one), solved on
CVODE, IDA, PETSc and Crank-Nicolson against the analytic decay of a Fourier
mode, u = cos(pi y) cos(pi z) exp(-2 pi^2 t).  Without petsc4py the PETSc
solve is skipped, with one line saying so.  ``--quick``: a coarser grid."""
import sys

import numpy as np

import mol


class Heat(mol.SemiDiscreteSystem):
    observable_names = ("amplitude",)

    def __init__(self, cells: int) -> None:
        self.grid = mol.Grid2D(cells, cells, 0.0, 1.0, 0.0, 1.0)
        self.n, self.h = self.grid.n, 1.0 / cells
        self.pattern = mol.SparsityPattern.box_stencil(self.grid, 1)
        y, z = np.meshgrid(self.grid.y_centres, self.grid.z_centres)
        self.mode = (np.cos(np.pi * y) * np.cos(np.pi * z)).ravel()

    def rhs(self, t, u):
        u = u.reshape(self.grid.nz, self.grid.ny)
        fy = np.pad(np.diff(u, axis=1), ((0, 0), (1, 1)))    # zero flux through the walls
        fz = np.pad(np.diff(u, axis=0), ((1, 1), (0, 0)))
        return ((np.diff(fy, axis=1) + np.diff(fz, axis=0)) / self.h ** 2).ravel()

    def initial_state(self):
        return self.mode.copy()

    def observables(self, t, u):
        return {"amplitude": float(u @ self.mode / (self.mode @ self.mode))}


def main(quick: bool) -> float:
    system, t_end = Heat(12 if quick else 40), 0.05 if quick else 0.1
    times = np.linspace(0.0, t_end, 6)
    exact = np.exp(-2 * np.pi ** 2 * times)
    # the grid's error: the discrete decay rate is 2 pi^2 (1 - (pi h)^2 / 12 + ...)
    allowed = 2 * np.pi ** 2 * t_end * (np.pi * system.h) ** 2 / 12 * 1.5 + 1e-5
    worst = 0.0
    for method, options in (("cvode", {}), ("ida", {}), ("petsc", {}), ("cn", {"dt": 1e-4})):
        try:
            sol = mol.solve(system, times, method=method, rtol=1e-8, atol=1e-10, throw=True,
                            **options)
        except mol.BackendUnavailableError as why:      # PETSc is an optional extra
            print(f"{method:6s} skipped: {why}")
            continue
        error = float(np.max(np.abs(sol["amplitude"] - exact) / exact))
        print(f"{method:6s} max relative error {error:.2e} (allowed {allowed:.1e}); "
              f"Jacobian: {sol.info['jacobian']}")
        assert error < allowed, (method, error)
        worst = max(worst, error)
    return worst


if __name__ == "__main__":
    main("--quick" in sys.argv[1:])
