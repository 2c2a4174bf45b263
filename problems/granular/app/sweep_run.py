"""A sweep of ``granular-flow sweep``: every angle a run of its own
(:func:`~.run_command.run_one`) in a process of its own and a folder of its
own, then the sweep's own files; and the signals of the sweep's process and
of its runs' processes."""
from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path

from .config import RunConfig
from .executor import run_all
from .run_command import EXIT_OF_SIGNAL, SIGNAL_WORDS, Outcome, Signals, run_one


def _run_item(item) -> Outcome:
    """:func:`_run_logged` of one ``(config, folder, command)``: the form
    :func:`~.executor.run_all` hands out."""
    return _run_logged(*item)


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
    local processes (each then stops at its next output time and writes its
    end files); Ctrl-C reaches them from the terminal by itself.  The runs
    not yet started are not started (:attr:`stop`, which
    :func:`~.executor.run_all` reads)."""

    def __init__(self, pool, stopped=None) -> None:
        self.pool, self.stopped = pool, stopped
        self.received: int | None = None
        self._previous: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in Signals.HANDLED:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def stop(self) -> bool:
        return self.received is not None

    def _handle(self, signum, frame) -> None:
        first = self.received is None
        self.received = self.received or signum
        if self.stopped is not None:
            self.stopped.set()
        # a signal sent to this process alone is passed on as SIGTERM; those a
        # terminal sends (Ctrl-C, Ctrl-\\, a hang-up) reach the runs by themselves
        if first and signum not in _FROM_TERMINAL and self.pool is not None:
            for pid in self.pool.worker_pids():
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
              progress: bool, quiet: bool = False, executor=None) -> int:
    """Every angle of a sweep, each in a process of its own and a folder of
    its own (``theta_<angle>``, claimed here) on ``executor`` (an
    ``--executor`` spec, :mod:`.executor`; ``None``: a local pool of
    ``jobs``), then ``summary.csv`` and
    ``sweep.nc`` (:mod:`~problems.granular.app.sweep_outputs`) and the sweep's
    plots.  ``progress``: a bar on a terminal; otherwise, unless ``quiet``, a
    line per finished angle.
    Raises :class:`~problems.granular.errors.InputError` before anything
    runs if a folder cannot be claimed."""
    import multiprocessing
    from contextlib import ExitStack

    from tqdm import tqdm

    from .output_folder import (LOG_NAME, RUN_RECORD, SWEEP_RECORD, OutputFolder, claim_out,
                                folder_label, run_files, sweep_files, sweep_written)
    from .plots import plot_sweep
    from .solver_log import SolverLog, lines_in

    from .progress import Progress, announce, sweep_estimate

    from .executor import open_executor, parse_executor

    spec = parse_executor(executor, jobs)
    fmt = checked.config.output.plot_format
    context = multiprocessing.get_context("spawn")
    stopped_event = context.Event() if spec.kind == "local" else None
    with ExitStack() as held:
        # a cluster that does not answer is refused before anything is written;
        # the local pool's processes start with the first run, inside the log
        # below (what they print outside a run goes to the sweep's own log)
        pool = held.enter_context(open_executor(
            spec, initializer=_idle_worker_ignores_signals,
            initargs=(stopped_event,) if stopped_event is not None else ()))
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
        estimate, row_seconds = sweep_estimate(checked.config, checked.params,
                                               getattr(pool, "workers", None), spec.describe())
        announce("sweep", estimate)
        lines = Progress(row_seconds, quiet=quiet or progress, what="angle")
        series, failures, stopped, logged, lost = {}, [], [], [], {}
        with SolverLog(out, petsc=[checked.config.numerics.petsc], say=False) as log, \
                tqdm(total=len(runs), desc="angles", disable=not progress,
                     file=sys.stderr) as bar:
            # each angle's own figures only with --plots all: the sweep's
            # figures are its summary (seven summary.png were about a third
            # of a seven-angle sweep's CPU time)
            per_angle = checked.config if checked.config.output.figures == "all" \
                else checked.config.replace(plots=False)
            items = [(per_angle.at_angle(p.angle_deg), Path(os.path.abspath(path)), command)
                     for p, path in runs]

            def ended(done) -> None:
                bar.update(1)
                outcome = done.value
                if done.status == "failed":         # the worker was lost: no outcome of its own
                    angle = runs[done.index][0].angle_deg
                    print(f"theta = {angle:g} deg: failed: {done.reason}")
                    lines.step(f"{angle:g} deg: failed")
                    failures.append(angle)
                    lost[angle] = done.reason
                    return
                if outcome is None:         # not run, or taken after the interruption
                    return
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

            with _SweepSignals(pool, stopped_event) as signals:
                run_all(pool, _run_item, items, progress=ended, stop=signals.stop)
        from .sweep_outputs import write_sweep_outputs

        where = Path(os.path.abspath(out))     # the path every writer is given
        # a signal now is noted, not obeyed: the runs are over, and the
        # sweep's own files are what keeps their results together
        with _SweepSignals(None) as ending:
            write_sweep_outputs(where, [(p.angle_deg, Path(os.path.abspath(path)))
                                        for p, path in runs], command, lost)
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
            print(f"granular-flow: the run failed at "
                  f"{', '.join(f'{a:g}' for a in sorted(failures))} deg (summary.csv says why)",
                  file=sys.stderr)
            return 1
        return 0
