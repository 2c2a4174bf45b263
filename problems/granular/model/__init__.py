"""The model: the channel's parameters, the mu(I) rheology and the wall
closure, the finite-volume channel (ODE and DAE forms) and its 1-D column,
the inclination theta(t), the observables and Bagnold's profile.  Imports
nothing from the application (:mod:`..app`), the studies (:mod:`..studies`)
or the command line (:mod:`..cli`); holds no run defaults, solves or caches."""
