"""One thin adapter module per integrator library; see :mod:`mol.solve` for
the contract each one meets.  Libraries are imported inside the adapters."""
