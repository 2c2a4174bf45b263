"""What :func:`mol.solve` returns, the same for every backend: the solution,
its counters, and the exception that carries a failed one."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .backends.base import LibraryCounters


@dataclass(kw_only=True)
class SolverStats(LibraryCounters):
    """Counters with the same names for every backend: the library's own
    (:class:`~mol.backends.base.LibraryCounters`, the fields it inherits)
    and those counted around the system.

    ``n_rhs`` and ``n_jac`` are counted by our own wrapper around the system
    (:class:`mol.system.CountingSystem`), so they compare across backends.

    ``rhs_time``, ``jac_time`` and ``observables_time`` are the seconds spent
    inside the system's ``rhs``, ``jacobian`` and ``observables`` during the
    solve (the model's own work, in Python and its compiled kernels); the rest
    of ``wall_time`` (the seconds of the whole solve) is the integrator, its
    linear solver and the glue.
    """

    n_rhs: int = 0
    n_jac: int = 0
    wall_time: float = 0.0
    rhs_time: float = 0.0
    jac_time: float = 0.0
    observables_time: float = 0.0

    def as_dict(self) -> dict:
        """Every counter by name, ``n_steps``, ``n_rhs`` and ``n_jac`` first
        (the order of the run records)."""
        values = asdict(self)
        first = {k: values.pop(k) for k in ("n_steps", "n_rhs", "n_jac")}
        return {**first, **values}


@dataclass
class Solution:
    """Output of :func:`mol.solve`.

    Attributes
    ----------
    t : ndarray, shape ``(m,)``
        Output times reached (up to the failure point on failure).
    observables : dict of name -> ndarray, shape ``(m, ...)``
        The system's observables at ``t``; first axis is time.
    fields : ndarray, shape ``(m, n)`` or None
        Full states, only when asked for (``keep_fields=True``).
    success : bool
    status : int
        0 finished, negative on failure (backend-specific code kept in
        ``message``), 1 stopped early by an observer (e.g. steady state).
    message : str
        Human-readable outcome; on failure says where (time, last step) and why.
    stats : SolverStats
    method : str
    options : dict
        The backend options as used (after defaults).
    t_fail, last_step : float or None
        On failure: the time reached and the last successful step size.
    info : dict
        What else the backend reports about the run (e.g. PETSc's TS type,
        residual form and the count of mallocs during matrix assembly, or
        ``info["jacobian"]`` when the Jacobian was approximated).
    u_final : ndarray, shape ``(n,)``, or None
        The state at the last output time ``t[-1]``.
    grid : mol.Grid2D or None
        The system's grid (its ``grid`` attribute), which :meth:`to_xarray`
        lays states and matching observables on.
    observable_dims : dict of name -> tuple of str
        The dimension names the system declares for its array observables
        (its ``observable_dims``; ``{}`` if it declares none).
    parameter_names : tuple of str
        The parameters of the sensitivities (the system's ``parameter_names``;
        ``()`` without sensitivities).
    sensitivities : ndarray, shape ``(m, n, p)``, or None
        ``du/dp`` at each output time ``t`` (a backend's forward
        sensitivities, ``sensitivities=True`` on ``petsc``; :mod:`mol.sensitivity`):
        ``sensitivities[i, k, j]`` in units of ``u_k`` per unit of parameter
        ``j``.  ``None`` when not asked for.
    observable_sensitivities : dict of name -> ndarray, shape ``(m, p, ...)``
        The total derivative of each observable in each parameter at ``t``,
        in units of the observable per unit of the parameter
        (:func:`mol.sensitivity.solution_sensitivities`).
    """

    t: np.ndarray
    observables: dict
    fields: np.ndarray | None
    success: bool
    status: int
    message: str
    stats: SolverStats
    method: str
    options: dict = field(default_factory=dict)
    t_fail: float | None = None
    last_step: float | None = None
    info: dict = field(default_factory=dict)
    u_final: np.ndarray | None = None
    grid: object = None
    observable_dims: dict = field(default_factory=dict)
    parameter_names: tuple = ()
    sensitivities: np.ndarray | None = None
    observable_sensitivities: dict = field(default_factory=dict)

    def to_xarray(self, *, final_state: bool = False, grid=None, attrs: dict | None = None):
        """The solution as an :class:`xarray.Dataset`.

        Parameters
        ----------
        final_state : bool
            Also hold the state at ``t[-1]`` as the variable ``u_final``.
        grid : mol.Grid2D or False, optional
            The grid to lay states and observables on; default the
            system's (:attr:`grid`), ``False`` none.  A state of ``grid.n``
            unknowns then has dims ``(z, y)`` with the cell centres as
            coordinates (a ``grid`` passed here must match it); otherwise,
            or without a grid, one flat ``unknown`` dim.
        attrs : dict, optional
            Extra global attributes (e.g. units), merged over the defaults.

        Returns
        -------
        xarray.Dataset
            Coordinate ``time`` (the output times, in the system's time
            unit); each observable a variable over ``time``.  An array
            observable's other axes are named, and every one has a
            coordinate: the names the system declares
            (``observable_dims``), else ``z`` or ``y`` where the length is
            that of one grid axis only (the cell centres as coordinate),
            else ``<name>_0, <name>_1, ...`` (the index as coordinate).
            The kept fields as ``u`` (``time`` then the state's dims);
            attributes: method, success, status, message, the counters
            (``stats_*``), options and info as JSON text.
        """
        import json

        import xarray as xr

        explicit = grid is not None and grid is not False
        grid = grid if explicit else (None if grid is False else self.grid)
        axes = {} if grid is None else {"z": grid.z_centres, "y": grid.y_centres}
        coords = {"time": ("time", np.asarray(self.t, float))}

        def axis(dim: str, length: int, what: str) -> str:
            """Give ``dim`` its coordinate: a grid axis of that length, else the index."""
            if dim in axes:
                if axes[dim].size != length:
                    raise ValueError(f"{what} has {length} values along {dim!r}; the grid's "
                                     f"{dim} axis has {axes[dim].size} cells")
                coords[dim] = (dim, axes[dim])
            elif dim in coords and coords[dim][1].size != length:
                raise ValueError(f"{what} has {length} values along {dim!r}, another variable "
                                 f"{coords[dim][1].size}")
            else:
                coords.setdefault(dim, (dim, np.arange(length)))
            return dim

        data = {}
        for name, values in self.observables.items():
            a = np.asarray(values)
            shape = a.shape[1:]
            declared = self.observable_dims.get(name)
            if declared is not None and len(declared) != len(shape):
                raise ValueError(f"observable {name!r} has {len(shape)} axes besides time; "
                                 f"observable_dims names {len(declared)}: {tuple(declared)}")
            dims = []
            for i, length in enumerate(shape):
                if declared is not None:
                    dim = declared[i]
                else:
                    match = [d for d, c in axes.items() if c.size == length]
                    dim = match[0] if len(match) == 1 else f"{name}_{i}"
                dims.append(axis(dim, length, f"observable {name!r}"))
            data[name] = (("time", *dims), a)

        def state(values, lead=()):
            values = np.asarray(values, float)
            if grid is None or (not explicit and values.shape[-1] != grid.n):
                return (*lead, "unknown"), values
            if values.shape[-1] != grid.n:
                raise ValueError(f"the state has {values.shape[-1]} unknowns, the grid "
                                 f"{grid.ny}x{grid.nz} has {grid.n} cells")
            axis("z", grid.nz, "the state")
            axis("y", grid.ny, "the state")
            return (*lead, "z", "y"), values.reshape(*values.shape[:-1], grid.nz, grid.ny)

        if self.fields is not None:
            data["u"] = state(self.fields, ("time",))
        if final_state:
            if self.u_final is None:
                raise ValueError("this solution holds no final state")
            data["u_final"] = state(self.u_final)
        meta = {"method": self.method, "success": int(self.success), "status": self.status,
                "message": self.message,
                "options": json.dumps(self.options, default=str),
                "info": json.dumps(self.info, default=str)}
        meta.update({f"stats_{k}": v for k, v in self.stats.as_dict().items()
                     if v is not None and k != "not_reported"})
        if self.stats.not_reported:
            meta["stats_not_reported"] = json.dumps(self.stats.not_reported)
        if self.t_fail is not None:
            meta["t_fail"] = float(self.t_fail)
        if self.last_step is not None:
            meta["last_step"] = float(self.last_step)
        return xr.Dataset(data, coords=coords, attrs={**meta, **(attrs or {})})

    def __getitem__(self, name: str) -> np.ndarray:
        return self.observables[name]


class SolverFailure(RuntimeError):
    """Raised by :func:`mol.solve` with ``throw=True`` when integration fails;
    carries the partial :class:`Solution`."""

    def __init__(self, solution: Solution) -> None:
        super().__init__(solution.message)
        self.solution = solution
