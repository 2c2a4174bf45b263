"""``python -m tests.granular.app.interrupt_in_exec``: the program, with a
command whose Ctrl-C lands inside code run by ``exec`` (where an import
that builds a dataclass runs), for the exit-status test in
test_run_signals.py."""
import sys

import problems.granular.cli as commands
from problems.granular.entry import entry


def interrupted_inside_exec(argv):
    exec("import signal\nsignal.raise_signal(signal.SIGINT)")
    return 0


commands.main = interrupted_inside_exec

if __name__ == "__main__":
    sys.exit(entry([]))
