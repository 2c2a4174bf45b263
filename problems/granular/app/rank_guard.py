"""The last word of a run under ``mpiexec -n N`` whose rank 0 is killed
outright.

A rank killed by SIGKILL cannot say anything, and MPICH's launcher then
kills every other rank the same way (rank 0 included), so no rank is left
to finish ``run.json`` or to remove the folder's lock: the run would be
recorded as ``running`` for ever, and the lock would refuse the folder.
Rank 0 therefore starts this small watcher detached from the launcher (the
launcher's kill does not reach it).  It waits for rank 0's process to end;
if that process left ``run.json`` saying ``running`` and its own lock file,
the watcher writes the record of a run killed outright (``"state":
"crashed"``, where it stopped, the files that are there) and removes that
lock.  A run that ended by itself has done both already, and the watcher
does nothing.

It is run as a script (``python rank_guard.py PID FOLDER``), so that it
imports nothing but the standard library and starts at once."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

LOCK_NAME = ".granular-flow.lock"       # output_folder.LOCK_NAME, without importing it
#: How often the watcher looks whether rank 0 still runs (seconds).
POLL_S = 0.2


def start(folder: Path) -> None:
    """Start the watcher of this process (rank 0) and ``folder``."""
    subprocess.Popen([sys.executable, "-S", os.path.abspath(__file__), str(os.getpid()),
                      os.path.abspath(folder)], start_new_session=True,
                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL, close_fds=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (killed, not yet reaped by the launcher) no longer runs
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _last_time(folder: Path) -> float | None:
    """The last output time in ``timeseries.csv`` (``None``: no row)."""
    try:
        lines = (folder / "timeseries.csv").read_text().splitlines()
        return float(lines[-1].split(",")[0]) if len(lines) > 1 else None
    except (OSError, ValueError, IndexError):
        return None


def settle(pid: int, folder: Path) -> bool:
    """After rank 0 (``pid``) ended: the record of a run killed outright and
    the lock removed, if it left them so; whether it had."""
    lock = folder / LOCK_NAME
    try:
        held = lock.read_text().split()[0] == str(pid)
    except (OSError, IndexError):
        held = False
    if not held:
        return False
    record_path = folder / "run.json"
    try:
        record = json.loads(record_path.read_text())
    except (OSError, ValueError):
        record = None
    if isinstance(record, dict) and record.get("state") == "running":
        t = _last_time(folder)
        files = record.get("files")
        record.update(
            state="crashed", success=False, t_reached=t if t is not None else 0.0,
            message=(f"killed outright at t = {t:g}" if t is not None else
                     "killed outright before the first output")
            + ": rank 0 ended without its end files (a rank of the mpiexec run was killed, "
              "by SIGKILL say, and the launcher then kills every rank); the CSV files hold "
              "the outputs up to there")
        if isinstance(files, list):
            record["files"] = [f for f in files if isinstance(f, str)
                               and (folder / f).exists()]
        tmp = folder / ".run.json.tmp"
        try:
            tmp.write_text(json.dumps(record, indent=2) + "\n")
            os.replace(tmp, record_path)
        except OSError:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    try:
        lock.unlink()
    except OSError:
        pass
    return True


def main(argv=None) -> int:
    pid, folder = (argv or sys.argv[1:])[:2]
    pid = int(pid)
    while _alive(pid):
        time.sleep(POLL_S)
    settle(pid, Path(folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
