"""``granular-flow`` whose figure process cannot draw (run in a subprocess
by the figure-process tests): ``FIGURE_PROCESS=missing``, its command does
not exist; ``FIGURE_PROCESS=without-matplotlib``, it starts but cannot
import matplotlib."""
import os
import sys

if __name__ == "__main__":
    from problems.granular.app import figure_process

    if sys.argv[1:] == ["--figure-process"]:
        sys.modules["matplotlib"] = None        # its import fails
        sys.exit(figure_process.main())
    how = os.environ.get("FIGURE_PROCESS", "")
    if how == "missing":
        figure_process.COMMAND = [os.path.join(os.path.dirname(__file__), "no-such-python")]
    elif how == "without-matplotlib":
        figure_process.COMMAND = [sys.executable, __file__, "--figure-process"]
    from problems.granular.entry import entry

    sys.exit(entry(sys.argv[1:]))
