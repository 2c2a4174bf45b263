"""``granular-flow budget``: the error budget of a scene (time, space,
regularisation, depth, each measured; times in sqrt(d/g))."""
from __future__ import annotations

import json
import sys

from ..studies import converged as pde
from ..studies import budget, study
from ..app.output_folder import LOG_NAME, claim_out, folder_label, record_of
from ..app.runner import _jsonable, _versions
from ..app.solver_log import SolverLog
from .common import cache_of, cache_writes, checked_scene

#: The files the command writes into its --out folder (what --overwrite replaces).
BUDGET_FILES = ("error_budget.md", "error_budget.json", LOG_NAME)
#: The budget's record: ``"files"`` lists what a later --overwrite may replace.
BUDGET_RECORD = "error_budget.json"


def budget_command(args, command) -> int:
    t_end, params = checked_scene(args, scale=4)     # the refined grid of its space part
    cache = cache_of(args)
    with claim_out(args.out, overwrite=args.overwrite, names=BUDGET_FILES, record=BUDGET_RECORD,
                   default=f"budget_theta_{folder_label(args.angle)}") as folder, \
            SolverLog(folder.path, replace=args.overwrite), cache_writes(cache):
        return _budget(args, t_end, command, params, cache, folder)


def _budget(args, t_end, command, params, cache, folder) -> int:
    from ..studies import durations
    from ..app.long_run import Progress, RowSignals, announce, exit_of, interrupted_words

    out = folder.path
    times = study.study_times(t_end)
    estimate, parts, before = durations.budget(params, times, cache)
    progress = Progress(parts, quiet=args.quiet, what="part")
    result: dict = {}
    with RowSignals() as signals:
        try:
            # after the handlers are in place: a signal from here on keeps what finished
            announce("budget", estimate)
            ref, _ = study.get_time_reference(params, times, cache)
            converged = pde.converged(params, times, cache.directory / "converged")
            progress.begin()
            budget.error_budget(params, times, ref, converged, out=result,
                                progress=progress.step)
        except BaseException as exc:
            # a signal's exception may reach here wrapped by compiled code
            if signals.received is None and not isinstance(exc, KeyboardInterrupt):
                raise
            signum = signals.received or getattr(exc, "signum", None)
            what = interrupted_words(signum)
            finished = [k for k in budget.PARTS if k in result]
            if not any(k in result for k in budget.PARTS[1:]):
                print(f"granular-flow: interrupted ({what}) before the first part of the "
                      f"budget finished; nothing was kept", file=sys.stderr)
                return exit_of(signum)
            with signals.deferred():
                _write_budget(command, params, times, result, folder,
                              {"state": "interrupted", "signal": what,
                               "parts_finished": finished})
            print(f"granular-flow: interrupted ({what}) after measuring "
                  f"{', '.join(finished)}; kept in {out}/error_budget.md and .json",
                  file=sys.stderr)
            return exit_of(signum)
        with signals.deferred():
            table = _write_budget(command, params, times, result, folder, {"state": "finished"})
    print(table)
    print(f"outputs in {out}")
    if signals.received is not None:
        return exit_of(signals.received)
    return 0


def _write_budget(command, params, times, result, folder, state) -> str:
    """``error_budget.md`` and ``.json`` of the parts in ``result``; the table."""
    title = (f"{params.angle_deg:g} deg, grid {params.cells_y}x{params.cells_z}, H = "
             f"{params.H:g} d, delta = eps = {params.delta:g}, t = 0..{times[-1]:g}")
    table = budget.markdown(result, params)
    stopped = (f"**Interrupted** ({state['signal']}): the parts measured before it only "
               f"({', '.join(state['parts_finished'])}).\n\n"
               if state["state"] == "interrupted" else "")
    with folder.staged() as tmp:
        (tmp / "error_budget.md").write_text(
            f"# Error budget: {title}\n\n{stopped}Error: max over the output times "
            f"{', '.join(f'{t:g}' for t in times[1:])} of the relative error.\n\n{table}\n")
        (tmp / "error_budget.json").write_text(json.dumps(
            {**record_of(command, BUDGET_FILES), **state, "scene": params.describe(),
             "times": list(times),
             "budget": _jsonable(result), "versions": _versions()},
            indent=2, default=str) + "\n")
    return table
