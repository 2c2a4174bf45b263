"""``mpiexec -n 3 python -m mpi4py.futures -m tests.granular.app.mpi_blas_threads``:
the program with a command that prints the BLAS thread setting of each of
its MPI pool's two workers (for test_blas_threads.py)."""
import sys

import problems.granular.cli as commands
from problems.granular.entry import entry


def report(argv):
    from problems.granular.app import ranks
    from problems.granular.app.executor import open_executor, run_all
    from tests.granular.app.executor_tasks import blas_setting

    ranks.run_alone()       # as the program does for --executor mpi

    with open_executor("mpi") as executor:
        outcomes = run_all(executor, blas_setting, range(2))
    print(" ".join(str(o.value) for o in outcomes))
    return 0


commands.main = report

# guarded: the pool's workers import this module under another name
if __name__ == "__main__":
    sys.exit(entry([]))
