"""One run of ``granular-flow run`` (or one angle of a sweep) into an output
folder the caller has claimed: the writer, the solve, the end files, and the
signals that end a run early.

Signals: the first Ctrl-C (SIGINT) or SIGTERM (what batch schedulers send)
asks the solve to stop at the next output time, and everything so far is
kept (``run.json`` says ``interrupted``; exit 130 for SIGINT, 143 for
SIGTERM); a second one aborts the solve at once, and the end files are still
written.  While the end files are being written every signal is deferred, so
they are always complete."""
from __future__ import annotations

import math
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .params import ChannelParams

#: Exit status of a run ended by a signal (128 + the signal number).
EXIT_OF_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
#: How a signal is named in messages.
SIGNAL_WORDS = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}


class Aborted(KeyboardInterrupt):
    """A second signal: the solve is abandoned at once."""

    def __init__(self, signum: int) -> None:
        super().__init__(SIGNAL_WORDS.get(signum, f"signal {signum}"))
        self.signum = signum


def exit_status_of(exc: BaseException) -> int:
    """The exit status of a run ended by ``exc`` (a KeyboardInterrupt)."""
    return EXIT_OF_SIGNAL.get(getattr(exc, "signum", signal.SIGINT), 130)


class Signals:
    """SIGINT and SIGTERM during one run (see the module docstring).
    ``received`` is the first signal's number (``None``: none came);
    ``ending`` is set once the end files are being written."""

    HANDLED = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.writer = None
        self.received: int | None = None
        self.ending = False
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
        if self.ending:
            self.received = self.received or signum
            print(f"\ngranular-flow: {words}: writing the end files first", file=sys.stderr)
            return
        if self.received is not None:
            raise Aborted(signum)
        self.received = signum
        if self.writer is not None:
            self.writer.interrupted = True
        print(f"\ngranular-flow: {words}: stopping at the next output time (again to abort "
              f"at once; the end files are still written)", file=sys.stderr)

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

    @property
    def exit_status(self) -> int:
        if self.state == "interrupted":
            return EXIT_OF_SIGNAL.get(self.signum, 130)
        return 1 if self.state == "failed" else 0


def output_times_of(settings: dict) -> np.ndarray:
    """The scene's output times (or the default set), with 0, t_end and any
    field times added."""
    from .runner import output_times

    t_end = settings["t_end"]
    listed = settings["times"]
    times = output_times(t_end) if listed is None else np.asarray(listed, float)
    fields = settings["fields"]
    extra = [0.0, t_end] + (list(fields) if isinstance(fields, list) else [])
    return np.unique(np.concatenate([times, extra]))


def run_one(params: ChannelParams, settings: dict, out: Path, command: list[str],
            progress: bool) -> Outcome:
    """Run one scene, streaming its outputs into ``out`` (a folder claimed by
    the caller)."""
    from .outputs import RunWriter
    from .runner import (build_system, default_form, run, run_header, run_record,
                         with_schedule_depth)
    from .scene import to_toml

    with Signals() as signals:
        # the depth a schedule or ramp runs at, so that the writer's grid is the run's
        params = with_schedule_depth(params, settings["schedule"] or settings["ramp"])
        times = output_times_of(settings)
        system = build_system(params, settings["form"] or default_form(settings["backend"]),
                              observables=settings["observables"], reduce=settings["reduce"])
        header = run_header(system, backend=settings["backend"], rtol=settings["rtol"],
                            atol=settings["atol"], command=command)
        scene = settings["scene"]
        header.update(scene=scene, scene_toml=to_toml(scene))
        notes = []
        if settings.get("accuracy") is not None:
            from .accuracy_options import describe_choice

            header["target_error"] = settings["accuracy"].describe()
            notes.append(describe_choice(settings["accuracy"], params))
        writer = RunWriter(out, system, header, fields=settings["fields"],
                           formats=settings["formats"])
        signals.ending = True               # run.json "running" and scene.toml, whole
        writer.open()
        (out / "scene.toml").write_text(header["scene_toml"])
        signals.ending = False
        signals.attach(writer)
        angles = [params.angle_deg] + [a for _, a in settings["schedule"] + settings["ramp"]]
        static = not settings["force"] and all(params.with_(angle_deg=a).below_threshold
                                               for a in angles)
        if static:
            signals.ending = True
            return _answer_no_flow(params, system, writer, times)
        try:
            result = run(params, backend=settings["backend"], rtol=settings["rtol"],
                         atol=settings["atol"], options=settings["options"], progress=progress,
                         times=times, form=settings["form"],
                         schedule=tuple(settings["schedule"]), ramp=tuple(settings["ramp"]),
                         stop_steady=settings["stop_steady"],
                         observables=settings["observables"], reduce=settings["reduce"],
                         observers=[writer], first_system=system)
        except BaseException as exc:
            signals.ending = True
            stopped = isinstance(exc, KeyboardInterrupt)
            state = "interrupted" if stopped else "crashed"
            how = f" ({exc})" if isinstance(exc, Aborted) else ""
            writer.close({"state": state, "success": False, "integrated": True,
                          "message": f"{state} at t = {writer.t[-1] if writer.t else 0:.6g}"
                                     f"{how}: {type(exc).__name__}: {exc}",
                          "t_reached": writer.t[-1] if writer.t else 0.0})
            raise
        signals.ending = True
        record = run_record(result)
        sol = result.solution
        stopped = (writer.stopped_at is not None and sol.t[-1] < times[-1]
                   and result.t_steady is None)
        if stopped:
            words = SIGNAL_WORDS.get(signals.received, "a signal")
            record.update(state="interrupted", success=False,
                          message=f"interrupted at t = {sol.t[-1]:.6g} ({words}); outputs up "
                                  f"to there are kept")
            record["verdict"] = f"interrupted at t = {sol.t[-1]:.6g}"
        if settings.get("error_estimate") and sol.success and not stopped:
            notes.append(_estimate(params, settings, sol, writer, record))
        writer.close(record)
        if not settings["no_plots"] and "csv" in settings["formats"]:
            from .plots import plot_run

            plot_run(sol, system.grid.z_centres, out, result.params.angle_deg)
        nan = np.full(sol.t.size, np.nan)
        series = np.array([sol.t, sol["Vs"], sol["Q"], sol.observables.get("h", nan)])
        return Outcome(params.angle_deg, record["state"], record["message"], record["verdict"],
                       series, signals.received if stopped else None, tuple(notes))


