"""The nonlinear-solve convergence test of the PETSc TS backend.

PETSc's own SNES test (``-snes_rtol 1e-8``, ``-snes_stol 1e-8``) knows
nothing of the time step's error test: it iterates Newton until the
residual has fallen by eight orders, which on the stiff start from rest
costs about three Jacobians and LU factorisations per step.  SUNDIALS
stops Newton as soon as the correction is small in the weighted RMS norm
of the error test (weights ``atol + rtol |u|``, in the units of the
unknowns), because a Newton error well below the local error tolerance is
invisible to the step.  :class:`WeightedNewtonTest` is that test for SNES:

* iteration 1 (fresh Jacobian, convergence rate unknown): converged when
  the correction ``||du||_w <= eps``;
* iteration m >= 2: with the observed rate ``r = ||du_m||_w /
  ||du_{m-1}||_w`` the remaining error is about ``||du_m||_w r / (1 - r)``;
  converged when ``r < 1`` and ``||du_m||_w min(1, r / (1 - r)) <= eps``;
  a growing correction is left to SNES (its line search and ``-snes_max_it``:
  a divergence test on the rate, as CVODE's, stalled the runs at the onset);
* a NaN or infinite correction is a divergence.

``eps`` is in units of the error test's tolerance (the step passes the
error test at a weighted norm of 1), :data:`NEWTON_EPS`.  The test is
installed before ``setFromOptions``, so ``-snes_convergence_test default``
brings PETSc's own back, and options that set PETSc's own tolerances
(:data:`OWN_TEST_OPTIONS`) keep PETSc's test.
"""
from __future__ import annotations

import numpy as np

#: Newton is converged when its remaining error is below this fraction of
#: the error test's tolerance (SUNDIALS uses 0.1 in CVODE, 0.33 in IDA).
#: 0.1 here let BDF carry Newton errors into its history at the onset: on the
#: default grid at 28 deg, rtol 1e-4, 648 Jacobians for 120 steps, against
#: 244 for 95 at 0.01 (and 339 for 95 with PETSc's own test); 0.001 is no better.
NEWTON_EPS = 0.01
#: Options after which SNES keeps PETSc's own convergence test.
OWN_TEST_OPTIONS = {"snes_rtol", "snes_atol", "snes_stol", "snes_convergence_test"}


class WeightedNewtonTest:
    """SNES convergence test in the weighted RMS norm of the error test
    (module docstring).  ``rtol`` and ``atol``: the run's tolerances, each a
    float or a PETSc vector of the solution's layout (atol in the units of
    the unknowns).  Built on vector operations, so that over several MPI
    ranks the norm is the global one."""

    def __init__(self, PETSc, rtol, atol, eps: float | None = None) -> None:
        self.reason = PETSc.SNES.ConvergedReason
        self.norm_2 = PETSc.NormType.NORM_2
        self.rtol, self.atol = rtol, atol
        self.eps = float(NEWTON_EPS if eps is None else eps)
        self.prev = None      # the iterate before the last correction
        self.work = None
        self.last = None      # the weighted norm of the previous correction

    def _weighted_norm(self, dx, x) -> float:
        """``sqrt(mean((dx / (atol + rtol |x|))^2))``; overwrites ``dx``."""
        w = self.work
        x.copy(w)
        w.abs()
        if isinstance(self.rtol, float):
            w.scale(self.rtol)
        else:
            w.pointwiseMult(w, self.rtol)
        if isinstance(self.atol, float):
            w.shift(self.atol)
        else:
            w.axpy(1.0, self.atol)
        dx.pointwiseDivide(dx, w)
        return float(dx.norm(self.norm_2)) / float(np.sqrt(dx.getSize()))

    def __call__(self, snes, it, norms):
        x = snes.getSolution()
        if self.prev is None:
            self.prev, self.work = x.duplicate(), x.duplicate()
        if it == 0:
            x.copy(self.prev)
            self.last = None
            fnorm = norms[2]
            return self.reason.CONVERGED_FNORM_ABS if fnorm == 0 else self.reason.ITERATING
        # the correction actually taken (after any line search), from the iterates
        self.prev.aypx(-1.0, x)                      # prev <- x - prev
        d = self._weighted_norm(self.prev, x)
        x.copy(self.prev)
        if not np.isfinite(d):
            return self.reason.DIVERGED_FUNCTION_NANORINF
        last, self.last = self.last, d
        if last is None:
            return self.reason.CONVERGED_USER if d <= self.eps else self.reason.ITERATING
        rate = d / last if last > 0 else 0.0
        # a growing correction is no divergence here: the line search of
        # PETSc's Newton often takes a few growing corrections into the
        # switch of the regularised yield, and then converges
        if rate < 1 and d * min(1.0, rate / (1.0 - rate)) <= self.eps:
            return self.reason.CONVERGED_USER
        return self.reason.ITERATING


def install(PETSc, ts, rtol, atol):
    """Give the SNES of ``ts`` a :class:`WeightedNewtonTest`, unless the
    options under the solver's prefix set PETSc's own tolerances (read
    without marking them used); returns the test or None.  ``rtol``,
    ``atol``: floats or vectors of the solution's layout."""
    prefix = ts.getOptionsPrefix() or ""
    given = {k[len(prefix):] for k in PETSc.Options().getAll() if k.startswith(prefix)}
    if given & OWN_TEST_OPTIONS:
        return None
    test = WeightedNewtonTest(PETSc, rtol, atol)
    ts.getSNES().setConvergenceTest(test)
    return test
