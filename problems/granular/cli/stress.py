"""``granular-flow stress``: the stiff and extreme cases on every backend
(:mod:`~problems.granular.studies.stress`), the report in ``--out``."""
from __future__ import annotations

import sys

from ..app.provenance import generated_by
from ..app import solver_tuning as tuning
from ..errors import InputError
from ..studies import stress
from ..studies.stress_report import STRESS_FILES, regularisation_convergence, run_suite, write
from ..app.output_folder import LOG_NAME, claim_out, record_of
from ..app.solver_log import SolverLog


def stress_command(args, command) -> int:
    if args.jobs < 1:
        raise InputError(f"--jobs = {args.jobs} is invalid: allowed an integer >= 1")
    cases = stress.cases(quick=args.quick)
    if args.cases:
        cases = [c for c in cases if any(s in c.name or s in c.group for s in args.cases)]
        if not cases:
            names = ", ".join(sorted({c.group for c in stress.cases(args.quick)}))
            raise InputError(f"--cases {args.cases}: no case matches; allowed parts of a case "
                             f"name or a group ({names})")
    methods = args.backends
    if methods:
        bad = [m for m in methods if m not in stress.ADAPTIVE]
        if bad:
            raise InputError(f"--backends {bad}: allowed {', '.join(stress.ADAPTIVE)}")

    # the cases' processes inherit the log as their standard output
    with claim_out(args.out, overwrite=args.overwrite, names=(*STRESS_FILES, LOG_NAME),
                   record="stress.json", default="stress") as folder, \
            SolverLog(folder.path, replace=args.overwrite):
        return _stress(args, command, cases, methods, folder)


def _stress(args, command, cases, methods, folder) -> int:
    from ..studies import durations
    from ..studies import stress_report
    from ..app.long_run import Progress, RowSignals, announce, exit_of, interrupted_words

    estimate, row_seconds, _ = durations.stress(cases, methods, args.jobs)
    progress = Progress(row_seconds, quiet=args.quiet)

    def report(row):
        progress.step(f"{row['group']:>24} | {row['case']:<26} | {row['backend']:<9} | "
                      f"{row['status'][:60]} | {row['check'][:70]}")

    out = folder.path
    finished: dict = {}
    header = (f"{generated_by(command)} Every row is one backend on one case at that "
              f"backend's default tolerances (the `run` command's: rtol {tuning.DEFAULT_RTOL:g}, "
              f"atol {tuning.DEFAULT_ATOL:g} for {' and '.join(tuning.LOOSE_TOLERANCE_BACKENDS)}, "
              f"rtol {tuning.TIGHT_RTOL:g}, atol {tuning.TIGHT_ATOL:g} for the others), at most "
              f"{stress.MAX_STEPS} steps per segment, in a process of "
              f"its own; `peak RSS` is that process's peak resident memory (interpreter and "
              f"libraries included). `err Vs`: max relative error of Vs(t) against IDA at rtol "
              f"1e-9 on the same case (where made). `check`: the case's own physics criterion.")
    with RowSignals() as signals:
        try:
            # after the handlers are in place: a signal from here on keeps what finished
            announce("stress", estimate)
            rows, refs = run_suite(cases, args.jobs, methods, progress=report,
                                   finished=finished)
        except BaseException as exc:
            # a signal's exception may reach here wrapped by compiled code
            if signals.received is None and not isinstance(exc, KeyboardInterrupt):
                raise
            signum = signals.received or getattr(exc, "signum", None)
            what = interrupted_words(signum)
            rows = stress_report.in_case_order(finished["rows"], cases)
            if not rows:
                print(f"granular-flow: interrupted ({what}) before the first run finished; "
                      f"nothing was kept", file=sys.stderr)
                return exit_of(signum)
            with signals.deferred(), folder.staged() as tmp:
                write(rows, tmp, f"**Interrupted** ({what}) after {len(rows)} of "
                      f"{progress.total} runs: the tables hold the finished runs only. "
                      + header, regularisation_convergence(cases, finished.get("refs") or
                                                           [None] * len(cases)),
                      {**record_of(command, (*STRESS_FILES, LOG_NAME)),
                       "state": "interrupted", "signal": what, "runs_finished": len(rows),
                       "runs_planned": progress.total})
            print(f"granular-flow: interrupted ({what}) after {len(rows)} of {progress.total} "
                  f"runs; kept the finished runs in {out} ({', '.join(STRESS_FILES)})",
                  file=sys.stderr)
            return exit_of(signum)
        with signals.deferred(), folder.staged() as tmp:
            write(rows, tmp, header, regularisation_convergence(cases, refs),
                  {**record_of(command, (*STRESS_FILES, LOG_NAME)), "state": "finished"})
    failed_checks = [r for r in rows if r.get("check_ok") is False]
    print(f"{len(rows)} runs, {sum(r['status'] == 'finished' for r in rows)} finished, "
          f"{len(failed_checks)} checks failed; outputs in {out}")
    return exit_of(signals.received) if signals.received is not None else 0
