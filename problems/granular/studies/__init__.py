"""The studies built on the model and the run path: the work-precision
study, the error budget, the stress cases and the reproduction of the
paper, with their reports."""
