"""``python -m problems.granular.cli``: the ``granular-flow`` program
(:func:`problems.granular.entry.entry`)."""
import sys

from ..entry import entry

sys.exit(entry())
