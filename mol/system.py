"""The semi-discrete system interface that every integrator backend consumes.

A system knows its unknowns, its right-hand side, its Jacobian values in a fixed
pattern and how to turn a state into observables.  It knows nothing of
integrators; integrators know nothing of the physics behind it.  Times are in
the system's own time unit, which every backend and :func:`mol.solve` use as
given.

Contract a system must meet
---------------------------
Required (:func:`mol.solve` refuses a system without one, naming it):

1. ``n`` (int) unknowns; ``pattern`` is a :class:`~mol.sparsity.SparsityPattern`
   of shape ``(n, n)`` derived from the stencil.
2. ``rhs(t, u)`` returns ``du/dt`` as a new float array of shape ``(n,)``; it
   never modifies ``u``.  ``t`` is a float in the system's time unit, ``u``
   a float array of shape ``(n,)``; on a :class:`~mol.grid.Grid2D` with one
   unknown per cell, ``u[grid.index(i, k)] = u[k * ny + i]`` (``y``
   fastest), so ``u.reshape(nz, ny)`` is the field as ``[z, y]``.

Optional:

3. ``jacobian(t, u)`` returns ``d rhs / du`` as CSC values aligned with
   ``pattern.indices`` (shape ``(pattern.nnz,)``); entries outside the pattern
   are structurally zero.  A system may leave it out (or not override the
   base class's, or raise :class:`NotImplementedError`): a backend that needs
   a Jacobian then gets the coloured finite-difference one of ``rhs`` in
   ``pattern`` (:func:`mol.jacobian.fd_jacobian`, central differences, two
   evaluations of ``rhs`` per colour), and the solution says so in
   ``info["jacobian"]``.
4. ``initial_state()`` returns the state at the initial time, shape ``(n,)``.
   Required unless :func:`mol.solve` is given ``u0``, which then wins (the
   method is not called).
5. ``observables(t, u)`` returns a dict of named float scalars or arrays, the
   same keys and shapes for every state; ``observable_names`` lists them.
   Without it the solution's ``observables`` is ``{}`` (keep the states
   with ``keep_fields=True``).  An array observable may name its axes in
   ``observable_dims`` (``{name: (dim, ...)}``) for
   :meth:`mol.Solution.to_xarray`.
6. ``describe()`` returns a JSON-serialisable dict of everything that defines
   the system (parameters, grid, regularisation) for provenance records; an
   application reads it, :func:`mol.solve` does not.

Optional attributes a backend reads (:data:`OPTIONAL_ATTRIBUTES` holds the
value a system that does not set one is taken to have):

7. ``algebraic_mask`` is ``None`` for an ODE system, or a boolean array of shape
   ``(n,)`` marking algebraic components of a DAE (read by IDA, PETSc TS and
   the fixed-step methods, which refuse a DAE).
8. ``grid`` is ``None``, or a :class:`~mol.grid.Grid2D` whose cells carry the
   unknowns one each in its order (``grid.ny * grid.nz == n``): PETSc TS then
   lays the system out on a DMDA of that shape.  A system whose unknowns are
   not one per cell may still name its grid; the backends check the count.
9. ``stencil_width`` (int, default 1) is the reach of the stencil in cells,
   the width of the DMDA's box stencil.

For forward sensitivities (``method="petsc", sensitivities=True``;
:mod:`mol.sensitivity`):

10. ``parameter_names`` (a tuple of ``p`` names) and
    ``rhs_parameter_jacobian(t, u)``, ``d rhs / dp`` as a dense array of
    shape ``(n, p)`` (units of ``du/dt`` per unit of each parameter); and,
    optional, ``observable_sensitivities(t, u, S)``, each observable's total
    derivative given ``S = du/dp``.

What a backend reads
--------------------
A backend receives the system wrapped in :class:`CountingSystem` and reads
exactly ``n``, ``pattern``, the optional attributes above, ``rhs`` and
``jacobian`` from it, nothing else; a sensitivity run reads item 10 from the
wrapped system (``uncounted``), and :func:`mol.solve` its observables'
sensitivities.  :func:`mol.solve` itself calls
``initial_state`` (without ``u0``) and ``observables`` (through its
:class:`~mol.solving.Recorder`, where a system has them).
"""
from __future__ import annotations

