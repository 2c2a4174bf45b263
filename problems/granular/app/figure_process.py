"""A run's figures drawn in a process of their own, started as the run
starts, so that matplotlib's import (and its first drawing's set-up) takes
place on the other core while the run imports its solver and solves.

``granular-flow run`` starts it (:meth:`FigureProcess.start`, ``python -m
problems.granular.app.figure_process``) when the run will draw figures in
a single process.  It imports matplotlib and :mod:`.plots` at once, then
waits on its standard input for the run's series; the run hands them over
(:meth:`FigureProcess.draw`) where it would draw the figures itself, and
:func:`.plots.plot_run` draws the same figures here.  It answers on its
standard output, one JSON line at a time: ``{"drawing": true}`` once it
has the series, ``{"written": NAME}`` once a figure is whole, then
``{"done": NOTES}`` (what was not drawn),
``{"oserror": [ERRNO, WORDS, FILE]}`` (a file that could not be written:
the run raises it as an :class:`OSError`, as when it drew the figure
itself), ``{"error": WORDS}``, or ``{"unavailable": WORDS}`` when matplotlib
cannot be imported here (the run then draws in its own process).

Signals: this process ignores the signals a run handles
(:data:`.run_command.HANDLED`; a Ctrl-C reaches both processes): the run
decides, and stops this process when a signal means no further figure.
While it draws (once it has said so), SIGTERM ends it at once, with no
partial figure and no temporary file; before that, the run kills it (and
removes a figure's temporary file, should there be one).  The end of its
standard input before the series came (the run ended, or was killed) ends
it quietly.

By default the run starts it when a core is free for it (:func:`enabled`:
the one-minute load average at most the cores less one);
``GRANULAR_FLOW_FIGURE_PROCESS=1`` in the environment starts it always,
``0`` never: the run then draws its figures in its own process, as it does
when this process cannot be started."""
import signal

#: The signals of a run (:data:`.run_command.HANDLED`), left to the run.
_LEFT_TO_THE_RUN = tuple(getattr(signal, name) for name in (
    "SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGXCPU")
    if hasattr(signal, name))

if __name__ == "__main__":          # before any other import: a Ctrl-C is the run's
    for _s in _LEFT_TO_THE_RUN:
        signal.signal(_s, signal.SIG_IGN)

import json  # noqa: E402
import os  # noqa: E402
import pickle  # noqa: E402
import select  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

#: The environment variable that turns the figure process off (``0``).
ENVIRONMENT = "GRANULAR_FLOW_FIGURE_PROCESS"
#: How the figure process is started (``None``: this module, ``sys.executable -m``).
COMMAND: list | None = None
#: Seconds a process told to stop (SIGTERM) is given before it is killed.
STOP_WAIT = 10.0


class FiguresLost(RuntimeError):
    """The figure process failed or ended before it had drawn every figure;
    the message says how."""


class _Series:
    """What :func:`.plots.plot_run` reads of a solution: ``t``, the
    observables drawn, and ``sol[name]``."""

    def __init__(self, t, observables: dict) -> None:
        self.t = t
        self.observables = observables

    def __getitem__(self, name: str):
        return self.observables[name]


def enabled(cores: int | None = None, load: float | None = None) -> bool:
    """Whether a run draws its figures in a process of their own:
    ``GRANULAR_FLOW_FIGURE_PROCESS`` ``1`` always, ``0`` never; unset, when
    a core is free for it (the one-minute load average at most the cores
    less one).  On a machine whose cores are busy the second interpreter
    only adds its CPU (measured in docs/performance.md: 1.2 times the wall
    time there, 0.8 times with a core free).  ``cores`` and ``load``: the
    machine's (``os.cpu_count()``, ``os.getloadavg()[0]``) unless given."""
    said = os.environ.get(ENVIRONMENT, "").strip()
    if said in ("0", "1"):
        return said == "1"
    cores = (os.cpu_count() or 1) if cores is None else cores
    if load is None:
        try:
            load = os.getloadavg()[0]
        except OSError:                 # no load average on this system: no free core known
            return False
    return cores >= 2 and load <= cores - 1


