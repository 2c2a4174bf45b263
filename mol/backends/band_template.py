"""SUNDIALS' direct band solver fed from compact band storage.

scikit-sundae (1.2) hands a band Jacobian to SUNDIALS through an ``n x n``
array it allocates itself, with ``np.zeros((n, n))``, when the solver is
built: the user's Jacobian function writes into that array, and the library
then copies column ``j``'s band, rows ``j - u`` to ``j + l``, into its
``SUNBandMatrix``.  Neither side reads or writes anything off the band, yet
the array costs ``8 n^2`` bytes (74 MB at 3,040 unknowns, 80 GB at 100,000),
which bounded the band solver's size, and numpy backs it with zeroed huge
pages at every solver's first start.

:class:`CompactBand` keeps the band instead, column by column: entry
``(i, j)`` at ``store[j w + i - j + u]`` with ``w = l + u + 1``, so
``8 n w`` bytes.  A strided ``n x n`` view of that store (strides 8 bytes
down a column, ``8 (w - 1)`` across) addresses every band entry at its own
place, and every entry of the view at some place inside the store; the
library is given that view in place of its ``np.zeros((n, n))`` while the
solver is built and driven (:meth:`CompactBand.handed_over`), and copies the
same values as before, in the same order: the runs are bit for bit those of
the dense array.  The library module's global ``np`` is numpy behind a thin
proxy (installed once, :class:`_Numpy`) that answers only that one call:
the first ``np.zeros((n, n))`` that module makes in the thread whose run
holds a band of that size, the solver's own at its first start.  Everything
else goes to numpy itself, another solver's array too (one of the same size
that a callback of the run builds through the library, say).  Should a
version of the library allocate its array otherwise, the view is not taken,
:attr:`CompactBand.taken` stays false and :meth:`CompactBand.fill` writes
into whatever array the library passes, as before; it writes into the store
only when the library passes the view it was given.
"""
from __future__ import annotations

import threading
import types
from contextlib import contextmanager

import numpy as np
from numpy.lib.stride_tricks import as_strided

#: Bytes of a value.
VALUE_BYTES = 8


class CompactBand:
    """The band of an ``n x n`` matrix of bandwidths ``lower``, ``upper`` in
    compact storage, and the slot of each entry of ``pattern`` (a
    :class:`mol.sparsity.SparsityPattern` within those bandwidths) in it."""

    def __init__(self, pattern, lower: int, upper: int) -> None:
        n = pattern.n
        self.n, self.lower, self.upper = n, int(lower), int(upper)
        self.width = self.lower + self.upper + 1
        rows = pattern.indices.astype(np.int64)
        cols = pattern.cols.astype(np.int64)
        offset = rows - cols + self.upper
        if offset.size and (offset.min() < 0 or offset.max() >= self.width):
            raise ValueError(f"the pattern reaches beyond the bandwidths {lower}, {upper}")
        self.rows, self.cols = pattern.indices, pattern.cols
        self.slots = cols * self.width + offset
        self.store = np.zeros(n * self.width)
        #: the view given to the library (:meth:`handed_over`), or None
        self.given = None
        #: the library module the view is for, while handed over
        self.library = None

    @property
    def taken(self) -> bool:
        """Whether the library took the view (:meth:`handed_over`)."""
        return self.given is not None

    @property
    def nbytes(self) -> int:
        return self.store.nbytes

    def view(self) -> np.ndarray:
        """The ``n x n`` view of the store: ``view[i, j]`` is entry ``(i, j)``
        within the band; off the band it aliases some band entry."""
        # view[i, j] = store[u + i + j (w - 1)], at most store[(n - 1) w + u]
        return as_strided(self.store[self.upper:], shape=(self.n, self.n),
                          strides=(VALUE_BYTES, VALUE_BYTES * (self.width - 1)),
                          writeable=True)

    def fill(self, jj, values) -> None:
        """Write ``values`` (in the pattern's CSC order) into the library's
        Jacobian array ``jj``: straight into the store when ``jj`` is the
        view the library was given, else entry by entry of the pattern."""
        if jj is self.given and jj is not None:
            self.store[self.slots] = values
        else:
            jj[self.rows, self.cols] = values

    @contextmanager
    def handed_over(self, library):
        """While the solver is built and driven in this thread: ``library``
        (scikit-sundae's extension module, ``sksundae._cy_ida`` or
        ``sksundae._cy_cvode``) gets the view of the store for the first
        ``np.zeros((n, n))`` it asks for (the solver's own, at its first
        start); any later one is numpy's."""
        if not isinstance(library.np, _Numpy):
            library.np = _Numpy(library.np, library.__name__)
        stack = _held_bands()
        self.library = library.__name__
        stack.append(self)
        try:
            yield self
        finally:
            stack.remove(self)
            self.library = None


_threads = threading.local()


def _held_bands() -> list:
    """The bands handed over in this thread, the innermost last."""
    if not hasattr(_threads, "bands"):
        _threads.bands = []
    return _threads.bands


class _Numpy(types.ModuleType):
    """numpy, except that ``zeros((n, n))`` of float64 is answered by the view
    of the innermost band of ``n`` unknowns held in the calling thread for
    this library module (``library``, its name) and not yet taken."""

    def __init__(self, numpy, library: str) -> None:
        super().__init__(numpy.__name__)
        self._numpy = numpy
        self._library = library

    def __getattr__(self, name):
        return getattr(self._numpy, name)

    def zeros(self, shape, dtype=float, *args, **kwargs):
        bands = _held_bands()
        if (bands and not args and not kwargs and np.shape(shape) == (2,)
                and np.dtype(dtype) == np.float64):
            n = (int(shape[0]), int(shape[1]))
            for band in reversed(bands):
                if band.library == self._library:
                    if n == (band.n, band.n) and band.given is None:
                        band.given = band.view()
                        return band.given
                    break
        return self._numpy.zeros(shape, dtype, *args, **kwargs)
