"""Forward sensitivities of the state with respect to a system's parameters,
integrated by PETSc TS alongside the solution (``TSForwardSetSensitivities``).

For ``du/dt = f(t, u; p)`` with ``u(t0)`` independent of ``p``, the
sensitivities ``S = du/dp`` (shape ``(n, p)``) obey ``dS/dt = (df/du) S +
df/dp``, ``S(t0) = 0``.  TS integrates them with the state's own steps and
Newton matrices (the same discrete scheme, so ``S`` is the exact derivative
of the discrete solution on those steps; the steps themselves are chosen
from the state's error alone).  The system supplies ``df/dp`` as
``rhs_parameter_jacobian(t, u)``, a dense array of shape ``(n, p)``, the
parameters named by its ``parameter_names`` (p names, in column order).

Which TS types can.  Only the types with a forward step: ``theta`` (and its
``beuler`` and ``cn``) and ``rk``.  PETSc's BDF, the backend's default
method, has none: ``TSSolve`` stops with error 56 "No method forwardstep for
TS of type bdf".  ``rk`` is refused too: with adaptive steps its
sensitivities are wrong beyond its tolerance (measured on du/dt = -k u, t
to 2: 9e-3 of du/dk at rtol 1e-7 with ``-ts_adapt_type basic``, against
5e-9 with fixed steps of 1e-3 and 2e-9 for Crank-Nicolson at rtol 1e-8).  A sensitivity run
without ``-ts_type`` therefore takes :data:`DEFAULT_PAIRS` (Crank-Nicolson
with PETSc's basic step adaptivity), and one naming a type without a forward
step is refused before it starts.

petsc4py 3.26 binds ``TSSetRHSJacobianP`` and ``TSSetIJacobianP`` but not
``TSForwardSetSensitivities``: that one call goes through ctypes to the
PETSc library petsc4py itself loaded (:func:`_forward_set_sensitivities`).

Units: ``S[i, j]`` is in units of ``u_i`` per unit of parameter ``j``.
"""
from __future__ import annotations

import ctypes

import numpy as np

#: TS types whose step integrates forward sensitivities (``ts->ops->forwardstep``).
FORWARD_TYPES = ("theta", "beuler", "cn")
#: The method of a sensitivity run whose options name no ``-ts_type``: PETSc's
#: BDF has no forward step (module docstring).
DEFAULT_PAIRS = [("ts_type", "cn"), ("ts_adapt_type", "basic")]


def sensitivity_pairs(pairs: list) -> list:
    """The PETSc options of a sensitivity run: ``pairs`` (the user's), after
    :data:`DEFAULT_PAIRS` when they name no ``-ts_type``; a type without a
    forward step is a :class:`ValueError` naming the ones that have it."""
    names = dict(pairs)
    if "ts_type" not in names:
        return DEFAULT_PAIRS + list(pairs)
    if names["ts_type"] not in FORWARD_TYPES:
        raise ValueError(f"sensitivities=True: PETSc TS type {names['ts_type']!r} is not allowed "
                         f"(bdf has no forward step, adaptive rk's are wrong); allowed -ts_type "
                         f"{', '.join(FORWARD_TYPES)} "
                         f"(default for sensitivities: cn with -ts_adapt_type basic)")
    return list(pairs)


def parameter_names(system) -> tuple:
    """The parameters of ``system`` (the wrapped one, :class:`mol.system.CountingSystem`
    ``uncounted``) and a check that it can give ``df/dp``."""
    inner = getattr(system, "uncounted", system)
    names = tuple(getattr(inner, "parameter_names", ()) or ())
    if not names or not callable(getattr(inner, "rhs_parameter_jacobian", None)):
        raise ValueError("sensitivities=True needs a system with parameter_names (one or more) "
                         "and rhs_parameter_jacobian(t, u) -> array (n, p) (mol.system)")
    return names


def _forward_set_sensitivities(PETSc, ts, nump: int, S) -> None:
    # petsc4py's extension module links the PETSc library: dlsym through it
    # finds the library's own symbol in the process's one copy
    lib = ctypes.CDLL(PETSc.__file__)
    fn = lib.TSForwardSetSensitivities
    int_t = ctypes.c_int64 if np.dtype(PETSc.IntType).itemsize == 8 else ctypes.c_int32
    fn.argtypes = [ctypes.c_void_p, int_t, ctypes.c_void_p]
    fn.restype = ctypes.c_int
    err = fn(ctypes.c_void_p(ts.handle), nump, ctypes.c_void_p(S.handle))
    if err:
        raise RuntimeError(f"TSForwardSetSensitivities returned PETSc error {err}")


class ForwardSensitivities:
    """The dense matrices and the ``df/dp`` callback of one run's TS, and the
    sensitivities kept at each output time (:meth:`keep`)."""

    def __init__(self, PETSc, ts, system, cb, form: str) -> None:
        self.names = parameter_names(system)
        self.inner = getattr(system, "uncounted", system)
        self.cb = cb
        n, p = int(system.n), len(self.names)
        self.n, self.p = n, p
        self.rows = np.arange(n, dtype=PETSc.IntType)
        self.cols = np.arange(p, dtype=PETSc.IntType)
        comm = PETSc.COMM_SELF
        self.Jp = PETSc.Mat().createDense((n, p), comm=comm)
        self.Jp.setUp()
        self.S = PETSc.Mat().createDense((n, p), comm=comm)
        self.S.setUp()
        self.S.zeroEntries()                 # u(t0) does not depend on the parameters
        self.S.assemble()
        if form == "rhs":
            ts.setRHSJacobianP(self._rhs_jacobian_p, self.Jp)
        else:                                # F = M u' - f: dF/dp = -df/dp
            ts.setIJacobianP(self._ijacobian_p, self.Jp)
        _forward_set_sensitivities(PETSc, ts, p, self.S)
        self.t: list = []
        self.u: list = []
        self.values: list = []

    def _dfdp(self, t, U) -> np.ndarray:
        a = np.asarray(self.inner.rhs_parameter_jacobian(float(t), U.getArray(readonly=True)),
                       float)
        if a.shape != (self.n, self.p):
            raise ValueError(f"rhs_parameter_jacobian returned shape {a.shape}, expected "
                             f"({self.n}, {self.p})")
        return a

    def _fill(self, A, values) -> None:
        A.setValues(self.rows, self.cols, np.ascontiguousarray(values).ravel())
        A.assemble()

    def _rhs_jacobian_p(self, ts, t, U, A):
        self.cb._guard(lambda: self._fill(A, self._dfdp(t, U)))

    def _ijacobian_p(self, ts, t, U, Udot, shift, A):
        self.cb._guard(lambda: self._fill(A, -self._dfdp(t, U)))

    def keep(self, t: float, u) -> None:
        """Keep ``S`` and the state ``u`` (an array) at the output time ``t``."""
        self.t.append(float(t))
        self.u.append(np.array(u, float))
        self.values.append(np.array(self.S.getDenseArray(readonly=True), float))

    def result(self) -> dict:
        """What the run hands back (:func:`mol.solve` turns it into the
        solution's ``sensitivities``)."""
        return {"names": self.names, "t": np.array(self.t), "u": np.array(self.u),
                "S": np.array(self.values).reshape(len(self.values), self.n, self.p)}

    def destroy(self) -> None:
        self.Jp.destroy()
        self.S.destroy()
