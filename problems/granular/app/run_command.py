"""One run of ``granular-flow run`` (or one angle of a sweep) into an output
folder the caller has claimed: the writer, the solve, the end files, and the
signals that end a run early.

Signals (:data:`HANDLED`): the first Ctrl-C (SIGINT), SIGTERM (what batch
schedulers send), SIGHUP (a closed terminal) or another signal that would
otherwise kill the process asks the solve to stop at the next output time,
and everything so far is kept (``run.json`` says ``interrupted``; exit 128 +
the signal's number: 130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP); a
second one aborts the solve at once, and the end files are still written.

Once the solve has ended, a first signal lets the data files (``run.nc``,
``profiles.npz``) be finished, draws no further figure, and ends the run with
that signal's status; ``run.json`` says ``interrupted``, that the solution is
complete, and which end files were written.  A further signal while the end
files are written abandons them at once: ``run.json`` says the same, and no
partial or temporary file is left."""
from __future__ import annotations

import os
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import ranks
from .config import RunConfig
from ..model.params import ChannelParams

#: The signals a run handles: Ctrl-C, SIGTERM, and those whose default
#: would kill the process without its end files (SIGHUP: the terminal was
#: closed; SIGQUIT, SIGUSR1, SIGUSR2, SIGXCPU), each as SIGTERM is.
HANDLED = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT",
                                                   "SIGUSR1", "SIGUSR2", "SIGXCPU")
                if hasattr(signal, name))
#: Exit status of a run ended by a signal (128 + the signal number).
EXIT_OF_SIGNAL = {s: 128 + int(s) for s in HANDLED}
#: How a signal is named in messages.
SIGNAL_WORDS = {s: ("Ctrl-C" if s == signal.SIGINT else signal.Signals(s).name) for s in HANDLED}


class Aborted(KeyboardInterrupt):
    """A second signal: the solve is abandoned at once."""

    def __init__(self, signum: int) -> None:
        super().__init__(SIGNAL_WORDS.get(signum, f"signal {signum}"))
        self.signum = signum


def exit_status_of(exc: BaseException) -> int:
    """The exit status of a run ended by ``exc`` (a KeyboardInterrupt)."""
    return EXIT_OF_SIGNAL.get(getattr(exc, "signum", signal.SIGINT), 130)


class Signals:
    """The signals of :data:`HANDLED` during one run (see the module
    docstring).  ``received`` is the first signal's number (``None``: none
    came); ``shield`` defers every signal (a file that must be whole);
    ``ending`` is set once the solve has ended and the end files are being
    written, and ``end_signal`` is the signal that came then (``None``: none
    did), after which the remaining figures are not drawn."""

    HANDLED = HANDLED

    def __init__(self) -> None:
        self.writer = None
        self.received: int | None = None
        self.shield = False
        self.ending = False
        self.end_signal: int | None = None
        self._previous: dict = {}

    def __enter__(self) -> "Signals":
        if threading.current_thread() is threading.main_thread():
            for s in self.HANDLED:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def attach(self, writer) -> None:
        """The writer whose next output stops the solve (at once if a signal
        came while the system was being built)."""
        self.writer = writer
        if self.received is not None:
            writer.interrupted = True

    def _handle(self, signum, frame) -> None:
        words = SIGNAL_WORDS.get(signum, f"signal {signum}")
        if self.shield:
            self.received = self.received or signum
            if self.writer is not None:
                self.writer.interrupted = True
            print(f"\ngranular-flow: {words}: finishing the file being written first",
                  file=sys.stderr, flush=True)
            return
        if self.ending:
            if self.end_signal is not None or self.received is not None:
                raise Aborted(signum)
            self.received = self.end_signal = signum
            print(f"\ngranular-flow: {words}: the solve has ended; finishing the data files, "
                  f"drawing no more figures (again to abort at once)", file=sys.stderr,
                  flush=True)
            return
        if self.received is not None:
            raise Aborted(signum)
        self.received = signum
        if self.writer is not None:
            self.writer.interrupted = True
        print(f"\ngranular-flow: {words}: stopping at the next output time (again to abort "
              f"at once; the end files are still written)", file=sys.stderr, flush=True)

    def __exit__(self, *exc) -> bool:
        for s, previous in self._previous.items():
            signal.signal(s, previous)
        self._previous = {}
        return False


@dataclass
class Outcome:
    """How one run ended: its angle (degrees), state (finished, failed,
    interrupted, not integrated), message, verdict, the (t, Vs, Q, h) series
    and the signal that stopped it (``None``: none did)."""

    angle: float
    state: str
    message: str
    verdict: str
    series: np.ndarray
    signum: int | None = None
    notes: tuple = ()
    summary: str = ""
    log_lines: int = 0          # the solver libraries' lines in the run's solver.log

    @property
    def exit_status(self) -> int:
        if self.state == "interrupted":
            return EXIT_OF_SIGNAL.get(self.signum, 130)
        return 1 if self.state == "failed" else 0


