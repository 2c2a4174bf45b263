"""One thin adapter module per integrator library; :mod:`.base` is the
contract each one meets.  Libraries are imported inside the adapters."""