import weakref
from time import perf_counter

import numpy as np

from .jacobian import fd_jacobian
from .sparsity import SparsityPattern

#: The attributes a backend may read besides ``rhs`` and ``jacobian``.
REQUIRED_ATTRIBUTES = ("n", "pattern")
#: The optional attributes a backend may read, with the value a system that
#: does not set one is taken to have.
OPTIONAL_ATTRIBUTES = {"algebraic_mask": None, "grid": None, "stencil_width": 1}


def system_attribute(system, name: str):
    """The contract's attribute ``name`` of ``system``: its own value, or the
    default of :data:`OPTIONAL_ATTRIBUTES` for an optional one it lacks.
    Raises for a name outside the contract."""
    if name in REQUIRED_ATTRIBUTES:
        return getattr(system, name)
    if name in OPTIONAL_ATTRIBUTES:
        return getattr(system, name, OPTIONAL_ATTRIBUTES[name])
    raise AttributeError(f"{name!r} is not an attribute of the system contract (mol.system)")


class SemiDiscreteSystem:
    """Base class of semi-discrete systems ``du/dt = f(t, u)``; see the module
    docstring for the contract.  Subclasses set ``n`` and ``pattern`` and
    implement ``rhs`` and ``jacobian``."""

    n: int
    pattern: SparsityPattern
    algebraic_mask: np.ndarray | None = OPTIONAL_ATTRIBUTES["algebraic_mask"]
    grid = OPTIONAL_ATTRIBUTES["grid"]
    stencil_width: int = OPTIONAL_ATTRIBUTES["stencil_width"]
    observable_names: tuple[str, ...] = ()

    def rhs(self, t: float, u: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def jacobian(self, t: float, u: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n)

    def observables(self, t: float, u: np.ndarray) -> dict:
        return {}

    def describe(self) -> dict:
        return {"n": self.n, "nnz": self.pattern.nnz}


def has_analytic_jacobian(system) -> bool:
    """Whether ``system`` defines a Jacobian of its own: a ``jacobian`` that
    is not the base class's placeholder."""
    method = getattr(type(system), "jacobian", None)
    if method is None:
        return callable(getattr(system, "jacobian", None))
    return method is not SemiDiscreteSystem.jacobian


#: The column colouring of each pattern the finite-difference Jacobian has
#: used, kept while the pattern lives (a piecewise solve builds one
#: :class:`CountingSystem` per segment on the same pattern).
_COLOURINGS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _colouring(pattern: SparsityPattern) -> np.ndarray:
    try:
        return _COLOURINGS[pattern]
    except (KeyError, TypeError):
        colour = pattern.column_colouring()
        try:
            _COLOURINGS[pattern] = colour
        except TypeError:                  # a pattern that cannot be weakly referenced
            pass
        return colour


class _Forwarded:
    """A contract attribute of :class:`CountingSystem`, read from the wrapped
    system on each access (:func:`system_attribute`)."""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, wrapper, owner=None):
        if wrapper is None:
            return self
        return system_attribute(wrapper.uncounted, self.name)


