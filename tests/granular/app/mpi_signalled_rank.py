"""``granular-flow`` whose rank 1 is sent SIGTERM as the command starts,
before rank 0 enters PETSc's start (a collective call rank 1 then never
makes): run by test_mpi_hostile.py under mpiexec -n 2; the run must still
end."""
import os
import signal
import sys
import time

from problems.granular import entry

if os.environ.get("PMI_RANK") == "1":
    from problems.granular import cli     # the command the entry point calls

    real = cli.main

    def _signalled(argv):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1)               # the handler raises here
        return real(argv)

    cli.main = _signalled

if __name__ == "__main__":
    sys.exit(entry.entry(sys.argv[1:]))
