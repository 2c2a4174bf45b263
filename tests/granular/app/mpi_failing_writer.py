"""``granular-flow`` whose writer fails to open on rank 1 only (run by
test_mpi_run.py under mpiexec -n 2): rank 0 must end with rank 1's status
and say why."""
import os
import sys

from problems.granular.app import outputs

if os.environ.get("PMI_RANK") == "1":
    def _no_space(self):
        raise OSError(28, "No space left on device")

    outputs.RunWriter.open = _no_space

if __name__ == "__main__":
    from problems.granular.entry import entry

    sys.exit(entry(sys.argv[1:]))