class CountingSystem:
    """What a backend receives as ``system``: the contract's attributes of the
    wrapped system (see the module docstring) and its ``rhs`` and
    ``jacobian``, whose calls are counted (``n_rhs``, ``n_jac``) and timed
    (``rhs_time``, ``jac_time``, seconds).

    ``uncounted`` is the wrapped system itself, for an evaluation that is the
    backend's set-up rather than the integration (PETSc's first-step
    estimate), which the counters leave out.

    A system without a Jacobian of its own (:func:`has_analytic_jacobian`,
    or one whose ``jacobian`` raises :class:`NotImplementedError`) gets the
    coloured finite-difference Jacobian of its ``rhs`` in its pattern:
    ``fd_colours`` is then the number of colours (``None`` while the
    analytic one serves) and ``fd_rhs`` counts the evaluations of ``rhs``
    it made (not in ``n_rhs``; their time is in ``jac_time``)."""

    n = _Forwarded()
    pattern = _Forwarded()
    algebraic_mask = _Forwarded()
    grid = _Forwarded()
    stencil_width = _Forwarded()

    def __init__(self, system) -> None:
        self.uncounted = system
        self.n_rhs = 0
        self.n_jac = 0
        self.rhs_time = 0.0
        self.jac_time = 0.0
        self.fd_colours: int | None = None
        self.fd_rhs = 0
        self.n_failed_evaluations = 0
        self.last_failed_evaluation: tuple[float, str] | None = None
        self._analytic = has_analytic_jacobian(system)

    def rhs(self, t, u):
        self.n_rhs += 1
        start = perf_counter()
        try:
            return self.uncounted.rhs(t, u)
        except FloatingPointError as exc:
            return self._failed_evaluation("right-hand side", t, exc)
        finally:
            self.rhs_time += perf_counter() - start

    def _failed_evaluation(self, what: str, t, exc) -> np.ndarray:
        """NaN in place of a value the system could not compute at a trial
        state (it raised :class:`FloatingPointError`: an inner solve that did
        not converge, say).  Integrators treat a NaN as a failed nonlinear
        iteration and retry the step smaller, where an exception raised
        through scikit-sundae's callbacks would end the run; a state that
        keeps failing ends it at its own time with the reason
        (:meth:`failure_note`)."""
        self.n_failed_evaluations += 1
        self.last_failed_evaluation = (float(t), f"{what}: {exc}")
        if what == "Jacobian":
            return np.full(self.pattern.nnz, np.nan)
        return np.full(self.n, np.nan)

    def failure_note(self) -> str:
        """What a failure message adds when evaluations failed: how many, the
        last time and reason ('' when none did)."""
        if not self.n_failed_evaluations:
            return ""
        t, why = self.last_failed_evaluation
        many = "s" * (self.n_failed_evaluations > 1)
        return (f"; {self.n_failed_evaluations} evaluation{many} of the system failed "
                f"(the last at t = {t:.6g}, {why})")

    def jacobian(self, t, u):
        self.n_jac += 1
        start = perf_counter()
        try:
            if self._analytic:
                try:
                    return self.uncounted.jacobian(t, u)
                except NotImplementedError:
                    self._analytic = False
            return self._fd_jacobian(t, u)
        except FloatingPointError as exc:
            return self._failed_evaluation("Jacobian", t, exc)
        finally:
            self.jac_time += perf_counter() - start

    def _fd_jacobian(self, t, u) -> np.ndarray:
        """The coloured central-difference Jacobian of ``rhs`` at ``(t, u)``,
        CSC values in ``pattern``."""
        pattern = self.pattern
        colour = _colouring(pattern)
        self.fd_colours = int(colour.max()) + 1 if colour.size else 0

        def f(v):
            self.fd_rhs += 1
            return np.asarray(self.uncounted.rhs(t, v), dtype=float)

        return fd_jacobian(f, np.asarray(u, dtype=float), pattern, colour)

    def jacobian_note(self) -> dict:
        """What :attr:`mol.Solution.info` says about the Jacobian: nothing
        while the system's own served, else how it was approximated."""
        if self.fd_colours is None:
            return {}
        many = "s" * (self.fd_colours != 1)
        return {"jacobian": f"coloured finite differences ({self.fd_colours} colour{many})",
                "jacobian_fd_rhs_calls": self.fd_rhs}