def run_one(config: RunConfig, accuracy, out: Path | None, command: list[str],
            progress: bool, on_result=None, comm=None) -> Outcome:
    """Run one checked configuration (``accuracy``: the --target-error
    choice, or ``None``), streaming its outputs into ``out`` (a folder
    claimed by the caller).  ``on_result(result, writer)``, if given, is
    called with the :class:`~.runner.RunResult` and the writer once the end
    files are written.

    A run that draws figures in a single process starts the figure process
    (:mod:`.figure_process`) first, before the solver's imports, and hands
    it the series at the end; it is stopped on every way out of the run.
    The program may have started it before its own imports
    (:func:`.figure_process.ahead`): the run then takes that one, or stops
    it if the run draws no figures in a single process."""
    from .figure_process import FigureProcess, take_ahead

    aside = take_ahead()
    if (config.output.plots and "csv" in config.output.formats and out is not None
            and (comm is None or comm.Get_size() == 1)):
        if aside is None:
            aside = FigureProcess.start()
    elif aside is not None:
        aside.close()
        aside = None
    try:
        return _run_one(config, accuracy, out, command, progress, on_result, comm, aside)
    finally:
        if aside is not None:
            aside.close()


def _run_one(config: RunConfig, accuracy, out: Path | None, command: list[str],
             progress: bool, on_result, comm, aside) -> Outcome:
    """:func:`run_one`; ``aside``: the figure process, or ``None`` (the
    figures are drawn here)."""
    from .config import to_toml
    from .initial import initial_record
    from .output_folder import run_written
    from .outputs import RunWriter
    from .runner import run, run_header, run_record

    # one absolute path for every writer (csv, numpy, NetCDF, matplotlib),
    # so that none of them resolves the folder its own way
    out = None if out is None else Path(os.path.abspath(out))
    opened = {}

    with Signals() as signals:
        def open_writer(system, params, static):
            """run.json "running", scene.toml, then the writer observes the solve."""
            n = config.numerics
            header = run_header(system, backend=n.backend, rtol=n.rtol, atol=n.atol,
                                command=command)
            scene = config.to_scene(params)
            header.update(scene=scene, scene_toml=to_toml(scene))
            header.update(initial_record(config, params))
            # the files this run writes: what a later --overwrite may replace
            header["files"] = run_written(config.output)
            if accuracy is not None:
                from .accuracy_options import describe_choice

                header["target_error"] = accuracy.describe()
                opened["notes"] = [describe_choice(accuracy, params)]
            writer = RunWriter(out, system, header, fields=config.output.fields,
                               formats=config.output.formats)
            signals.shield = True               # run.json "running" and scene.toml, whole
            writer.open()
            signals.shield = static             # the answer below the threshold, whole
            signals.attach(writer)
            opened.update(writer=writer, params=params)
            ranks.checkpoint()      # every rank set up: the solve's collective calls begin
            return [writer]

        try:
            result = run(config, progress=progress, on_built=open_writer, comm=comm)
        except BaseException as exc:
            writer = opened.get("writer")
            if writer is None:
                raise
            signals.shield, signals.ending = False, True
            stopped = isinstance(exc, KeyboardInterrupt)
            at = f"at t = {writer.t[-1] if writer.t else 0:.6g}"
            if isinstance(exc, OSError):        # a file the run writes as it goes (a full disk)
                from .outputs import disk_words

                state, words = "failed", f"failed {at}: {disk_words(exc)}"
            else:
                state = "interrupted" if stopped else "crashed"
                how = f" ({exc})" if isinstance(exc, Aborted) else ""
                words = f"{state} {at}{how}: {type(exc).__name__}: {exc}"
            record = {"state": state, "success": False, "integrated": True,
                      "message": words, "t_reached": writer.t[-1] if writer.t else 0.0}
            _end_files(signals, writer, record, lambda: writer.close(record), [])
            raise
        signals.shield, signals.ending = False, True
        writer, params, notes = opened["writer"], opened["params"], opened.get("notes", [])
        if not result.integrated:
            signals.shield = True           # the known answer, whole
            outcome = _answer_no_flow(params, result, writer)
            if on_result is not None:
                on_result(result, writer)
            return outcome
        record = run_record(result)
        sol = result.solution
        # under mpiexec a signal to one rank stops every rank at the same
        # output: each rank's record says so, not only the one signalled
        received = _received_on_any_rank(signals.received, comm)
        stopped = ((writer.stopped_at is not None or received is not None)
                   and result.t_steady is None and sol.t[-1] < _last_time(config))
        if stopped:
            words = SIGNAL_WORDS.get(received, "a signal") + (
                " to another rank" if signals.received is None else "")
            record.update(state="interrupted", success=False,
                          message=f"interrupted at t = {sol.t[-1]:.6g} ({words}); outputs up "
                                  f"to there are kept")
            record["verdict"] = f"interrupted at t = {sol.t[-1]:.6g}"
        figures: list[str] = []
        draw = (config.output.plots and "csv" in config.output.formats and out is not None)

        def end_files():
            if config.numerics.error_estimate and sol.success and not stopped:
                notes.append(_estimate(params, config, sol, writer, record))
            writer.close(record)
            if on_result is not None:
                on_result(result, writer)
            if draw and signals.end_signal is None:
                from .figure_process import FiguresLost

                try:
                    skipped = _draw(aside, sol, result.system.grid.z_centres, out,
                                    result.params.angle_deg, t_steady=result.t_steady,
                                    log_time=config.output.log_time,
                                    fmt=config.output.plot_format,
                                    stop=lambda: signals.end_signal is not None,
                                    written=figures, figures=config.output.figures,
                                    planned=planned)
                except FiguresLost as exc:
                    # the data files are whole: the run's status is the solve's
                    lost = [n for n in planned if n not in figures]
                    print(f"granular-flow: {exc}; not drawn: {', '.join(lost)}",
                          file=sys.stderr)
                    skipped = []
                except OSError as exc:
                    from .outputs import disk_words

                    signals.shield = True       # the record that says so, whole
                    writer.fail(exc, {**record, "state": "failed", "success": False,
                                      "message": f"{disk_words(exc)}; "
                                                 f"{record.get('message', '')}".rstrip("; ")})
                    raise
                if skipped:
                    print(f"granular-flow: not drawn: {'; '.join(skipped)}", file=sys.stderr)
                if set(figures) != set(planned):
                    writer.write_record(record)         # it lists only the figures drawn

        planned = []
        if draw:
            from .plots import run_figures

            planned = run_figures(sol.observables, config.output.plot_format,
                                  config.output.figures)
        writer.pending = tuple(planned)     # listed in the final run.json as it is written
        _end_files(signals, writer, record, end_files, figures, planned)
        if signals.end_signal is not None and not stopped:
            record = _cut_short(signals.end_signal, record, writer, figures, planned,
                                aborted=False)
            writer.write_record(record)
            stopped = True
        nan = np.full(sol.t.size, np.nan)
        series = np.array([sol.t, sol["Vs"], sol["Q"], sol.observables.get("h", nan)])
        return Outcome(params.angle_deg, record["state"], record["message"], record["verdict"],
                       series, (received or signals.received) if stopped else None,
                       tuple(notes),
                       _summary(series, result.t_steady, config.numerics.backend,
                                sol.stats.n_steps, sol.stats.wall_time))


