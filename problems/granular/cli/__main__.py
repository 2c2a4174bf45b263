"""``python -m problems.granular.cli``: the ``granular-flow`` program
(:func:`problems.granular.entry.entry`)."""
import sys

from ..entry import entry

# guarded: the workers of an MPI pool (python -m mpi4py.futures -m
# problems.granular.cli) import the main module under another name, and
# must not run the program again
if __name__ == "__main__":
    sys.exit(entry())
