"""The model: the channel's parameters, the mu(I) rheology and the wall
closure, the finite-volume channel (ODE and DAE forms) and its 1-D column,
the inclination theta(t), the observables, Bagnold's profile, the converged
solution of the PDE and the measured error model.  Imports nothing from the
application (:mod:`..app`) or the studies (:mod:`..studies`)."""