def ahead(argv: list[str], launched_ranks: int) -> "FigureProcess | None":
    """The figure process started before the command line is parsed (the
    parser's import takes the solver's toolkit with it, 0.3-0.4 s on a
    2-core machine, which matplotlib's import then overlaps), when its words
    ``argv`` are those of ``run`` and leave figures likely: no
    ``--no-plots``, no ``--formats`` (which may leave out csv), no help, one
    process (``launched_ranks``).  Only a guess: the run uses it if its
    checked configuration draws figures in a single process (a scene file
    may still turn them off), and stops it otherwise; a command that ends
    before its run (a bad input, ``--help``) stops it too.  The first run
    of the program takes it (:func:`take_ahead`)."""
    if not argv or argv[0] != "run" or launched_ranks > 1:
        return None
    if any(_leaves_figures_unlikely(w) for w in argv[1:]):
        return None
    started = FigureProcess.start()
    if started is not None:
        _AHEAD.append(started)
    return started


#: The options after which figures are unlikely (:func:`ahead`).
_NO_FIGURES = ("--no-plots", "--formats", "--help")


def _leaves_figures_unlikely(word: str) -> bool:
    """``word`` is ``-h``, or one of :data:`_NO_FIGURES` with or without
    ``=value``, or an abbreviation of one (the parser takes any unambiguous
    prefix of a long option: ``--no-plot``, ``--form=csv``)."""
    if word == "-h":
        return True
    name = word.split("=", 1)[0]
    return len(name) > 2 and name.startswith("--") and any(o.startswith(name)
                                                           for o in _NO_FIGURES)


#: The process :func:`ahead` started, until a run takes it.
_AHEAD: list = []


def take_ahead() -> "FigureProcess | None":
    """The process started ahead of the program's imports, for the first
    run that asks (``None`` for any other, and when none was started)."""
    return _AHEAD.pop() if _AHEAD else None


