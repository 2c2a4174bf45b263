"""``python -m tests.granular.cli.fit_lost_worker ARGS``: the program
(``granular-flow ARGS``) whose fit runs are :func:`loses_its_worker`: the
runs at the angle ``A`` with mu_w below ``M`` (``$GRANULAR_TEST_FIT_LOSE``
= ``"A:M"``) kill their worker process, every time, or only the first time
when ``$GRANULAR_TEST_FIT_ONCE`` names a folder (a marker file there
remembers)."""
import os
import sys
from pathlib import Path

from problems.granular.entry import entry
from problems.granular.studies import fit_model

#: The run itself, kept before the module's name is given to the stand-in.
_evaluate_run = fit_model.evaluate_run


def loses_its_worker(task):
    config, _ = task
    angle, below = map(float, os.environ["GRANULAR_TEST_FIT_LOSE"].split(":"))
    if abs(config.inclination.angle - angle) < 1e-9 and config.channel.mu_w < below:
        once = os.environ.get("GRANULAR_TEST_FIT_ONCE")
        marker = Path(once or ".") / "lost_once"
        if once is None or not marker.exists():
            if once is not None:
                marker.touch()
            os._exit(9)
    return _evaluate_run(task)


fit_model.evaluate_run = loses_its_worker

if __name__ == "__main__":
    sys.exit(entry(sys.argv[1:]))
