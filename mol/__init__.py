"""mol: a method-of-lines toolkit for stiff semi-discrete systems on
structured (y, z) grids: grids, stencil sparsity, Jacobian tools, the system
interface, integrator backends behind one front door, and solution objects."""
from __future__ import annotations

#: The version of the distribution (``granular-mol``), the same in ``problems``.
__version__ = "0.3.0"

from . import accuracy  # noqa: E402
from .grid import Grid2D
from .jacobian import FluxJacobian, fd_jacobian
from .solution import Solution, SolverFailure, SolverStats
from .solving import (FIXED_STEP_METHODS, METHODS, BackendUnavailableError, LastState, Recorder,
                      UnknownOptionError, array_rtol_methods, backend_options, check_options,
                      solve, solve_piecewise)
from .sparsity import SparsityPattern
from .steady import SteadyResult, SteadyStop, steady_state
from .system import SemiDiscreteSystem

__all__ = ["accuracy", "Grid2D", "FluxJacobian", "fd_jacobian", "Solution", "SolverFailure",
           "SolverStats", "FIXED_STEP_METHODS", "METHODS", "BackendUnavailableError", "UnknownOptionError", "array_rtol_methods", "backend_options", "check_options", "solve", "solve_piecewise", "LastState", "Recorder",
           "SparsityPattern", "SemiDiscreteSystem", "SteadyResult", "SteadyStop", "steady_state"]