def _estimate(params, settings, sol, writer, record) -> str:
    """The run's a-posteriori error estimate into ``record`` and the
    writer's series (``Vs_error``, ``Q_error``); its summary line."""
    from .accuracy_options import describe_estimate, estimate_record, estimate_run

    print("granular-flow: estimating the error (the grid coarsened by 2, then rtol x 10)",
          file=sys.stderr, flush=True)
    times = np.asarray(sol.t, float)
    extra = estimate_run(params, settings, times)
    est, series = estimate_record({k: np.asarray(sol[k]) for k in ("Vs", "Q")}, extra, times)
    record["error_estimate"] = est
    writer.extra_series.update(series)
    return describe_estimate(est)


def _answer_no_flow(params: ChannelParams, system, writer, times) -> Outcome:
    """Below the threshold the pile stays at rest (known answer 2):
    the outputs are the rest state at the output times, not integrated."""
    rest = np.zeros(system.n)
    for t in times:
        writer.on_output(float(t), rest, system.observables(float(t), rest))
    said = (f"no flow: tan(theta) = {math.tan(params.theta):.4f} <= mu_s = {params.mu_s:.4f}, "
            f"so the pile stays at rest; answered without integrating (--force integrates "
            f"the regularised model, which creeps at the scale delta H + eps)")
    message = "not integrated: below the threshold angle"
    writer.close({"state": "not integrated", "integrated": False, "success": True, "status": 0,
                  "message": message, "verdict": said, "t_reached": float(times[-1])})
    zeros = np.zeros(times.size)
    return Outcome(params.angle_deg, "not integrated", message, said,
                   np.array([times, zeros, zeros, zeros]))


def report_run(out: Path, outcome: Outcome) -> int:
    """Print how a run ended; its exit status."""
    print(f"theta = {outcome.angle:g} deg: {outcome.message}; {outcome.verdict}")
    for note in outcome.notes:
        print(note)
    print(f"outputs in {out}")
    if outcome.state == "interrupted":
        print(f"granular-flow: interrupted: {outcome.message} (outputs kept in {out})",
              file=sys.stderr)
    elif outcome.state == "failed":
        print(f"granular-flow: integration failed: {outcome.message} (partial outputs kept in "
              f"{out})", file=sys.stderr)
    return outcome.exit_status


class _SweepSignals:
    """The sweep's own process: a SIGTERM is passed on once to the runs'
    processes (each then stops at its next output time and writes its end
    files); Ctrl-C reaches them from the terminal by itself.  The runs not
    yet started are cancelled."""

    def __init__(self, pool, futures) -> None:
        self.pool, self.futures = pool, futures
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
        for fut in self.futures:
            fut.cancel()
        if first and signum == signal.SIGTERM:
            import os

            for pid in list(getattr(self.pool, "_processes", None) or {}):
                try:
                    os.kill(pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass

    def __exit__(self, *exc) -> bool:
        for s, previous in self._previous.items():
            signal.signal(s, previous)
        return False


def run_sweep(args, params, scene_of, command: list[str], progress: bool) -> int:
    """Every angle of a sweep, each in a process of its own and a folder of
    its own (``theta_<angle>``, claimed here), then the sweep's plots.
    Raises :class:`~problems.granular.errors.InputError` before anything
    runs if a folder cannot be claimed."""
    import multiprocessing
    from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
    from contextlib import ExitStack

    from tqdm import tqdm

    from .output_folder import SWEEP_FILES, OutputFolder, claim_out, folder_label
    from .plots import plot_sweep

    with ExitStack() as held:
        folder = held.enter_context(claim_out(args.out, overwrite=args.overwrite,
                                              default="sweep", names=SWEEP_FILES))
        out = folder.path
        folder.clear_known()
        runs = []
        for p in params:
            sub = held.enter_context(OutputFolder(out / f"theta_{folder_label(p.angle_deg)}",
                                                  overwrite=args.overwrite).claim())
            sub.clear_known()
            runs.append((p, sub.path))
        series, failures, stopped = {}, [], []
        # spawn, not fork: forking a process whose BLAS or SuperLU threads hold
        # locks can deadlock the children.
        with ProcessPoolExecutor(max_workers=args.jobs,
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(run_one, p, scene_of(p), path, command, False)
                       for p, path in runs]
            with _SweepSignals(pool, futures) as signals:
                for fut in tqdm(as_completed(futures), total=len(futures), desc="angles",
                                disable=not progress, file=sys.stderr):
                    try:
                        outcome = fut.result()
                    except CancelledError:
                        continue
                    series[outcome.angle] = outcome.series
                    print(f"theta = {outcome.angle:g} deg: {outcome.message}; {outcome.verdict}")
                    if outcome.state == "failed":
                        failures.append(outcome.angle)
                    elif outcome.state == "interrupted":
                        stopped.append(outcome)
        if not args.no_plots and series:
            plot_sweep(series, out)
        print(f"outputs in {out}")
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
