"""The studies built on the model and the run path: the converged solution
of the PDE (:mod:`.converged`), the work-precision study, the error budget,
the stress cases and the reproduction of the paper, with their reports.
Imports the model and the application, never the command line."""
