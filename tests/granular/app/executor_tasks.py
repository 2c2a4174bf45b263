"""Functions that :func:`~problems.granular.app.executor.run_all` hands to
worker processes in the tests (module-level, so that they pickle by name)."""
from __future__ import annotations

import os
from pathlib import Path


def square(x: float) -> float:
    return x * x


def ends_as_told(item: tuple):
    """``(value, how, folder)``: ``"ok"`` returns ``value * 10``; ``"die"``
    ends the worker process at once, every time; ``"die once"`` ends it the
    first time (a marker file in ``folder`` remembers: one line per death)
    and returns the next;
    ``"raise"`` raises ValueError (the function's own failure)."""
    value, how, folder = item
    marker = Path(folder) / f"died_{value}"
    if how == "die" or (how == "die once" and not marker.exists()):
        with open(marker, "a") as deaths:       # one line per death
            deaths.write("died\n")
        os._exit(7)
    if how == "raise":
        raise ValueError(f"no answer for {value}")
    return value * 10


#: The run folder (its name) whose worker :func:`loses_its_worker_in`
#: kills, from the environment (the workers inherit it).
LOSE_IN = "GRANULAR_TEST_LOSE_WORKER_IN"


def loses_its_worker_in(item):
    """A sweep's or an ensemble's run (``(config, folder, command)``, as
    :func:`~problems.granular.app.sweep_run._run_item` takes it) that, in
    the folder named by ``$GRANULAR_TEST_LOSE_WORKER_IN``, kills its own
    process as soon as the run has begun (its ``run.json`` says
    ``running``), every time; elsewhere the real run."""
    import threading
    import time

    from problems.granular.app import sweep_run

    folder = Path(item[1])
    if folder.name == os.environ.get(LOSE_IN):
        def watch():
            while not (folder / "run.json").exists():
                time.sleep(0.005)
            os._exit(9)

        threading.Thread(target=watch, daemon=True).start()
    return sweep_run._run_logged(*item)


def blas_setting(_) -> str:
    """The BLAS thread setting of the worker process that runs it."""
    return f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
