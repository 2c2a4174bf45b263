"""The one exception of the input layer.

:class:`InputError` is a bad value on the command line or in a scene, or an
output path the product cannot safely write: the command exits with status 2
and the message (which names the flag or scene key and what is allowed), and
nothing is written."""
from __future__ import annotations


class InputError(ValueError):
    """Bad input or an unusable output path: exit status 2, nothing written."""
