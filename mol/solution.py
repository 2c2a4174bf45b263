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

    def to_xarray(self, *, final_state: bool = False, grid=None, attrs: dict | None = None):
        """The solution as an :class:`xarray.Dataset`.

        Parameters
        ----------
        final_state : bool
            Also hold the state at ``t[-1]`` as the variable ``u_final``.
        grid : mol.Grid2D, optional
            The system's grid: ``u_final`` and the kept fields ``u`` are then
            laid out on it, dims ``(z, y)`` with the cell centres as
            coordinates, instead of one flat ``unknown`` dim (the state must
            have ``grid.n`` unknowns).
        attrs : dict, optional
            Extra global attributes (e.g. units), merged over the defaults.

        Returns
        -------
        xarray.Dataset
            Coordinate ``time`` (the output times, in the system's time
            unit); each observable a variable over ``time`` (an array
            observable gets dims ``time, <name>_0, <name>_1, ...``); the
            kept fields as ``u`` (``time`` then the state's dims);
            attributes: method, success, status, message, the counters
            (``stats_*``), options and info as JSON text.
        """
        import json

        import xarray as xr

        data = {}
        for name, values in self.observables.items():
            a = np.asarray(values)
            data[name] = (("time", *(f"{name}_{i}" for i in range(a.ndim - 1))), a)
        coords = {"time": ("time", np.asarray(self.t, float))}

        def state(values, lead=()):
            values = np.asarray(values, float)
            if grid is None:
                return (*lead, "unknown"), values
            if values.shape[-1] != grid.n:
                raise ValueError(f"the state has {values.shape[-1]} unknowns, the grid "
                                 f"{grid.ny}x{grid.nz} has {grid.n} cells")
            coords.update(z=("z", grid.z_centres), y=("y", grid.y_centres))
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
