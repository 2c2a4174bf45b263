"""The channel on one rank's patch of the grid (:mod:`mol.distributed`):
the same finite volumes as :class:`~.channel.GranularChannel`, restricted to
the faces of the owned cells and to the cells those faces read.

The restriction (:func:`~.channel_operators.restrict`) is a selection of rows
and columns of the channel's sparse operators: the divergence ``D`` keeps the
owned cells' rows and the faces they touch; the face gradients ``Gn`` and
``Gt`` keep those faces' rows and the seen cells' columns; every per-face
array (pressures, face lengths, the wall's coefficients) is selected alike.
:class:`LocalChannel` is a :class:`~.channel.GranularChannel` set up from
those operators, so every method runs the whole channel's code on the patch.
The Coulomb closure runs on the owned cells' wall faces only, on the ranks
that own a wall column.

Observables: the wall-face velocity of each owned wall face and the rank's
share of the centre profile go into the reduction; Vs, Q, h and lambda are
then computed on every rank from the reduced wall profile, as in one
process.  ``z_front`` is the largest of the ranks' own estimates per column,
each from its rows and the row below, which equals the one-process
value (the frontier depth grows with the deepest flowing row).

:class:`LocalChannel` is defined beside :class:`~.channel.GranularChannel`
(whose :meth:`~.channel.GranularChannel.distributed` builds it) and named
here as well.
"""
from __future__ import annotations

from .channel import LocalChannel

__all__ = ["LocalChannel"]