def _draw(aside, sol, z, out: Path, angle: float, *, planned, **kw) -> list[str]:
    """:func:`.plots.plot_run` in the figure process ``aside``, or here if
    there is none or it cannot draw; its notes of what was not drawn."""
    if aside is not None:
        notes = aside.draw(sol, z, out, angle, planned=planned, **kw)
        if notes is not None:
            return notes
    from .plots import plot_run

    return plot_run(sol, z, out, angle, **kw)


def _received_on_any_rank(received: int | None, comm) -> int | None:
    """The signal that came to any rank of ``comm`` (``None``: none did;
    without ``comm``, this process's).  Collective: every rank calls it once
    its solve has returned."""
    if comm is None or comm.Get_size() == 1:
        return received
    from mpi4py import MPI

    got = comm.allreduce(int(received or 0), op=MPI.MAX)
    return got or None


def _end_files(signals: Signals, writer, record: dict, write, figures: list,
               planned=()) -> None:
    """``write()`` the end files; a signal that abandons them (a second one:
    :class:`Aborted`) leaves a ``run.json`` that says so, written under a
    shield, and is raised on."""
    try:
        write()
    except Aborted as exc:
        signals.shield = True
        writer.write_record(_cut_short(exc.signum, record, writer, figures, planned,
                                       aborted=True))
        raise


