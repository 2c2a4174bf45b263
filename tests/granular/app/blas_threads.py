"""``python -m tests.granular.app.blas_threads``: the program with a command
that prints the BLAS thread setting it runs under and whether numpy was
imported before the entry point set it (for test_blas_threads.py)."""
import os
import sys

import problems.granular.cli as commands
from problems.granular.entry import entry

NUMPY_BEFORE = "numpy" in sys.modules


def report(argv):
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')} "
          f"numpy_before_entry={NUMPY_BEFORE}")
    return 0


commands.main = report

if __name__ == "__main__":
    sys.exit(entry([]))
