"""``python -m problems.granular.cli``: the ``granular-flow`` program
(:func:`problems.granular.entry.program`)."""
import sys

from ..entry import program

# guarded: the workers of an MPI pool (python -m mpi4py.futures -m
# problems.granular.cli) import the main module under another name, and
# must not run the program again
if __name__ == "__main__":
    program()