class FigureProcess:
    """The run's side of the figure process: started as the run starts,
    handed the series once the solve has ended, and stopped on every way
    out of the run (:meth:`close`)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc = proc
        self.handed = False         # the series went over: the process may be drawing
        self.drawing = False        # it said it draws: SIGTERM stops it cleanly
        self.done = False           # its last answer came
        self.planned: tuple = ()
        self.out: Path | None = None

    @classmethod
    def start(cls) -> "FigureProcess | None":
        """The process, started; ``None`` if it is turned off or cannot be
        started (the run then draws its figures itself)."""
        if not enabled():
            return None
        command = COMMAND or [sys.executable, "-m", __name__]
        try:
            proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                    close_fds=True)
        except (OSError, ValueError):
            return None
        return cls(proc)

    def draw(self, sol, z, out: Path, angle: float, *, t_steady, log_time: bool, fmt: str,
             figures: str, planned, written: list, stop) -> list | None:
        """:func:`.plots.plot_run` of these arguments in the figure process:
        its notes; ``written`` gets each figure's name once it is whole.
        ``stop()``, checked while it draws, stops the process (the figures
        whole by then are kept).  ``None``: the process could not draw
        (matplotlib is missing there); draw in this process instead.  Raises
        :class:`OSError` for a figure that could not be written, and
        :class:`FiguresLost` if the process failed or ended early."""
        from .plots import ALL, _LABELS

        names = [k for k in _LABELS if k in sol.observables]
        if figures == ALL and "V_wall" in sol.observables:
            names.append("V_wall")
        request = {"t": sol.t, "observables": {k: sol[k] for k in names}, "z": z,
                   "out": os.fspath(out), "angle": angle, "t_steady": t_steady,
                   "log_time": log_time, "fmt": fmt, "figures": figures}
        self.planned, self.out = tuple(planned), Path(out)
        self.handed = True
        try:
            pickle.dump(request, self.proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self.proc.stdin.close()
        except OSError:         # it has ended: what it said, if anything, is read below
            pass
        answer = self._answers(written, stop)
        if answer is None:          # stopped
            return []
        self.done = bool(answer)
        self.close()
        if "unavailable" in answer:
            return None
        if "done" in answer:
            return list(answer["done"])
        if "oserror" in answer:
            code, words, filename = answer["oserror"]
            raise OSError(code, words, filename)
        if "error" in answer:
            raise FiguresLost(f"the figure process failed: {answer['error']}")
        self._complete(written)
        raise FiguresLost(f"the figure process ended ({_how(self.proc.returncode)}) before it "
                          f"had drawn every figure")

    def _answers(self, written: list, stop) -> dict | None:
        """The process's answers up to its last one (``{}``: it ended
        without one); ``None`` if ``stop()`` came true first (the process
        is then stopped)."""
        self._pending = b""
        while True:
            if stop():
                self._read(written, 0.0)        # what it said by now: drawing, figures
                self.close()
                self._complete(written)
                return None
            answer = self._read(written, 0.05)
            if answer is not None:
                return answer

    def _read(self, written: list, timeout: float) -> dict | None:
        """What the process says within ``timeout`` seconds: its last
        answer, ``{}`` if it ended without one, else ``None``."""
        fd = self.proc.stdout.fileno()
        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            return None
        chunk = os.read(fd, 65536)
        if not chunk:
            self.close()
            return {}
        *lines, self._pending = (self._pending + chunk).split(b"\n")
        for line in lines:
            answer = json.loads(line)
            if "written" in answer:
                written.append(answer["written"])
            elif "drawing" in answer:
                self.drawing = True
            else:
                return answer
        return None

    def _complete(self, written: list) -> None:
        """After the process ended early: a planned figure that is there but
        was not yet reported (it ended between the two) is listed too."""
        if self.out is None:
            return
        for name in self.planned:
            if name not in written and (self.out / name).exists():
                written.append(name)

    def close(self) -> None:
        """The process ended, whatever it was doing, and waited for: no
        process is left behind, and no temporary file of a figure."""
        proc = self.proc
        for pipe in (proc.stdin,):
            try:
                pipe.close()
            except OSError:
                pass
        if proc.poll() is None:
            if self.drawing and not self.done:
                proc.terminate()        # it stops drawing at once, leaving no partial file
            elif not self.done:
                proc.kill()             # not yet drawing: a temporary file is removed below
            try:
                proc.wait(STOP_WAIT)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        try:
            proc.stdout.close()
        except OSError:
            pass
        if self.out is not None and proc.returncode != 0:
            for name in self.planned:           # a figure killed half way
                try:
                    os.unlink(self.out / f".{name}.tmp")
                except OSError:
                    pass


def _how(returncode: int | None) -> str:
    """How a process ended, in words."""
    if returncode is not None and returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit status {returncode}"


class _Stopped(BaseException):
    """SIGTERM while the figures are drawn."""


def _stopped(signum, frame) -> None:
    raise _Stopped()


class _Reported(list):
    """The names of the figures written, each said to the run as it comes."""

    def __init__(self, say) -> None:
        super().__init__()
        self._say = say

    def append(self, name) -> None:
        super().append(name)
        self._say({"written": name})


def _warm_up() -> None:
    """A summary figure of a made-up series drawn into memory, as a run's is
    drawn: matplotlib's fonts, text layout, log axes, SI axes and PNG writer
    are set up before the run's series come.  One panel of the four is
    enough for that and takes 0.2 s less (the run's figure is then drawn as
    fast as after a four-panel warm-up: 0.41-0.48 s against 0.41-0.43 on a
    2-core machine)."""
    import io

    import numpy as np

    from . import plots

    t = np.concatenate([[0.0], np.geomspace(0.1, 200.0, 50)])
    keys = list(plots._LABELS)[:1]
    series = _Series(t, {k: 1.0 + t / 200.0 for k in keys})
    fig = plots._summary_figure(t, series, keys, 28.0, 100.0, True)
    fig.savefig(io.BytesIO(), dpi=120, format="png")


def main() -> int:
    """The figure process (see the module docstring)."""
    out = sys.stdout.buffer

    def say(answer: dict) -> None:
        out.write(json.dumps(answer).encode() + b"\n")
        out.flush()

    try:
        try:
            from . import plots

            _warm_up()
        except Exception as exc:        # matplotlib missing or broken: the run draws
            say({"unavailable": f"{type(exc).__name__}: {exc}"})
            return 0
        try:
            request = pickle.load(sys.stdin.buffer)
        except (EOFError, OSError, pickle.UnpicklingError):
            return 0            # the run ended (or was killed) without handing anything over
        signal.signal(signal.SIGTERM, _stopped)
        say({"drawing": True})
        try:
            notes = plots.plot_run(
                _Series(request["t"], request["observables"]), request["z"],
                Path(request["out"]), request["angle"], t_steady=request["t_steady"],
                log_time=request["log_time"], fmt=request["fmt"],
                written=_Reported(say), figures=request["figures"])
        except _Stopped:
            return 0
        except OSError as exc:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            say({"oserror": [exc.errno, exc.strerror, exc.filename]})
            return 0
        except Exception as exc:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            say({"error": f"{type(exc).__name__}: {exc}"})
            return 0
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        say({"done": list(notes)})
        os._exit(0)         # every file is whole: no interpreter teardown for the run to wait on
    except (BrokenPipeError, _Stopped):
        # the run has gone: nobody to answer, and nothing said at the exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), out.fileno())
    return 0


if __name__ == "__main__":
    sys.exit(main())