def _cut_short(signum: int, record: dict, writer, figures: list, planned,
               aborted: bool) -> dict:
    """The record of a run whose end files a signal cut short: the state
    ``interrupted``; the message says how the solve had ended and which end
    files were written."""
    words = SIGNAL_WORDS.get(signum, f"signal {signum}")
    written = list(writer.end_written) + list(figures)
    data = []
    if writer.t and "csv" in writer.formats and any(
            k in writer.names for k in ("V_wall", "V_centre", "z_front")):
        data.append("profiles.npz")
    if writer.t and "netcdf" in writer.formats:
        data.append("run.nc")
    missing = [n for n in [*data, *planned] if n not in written]
    how = "abandoned" if aborted else "cut short"
    solved = record.get("message", "")
    out = dict(record)
    out.update(state="interrupted", interrupted_during="end files",
               end_files_written=written, end_files_not_written=missing,
               message=f"the end files were {how} by {words} after the solve had ended "
                       f"({solved}); the CSV files hold every output time reached; written: "
                       f"{', '.join(written) or 'none'}"
                       + (f"; not written: {', '.join(missing)}" if missing else ""))
    if record.get("state") == "finished":
        out["message"] = out["message"].replace("after the solve had ended",
                                                "after the solve had finished: the solution "
                                                "is complete", 1)
    return out


def _last_time(config: RunConfig) -> float:
    from .runner import output_times_of

    return float(output_times_of(config)[-1])


def _estimate(params, config, sol, writer, record) -> str:
    """The run's a-posteriori error estimate into ``record`` and the
    writer's series (``Vs_error``, ``Q_error``); its summary line."""
    from .accuracy_options import describe_estimate, estimate_record, estimate_run

    print("granular-flow: estimating the error (the grid coarsened by 2, then rtol x 10)",
          file=sys.stderr, flush=True)
    times = np.asarray(sol.t, float)
    extra = estimate_run(params, config, times)
    est, series = estimate_record({k: np.asarray(sol[k]) for k in ("Vs", "Q")}, extra, times)
    record["error_estimate"] = est
    writer.extra_series.update(series)
    return describe_estimate(est)


def _answer_no_flow(params: ChannelParams, result, writer) -> Outcome:
    """Below the threshold the pile stays at rest (known answer 2): the
    run gave the writer the rest state at the output times; the end record."""
    times = result.times
    record = no_flow_record(result)
    writer.close(record)
    zeros = np.zeros(times.size)
    return Outcome(params.angle_deg, "not integrated", record["message"], result.verdict,
                   np.array([times, zeros, zeros, zeros]))


def _summary(series, t_steady, backend: str, steps, wall_time: float) -> str:
    """The end-of-run lines: Vs, Q and h at the end (or at the steady state,
    and when), in model and SI units, and what the integration cost."""
    from ..model.params import GRAIN_DIAMETER_M, VELOCITY_UNIT_M_S

    t = series[0]
    j = int(np.argmin(np.abs(t - t_steady))) if t_steady is not None else t.size - 1
    _, vs, q, h = series[:, j]
    when = (f"at the steady state, reached at t = {t_steady:.4g}" if t_steady is not None
            else f"at t = {t[j]:.4g}")
    depth = "" if not np.isfinite(h) else (f", h = {h:.4g} d "
                                           f"({h * GRAIN_DIAMETER_M * 1e3:.3g} mm)")
    return (f"  {when} sqrt(d/g): Vs = {vs:.5g} sqrt(g d) ({vs * VELOCITY_UNIT_M_S:.4g} m/s), "
            f"Q = {q:.5g} d sqrt(g d) ({q * VELOCITY_UNIT_M_S * GRAIN_DIAMETER_M * 1e6:.4g} "
            f"mm^2/s){depth}\n"
            f"  {backend}: {steps if steps is not None else '?'} steps in {wall_time:.3g} s")


def no_flow_record(result) -> dict:
    """What ``run.json`` says at the end of a run answered without
    integrating (below the threshold)."""
    return {"state": "not integrated", "integrated": False, "success": True, "status": 0,
            "message": "not integrated: below the threshold angle", "verdict": result.verdict,
            "t_reached": float(result.times[-1])}


def report_run(out: Path, outcome: Outcome) -> int:
    """Print how a run ended; its exit status."""
    print(f"theta = {outcome.angle:g} deg: {outcome.message}; {outcome.verdict}")
    if outcome.summary:
        print(outcome.summary)
    for note in outcome.notes:
        print(note)
    where = out if out is not None else "rank 0's folder"      # another rank writes nothing
    print(f"outputs in {where}")
    if outcome.state == "interrupted":
        print(f"granular-flow: interrupted: {outcome.message} (outputs kept in {where})",
              file=sys.stderr)
    elif outcome.state == "failed":
        print(f"granular-flow: integration failed: {outcome.message} (partial outputs kept in "
              f"{where})", file=sys.stderr)
    return outcome.exit_status
