"""Concrete PDE problems built on :mod:`mol`: the granular channel, and
verification problems with known answers."""
