"""``python -m tests.granular.app.lost_worker_command ARGS``: the program
(``granular-flow ARGS``) with the runs of a sweep or an ensemble handed out
as :func:`.executor_tasks.loses_its_worker_in`: the run in the folder named
by ``$GRANULAR_TEST_LOSE_WORKER_IN`` kills its worker process once it has
begun, every time it is tried."""
import sys

from problems.granular.app import sweep_run
from problems.granular.entry import entry
from tests.granular.app.executor_tasks import loses_its_worker_in

sweep_run._run_item = loses_its_worker_in

if __name__ == "__main__":
    sys.exit(entry(sys.argv[1:]))
