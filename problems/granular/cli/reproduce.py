"""``granular-flow reproduce``: the paper's figures and its claims about the
model, from the model (spacing in d)."""
from __future__ import annotations

import json
import math
import sys

from ..app.provenance import generated_by
from ..errors import InputError
from ..app.output_folder import LOG_NAME, claim_out, record_of
from ..app.runner import _versions
from ..app.solver_log import SolverLog
from .common import check_adaptive


#: The figures (each with its data, ``.csv``) the command writes.
FIGURES = ("fig2a_wall_profiles", "fig2b_wall_profiles", "fig2c_wall_profiles", "fig3_Vs_Q",
           "fig4_h_lambda", "fig5_field")
#: The command's record: ``"files"`` lists what a later --overwrite may replace.
REPRODUCE_RECORD = "reproduce.json"
#: Every file the command writes into its --out folder (what --overwrite replaces).
REPRODUCE_FILES = (REPRODUCE_RECORD, "paper_claims.md", *(f"{f}.png" for f in FIGURES),
                   *(f"{f}.csv" for f in FIGURES), "fig5_frontier.csv", LOG_NAME)


def reproduce_command(args, command) -> int:
    from ..studies import reproduce

    check_adaptive("--backend", args.backend)
    if args.spacing is not None:
        spacing = args.spacing
    else:
        spacing = reproduce.QUICK_SPACING_D if args.quick else reproduce.DEFAULT_SPACING_D
    if spacing is not None and not (math.isfinite(spacing) and 0.01 <= spacing <= 5):
        raise InputError(f"--spacing = {spacing!r} is invalid: allowed 0.01 <= spacing <= 5 (d)")
    with claim_out(args.out, overwrite=args.overwrite, names=REPRODUCE_FILES,
                   record=REPRODUCE_RECORD, default="reproduce") as folder, \
            SolverLog(folder.path, replace=args.overwrite):
        return _reproduce(args, command, spacing, folder)


def _reproduce(args, command, spacing, folder) -> int:
    from ..studies import durations, reproduce
    from ..app.long_run import Progress, RowSignals, announce, exit_of, interrupted_words

    estimate, rows = durations.reproduce(spacing, args.backend)
    progress = Progress(rows, quiet=args.quiet, what="angle")
    runs: dict = {}

    def report(angle, run):
        runs[angle] = run
        sol = run.solution
        progress.step(f"{angle:g} deg: {run.params.cells_y}x{run.params.cells_z} cells, "
                      f"{sol.message}, {sol.stats.wall_time:.1f} s")

    out = folder.path
    with RowSignals() as signals:
        try:
            # after the handlers are in place: a signal from here on keeps what finished
            announce("reproduce", estimate)
            reproduce.run_all(spacing, args.backend, progress=report)
        except BaseException as exc:
            # a signal's exception may reach here wrapped by compiled code
            if signals.received is None and not isinstance(exc, KeyboardInterrupt):
                raise
            signum = signals.received or getattr(exc, "signum", None)
            what = interrupted_words(signum)
            if not runs:
                print(f"granular-flow: interrupted ({what}) before the first angle finished; "
                      f"nothing was kept", file=sys.stderr)
                return exit_of(signum)
            with signals.deferred(), folder.staged() as tmp:
                _write_record(args, command, spacing, runs, tmp, [], [],
                              {"state": "interrupted", "signal": what,
                               "angles_finished": list(runs),
                               "angles_planned": list(reproduce.ANGLES)})
            print(f"granular-flow: interrupted ({what}) after {len(runs)} of "
                  f"{len(reproduce.ANGLES)} angles ({', '.join(f'{a:g}' for a in runs)} deg); "
                  f"their runs are summarised in {out}/reproduce.json (the figures and claims "
                  f"need every angle)", file=sys.stderr)
            return exit_of(signum)
        failed = [a for a, r in runs.items() if not r.solution.success]
        if failed:
            for a in failed:
                print(f"granular-flow: the run at {a:g} deg failed: {runs[a].solution.message}",
                      file=sys.stderr)
            return 1
        with signals.deferred(), folder.staged() as tmp:
            items = _write_reproduce(args, command, spacing, runs, tmp)
    for j, item in enumerate(items, 1):
        print(f"claim {j}: {'holds' if item['holds'] else 'does NOT hold'}: {item['claim']}")
    print(f"outputs in {out}")
    return exit_of(signals.received) if signals.received is not None else 0


def _write_reproduce(args, command, spacing, runs, tmp) -> list:
    from ..studies import reproduce
    from ..studies.reproduce_plots import all_figures

    figures = all_figures(runs, tmp)
    items = reproduce.claims(runs)
    header = (f"{generated_by(command)} From the model runs of this folder: "
              f"grid {'the default graded grid' if spacing is None else f'spacing {spacing:g} d'}, "
              f"delta = eps = {runs[26.1].params.delta:g}, "
              f"{args.backend} at rtol 1e-6, from rest to t = {reproduce.T_END:g} sqrt(d/g), "
              f"then the steady state by Newton. Units: d, sqrt(d/g) "
              f"({reproduce.TIME_UNIT_S * 1e3:.2f} ms), sqrt(g d).")
    (tmp / "paper_claims.md").write_text(reproduce.claims_markdown(items, header))
    _write_record(args, command, spacing, runs, tmp, items, figures, {"state": "finished"})
    return items


def _write_record(args, command, spacing, runs, tmp, items, figures, state) -> None:
    """``reproduce.json``: the runs (those finished, when ``state`` says
    interrupted), the claims and the figures."""
    files = REPRODUCE_FILES if state["state"] == "finished" else (REPRODUCE_RECORD, LOG_NAME)
    (tmp / "reproduce.json").write_text(json.dumps({
        **record_of(command, files), **state, "spacing_d": spacing, "backend": args.backend,
        "claims": items, "figures": figures,
        "runs": {f"{a:g}": {"scene": r.params.describe(), "success": r.solution.success,
                            "message": r.solution.message, "stats": r.solution.stats.as_dict(),
                            "steady_converged": r.steady_converged}
                 for a, r in runs.items()},
        "versions": _versions()}, indent=2, default=str) + "\n")
