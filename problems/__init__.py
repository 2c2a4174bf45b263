"""Concrete PDE problems built on :mod:`mol`: the granular channel, and
verification problems with known answers."""

#: The version of the distribution (``granular-mol``), the same as ``mol.__version__``.
__version__ = "0.3.0"
