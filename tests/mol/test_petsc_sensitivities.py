"""Forward sensitivities of the PETSc TS backend (``sensitivities=True``,
mol.backends.petsc_sensitivity) on problems whose derivative in the
parameters is known exactly."""
from __future__ import annotations

import numpy as np
import petsc4py  # noqa: F401  (a missing petsc4py is a failure, not a skip)
import pytest

import mol
from mol.backends.petsc_options import PetscOptionError
from mol.sparsity import SparsityPattern

TIMES = np.linspace(0.0, 2.0, 5)


class Decay(mol.SemiDiscreteSystem):
    """``du_i/dt = -k_i u_i``, ``u(0) = (1, 2)``: ``du_i/dk_j = -t u_i(0)
    e^(-k_i t)`` for ``i == j``, else 0 (time and ``k`` in the same unit
    system: ``k`` per unit time)."""

    parameter_names = ("k0", "k1")
    observable_names = ("total",)
    n = 2
    pattern = SparsityPattern.from_coo(2, np.arange(2), np.arange(2))

    def __init__(self, sign: float = 1.0) -> None:
        self.k = np.array([1.0, 3.0])
        self.sign = sign               # -1: a deliberately wrong d rhs / dk

    def rhs(self, t, u):
        return -self.k * u

    def jacobian(self, t, u):
        return -self.k.copy()

    def rhs_parameter_jacobian(self, t, u):
        return self.sign * np.diag(-np.asarray(u))

    def observables(self, t, u):
        return {"total": float(np.sum(u))}

    def initial_state(self):
        return np.array([1.0, 2.0])

    def exact(self, t):
        t = np.asarray(t, float)[:, None]
        return np.stack([np.diag(v) for v in -t * self.initial_state() * np.exp(-self.k * t)])


@pytest.mark.parametrize("rtol", [1e-4, 1e-6])
def test_decay_sensitivities_match_the_exact_derivative_within_rtol(rtol):
    """The error of du/dk at every output time is at most rtol times its
    largest value (measured: 0.17 rtol at 1e-4 and 1e-6, Crank-Nicolson
    with basic adaptivity, the default of a sensitivity run); the
    observable total = u0 + u1, linear in u, has d total/dk_j = S_jj."""
    system = Decay()
    sol = mol.solve(system, TIMES, method="petsc", rtol=rtol, atol=rtol * 1e-3,
                    sensitivities=True)
    assert sol.success and sol.info["ts_type"] == "cn"
    assert sol.parameter_names == ("k0", "k1")
    exact = system.exact(sol.t)
    assert sol.sensitivities.shape == (TIMES.size, 2, 2)
    scale = np.max(np.abs(exact))
    assert np.max(np.abs(sol.sensitivities - exact)) <= rtol * scale
    total = sol.observable_sensitivities["total"]
    assert total.shape == (TIMES.size, 2)
    assert np.max(np.abs(total - exact.sum(axis=1))) <= rtol * scale


def test_a_wrong_parameter_jacobian_is_seen():
    """The same check on a system whose d rhs / dk has the wrong sign fails
    (the test above can fail)."""
    system = Decay(sign=-1.0)
    sol = mol.solve(system, TIMES, method="petsc", rtol=1e-6, atol=1e-9, sensitivities=True)
    exact = Decay().exact(sol.t)
    assert np.max(np.abs(sol.sensitivities - exact)) > 0.1 * np.max(np.abs(exact))


def test_beuler_in_the_rhs_form_and_types_without_a_good_forward_step_refused():
    """Backward Euler in the RHS form (TSSetRHSJacobianP) carries the
    sensitivities too, within its own (first-order) state error; BDF (no
    forward step) and adaptive RK (measured wrong: mol.backends.petsc_sensitivity)
    are refused before the run, naming the types allowed."""
    system = Decay()
    sol = mol.solve(system, TIMES, method="petsc", rtol=1e-4, atol=1e-7, sensitivities=True,
                    form="rhs", petsc="-ts_type beuler -ts_adapt_type basic")
    assert sol.info["form"] == "rhs"
    exact = system.exact(sol.t)
    state_error = np.max(np.abs(sol["total"] - (np.exp(-sol.t) + 2 * np.exp(-3 * sol.t))))
    # the derivative of the discrete solution: its error on the scale of the state's
    assert np.max(np.abs(sol.sensitivities - exact)) <= 2 * state_error
    for ts_type in ("bdf", "rk"):
        with pytest.raises(PetscOptionError, match=f"'{ts_type}' is not allowed .*; allowed "
                                                   f"-ts_type theta, beuler, cn"):
            mol.solve(system, TIMES, method="petsc", sensitivities=True,
                      petsc=f"-ts_type {ts_type}")


def test_a_system_without_parameters_is_refused():
    class Plain(Decay):
        parameter_names = ()

    with pytest.raises(ValueError, match="parameter_names"):
        mol.solve(Plain(), TIMES, method="petsc", sensitivities=True)
