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
    files are written."""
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
                from .plots import plot_run

                try:
                    skipped = plot_run(sol, result.system.grid.z_centres, out,
                                       result.params.angle_deg, t_steady=result.t_steady,
                                       log_time=config.output.log_time,
                                       fmt=config.output.plot_format,
                                       stop=lambda: signals.end_signal is not None,
                                       written=figures)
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

            planned = run_figures(sol.observables, config.output.plot_format)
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


def _run_logged(config: RunConfig, out: Path, command: list[str]) -> Outcome:
    """One angle of a sweep in its own process: :func:`run_one` with the
    libraries' messages in the run folder's ``solver.log`` (counted in the
    outcome; the sweep reports them)."""
    from .solver_log import SolverLog

    if _SWEEP_STOPPED and _SWEEP_STOPPED[0].is_set():
        return None         # the sweep was interrupted before this angle began: not run
    with SolverLog(out, petsc=[config.numerics.petsc], say=False) as log:
        outcome = run_one(config, None, out, command, False)
    outcome.log_lines = log.lines
    return outcome


#: In a sweep's run process: the event its sweep sets when it is interrupted.
_SWEEP_STOPPED: list = []


def _idle_worker_ignores_signals(stopped=None) -> None:
    """A sweep's run process between runs ignores SIGINT and SIGTERM: one
    that died of them while waiting for its next angle would die holding the
    pool's queue lock, and the process running an angle would then wait on
    that lock for ever.  During a run, :class:`Signals` handles both (the run
    stops at its next output and writes its end files) and puts this back.
    ``stopped``: the sweep's event; an angle taken after it is set is not run
    (the pool hands out angles ahead of time, past the sweep's cancelling)."""
    for s in Signals.HANDLED:
        signal.signal(s, signal.SIG_IGN)
    if stopped is not None:
        _SWEEP_STOPPED[:] = [stopped]


#: The signals a terminal sends to its whole foreground process group.
_FROM_TERMINAL = tuple(getattr(signal, n) for n in ("SIGINT", "SIGHUP", "SIGQUIT")
                       if hasattr(signal, n))


class _SweepSignals:
    """The sweep's own process: a SIGTERM is passed on once to the runs'
    processes (each then stops at its next output time and writes its end
    files); Ctrl-C reaches them from the terminal by itself.  The runs not
    yet started are cancelled."""

    def __init__(self, pool, futures, stopped=None) -> None:
        self.pool, self.futures, self.stopped = pool, futures, stopped
        self.received: int | None = None
        self._previous: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in Signals.HANDLED:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        first = self.received is None
        self.received = self.received or signum
        if self.stopped is not None:
            self.stopped.set()
        for fut in self.futures:
            fut.cancel()
        # a signal sent to this process alone is passed on as SIGTERM; those a
        # terminal sends (Ctrl-C, Ctrl-\\, a hang-up) reach the runs by themselves
        if first and signum not in _FROM_TERMINAL:
            for pid in list(getattr(self.pool, "_processes", None) or {}):
                try:
                    os.kill(pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass

    def __exit__(self, *exc) -> bool:
        for s, previous in self._previous.items():
            signal.signal(s, previous)
        return False


def _write_sweep_record(out: Path, command: list[str], files: list, runs: list) -> None:
    """``sweep.json``, the sweep's first file: the command, and the files and
    run folders it writes (what a later ``--overwrite`` may replace)."""
    import json

    from ..atomic import write_text_atomically
    from .outputs import _now
    from .provenance import package_version

    record = {"command": list(command), "version": package_version(), "started": _now(),
              "files": files, "runs": runs}
    write_text_atomically(out / "sweep.json", json.dumps(record, indent=2) + "\n")


def run_sweep(checked, out_arg, overwrite: bool, jobs: int, command: list[str],
              progress: bool, quiet: bool = False) -> int:
    """Every angle of a sweep, each in a process of its own and a folder of
    its own (``theta_<angle>``, claimed here), then ``summary.csv`` and
    ``sweep.nc`` (:mod:`~problems.granular.app.sweep_outputs`) and the sweep's
    plots.  ``progress``: a bar on a terminal; otherwise, unless ``quiet``, a
    line per finished angle.
    Raises :class:`~problems.granular.errors.InputError` before anything
    runs if a folder cannot be claimed."""
    import multiprocessing
    from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
    from contextlib import ExitStack

    from tqdm import tqdm

    from .output_folder import (LOG_NAME, RUN_RECORD, SWEEP_RECORD, OutputFolder, claim_out,
                                folder_label, run_files, sweep_files, sweep_written)
    from .plots import plot_sweep
    from .solver_log import SolverLog, lines_in

    from .progress import Progress, announce, sweep_estimate

    fmt = checked.config.output.plot_format
    with ExitStack() as held:
        folder = held.enter_context(claim_out(out_arg, overwrite=overwrite,
                                              default="sweep", names=sweep_files(fmt),
                                              record=SWEEP_RECORD))
        out = folder.path
        runs, subs = [], []
        for p in checked.params:
            sub = held.enter_context(OutputFolder(out / f"theta_{folder_label(p.angle_deg)}",
                                                  overwrite=overwrite, names=run_files(fmt),
                                                  record=RUN_RECORD).claim())
            subs.append(sub)
            runs.append((p, sub.path))
        # every folder claimed and checked before an earlier run's file goes
        for held_folder in (folder, *subs):
            held_folder.clear_known()
        _write_sweep_record(out, command, sweep_written(checked.config.output),
                            [path.name for _, path in runs])
        # once every folder is claimed (a refused one is an input error, said alone)
        estimate, row_seconds = sweep_estimate(checked.config, checked.params, jobs)
        announce("sweep", estimate)
        lines = Progress(row_seconds, quiet=quiet or progress, what="angle")
        series, failures, stopped, logged = {}, [], [], []
        # spawn, not fork: forking a process whose BLAS or SuperLU threads hold
        # locks can deadlock the children.  What the runs' processes print
        # outside a run goes to the sweep's own log.
        context = multiprocessing.get_context("spawn")
        stopped_event = context.Event()
        with SolverLog(out, petsc=[checked.config.numerics.petsc], say=False) as log, \
                ProcessPoolExecutor(max_workers=jobs, mp_context=context,
                                    initializer=_idle_worker_ignores_signals,
                                    initargs=(stopped_event,)) as pool:
            futures = [pool.submit(_run_logged, checked.config.at_angle(p.angle_deg), path,
                                   command)
                       for p, path in runs]
            with _SweepSignals(pool, futures, stopped_event) as signals:
                for fut in tqdm(as_completed(futures), total=len(futures), desc="angles",
                                disable=not progress, file=sys.stderr):
                    try:
                        outcome = fut.result()
                    except CancelledError:
                        continue
                    if outcome is None:             # taken after the interruption: not run
                        continue
                    series[outcome.angle] = outcome.series
                    if outcome.log_lines:
                        logged.append(lines_in(outcome.log_lines,
                                               out / f"theta_{folder_label(outcome.angle)}"
                                               / LOG_NAME))
                    print(f"theta = {outcome.angle:g} deg: {outcome.message}; {outcome.verdict}")
                    lines.step(f"{outcome.angle:g} deg: {outcome.state}")
                    if outcome.state == "failed":
                        failures.append(outcome.angle)
                    elif outcome.state == "interrupted":
                        stopped.append(outcome)
        from .sweep_outputs import write_sweep_outputs

        where = Path(os.path.abspath(out))     # the path every writer is given
        # a signal now is noted, not obeyed: the runs are over, and the
        # sweep's own files are what keeps their results together
        with _SweepSignals(None, []) as ending:
            write_sweep_outputs(where, [(p.angle_deg, Path(os.path.abspath(path)))
                                        for p, path in runs], command)
            if checked.config.output.plots and series:
                plot_sweep(series, where, log_time=checked.config.output.log_time,
                           fmt=checked.config.output.plot_format)
        signals.received = signals.received or ending.received
        print(f"outputs in {out}")
        if log.lines:
            logged.append(lines_in(log.lines, log.path))
        if logged:
            print(f"granular-flow: {'; '.join(logged)}", file=sys.stderr)
        if signals.received is not None or stopped:
            signum = signals.received or stopped[0].signum
            print(f"granular-flow: interrupted ({SIGNAL_WORDS.get(signum, 'a signal')}); the "
                  f"outputs reached are kept in {out}", file=sys.stderr)
            return EXIT_OF_SIGNAL.get(signum, 130)
        if failures:
            print(f"granular-flow: integration failed at "
                  f"{', '.join(f'{a:g}' for a in failures)} deg", file=sys.stderr)
            return 1
        return 0
