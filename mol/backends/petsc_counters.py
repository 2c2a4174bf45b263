"""The counters of a PETSc TS run, with the names of
:class:`~mol.backends.base.LibraryCounters`.

TS gives the steps (``TSGetStepNumber``), the steps rejected by the error
test (``TSGetStepRejections``), the failed nonlinear solves
(``TSGetSNESFailures``) and the Newton and Krylov iterations
(``TSGetSNESIterations``, ``TSGetKSPIterations``).  It has no count of the
linear solver's set-ups; PETSc's own log has: each ``PCSetUp`` event is one
set-up that did work (one LU factorisation for ``-pc_type lu``; PETSc
skips the set-up, unlogged, when the matrix did not change, e.g. under
``-snes_lag_preconditioner``).  :class:`SetupCounter` turns PETSc's
logging on (its cost is a few counters per event) and counts the events
during the run; where the log cannot be read the count is ``None`` and
``not_reported["n_lin_setups"]`` says why.  RHS and Jacobian evaluations are
counted around the system by :class:`mol.system.CountingSystem`.
"""
from __future__ import annotations

from .base import BackendOutcome


class SetupCounter:
    """Counts ``PCSetUp`` events (linear solver set-ups) from its creation on."""

    def __init__(self, PETSc) -> None:
        self.why_not = None
        try:
            if not PETSc.Log.isActive():
                PETSc.Log.begin()
            self.event = PETSc.Log.Event("PCSetUp")
            self.start = int(self.event.getPerfInfo()["count"])
        except (PETSc.Error, AttributeError, KeyError) as exc:   # a PETSc built without logging
            self.event = None
            self.why_not = f"PETSc's log of PCSetUp cannot be read ({exc})"

    def count(self) -> int | None:
        if self.event is None:
            return None
        return int(self.event.getPerfInfo()["count"]) - self.start


def reason_name(PETSc, reason) -> str:
    """PETSc's name of a TS converged reason."""
    for k, v in vars(PETSc.TS.ConvergedReason).items():
        if k.isupper() and v == reason:
            return k
    return str(reason)


def outcome(PETSc, ts, status, message, state, setups: SetupCounter | None = None
            ) -> BackendOutcome:
    """The :class:`BackendOutcome` of ``ts`` with every counter TS and the
    log give; ``state`` holds the last two accepted times."""
    failed = status < 0
    n_setups = setups.count() if setups is not None else None
    not_reported = {}
    if n_setups is None:
        not_reported["n_lin_setups"] = (setups.why_not if setups is not None and setups.why_not
                                        else "PETSc's log of PCSetUp was not read")
    return BackendOutcome(
        status, message, n_steps=int(ts.getStepNumber()),
        n_lin_setups=n_setups,
        n_err_test_fails=int(ts.getStepRejections()),
        n_nonlin_fails=int(ts.getSNESFailures()),
        n_nonlin_iters=int(ts.getSNESIterations()),
        n_lin_iters=int(ts.getKSPIterations()),
        reason=reason_name(PETSc, ts.getConvergedReason()),
        t_fail=float(ts.getTime()) if failed else None,
        last_step=state["t"] - state["t_prev"], not_reported=not_reported)
