"""``granular-flow budget``: the error budget of a scene (time, space,
regularisation, depth, each measured; times in sqrt(d/g))."""
from __future__ import annotations

import json

from ...model import converged as pde
from ...studies import budget, study
from ..output_folder import LOG_NAME, claim_out, folder_label
from ..runner import _jsonable, _versions
from ..solver_log import SolverLog
from .common import cache_of, checked_scene

#: The files the command writes into its --out folder (what --overwrite replaces).
BUDGET_FILES = ("error_budget.md", "error_budget.json", LOG_NAME)


def budget_command(args, command) -> int:
    t_end, params = checked_scene(args, scale=4)     # the refined grid of its space part
    cache = cache_of(args)
    with claim_out(args.out, overwrite=args.overwrite, names=BUDGET_FILES,
                   default=f"budget_theta_{folder_label(args.angle)}") as folder, \
            SolverLog(folder.path, replace=args.overwrite):
        return _budget(t_end, command, params, cache, folder)


def _budget(t_end, command, params, cache, folder) -> int:
    out = folder.path
    times = study.study_times(t_end)
    ref, _ = study.get_time_reference(params, times, cache)
    converged = pde.converged(params, times, cache.directory / "converged")
    result = budget.error_budget(params, times, ref, converged)
    title = (f"{params.angle_deg:g} deg, grid {params.cells_y}x{params.cells_z}, H = "
             f"{params.H:g} d, delta = eps = {params.delta:g}, t = 0..{t_end:g}")
    table = budget.markdown(result, params)
    with folder.staged() as tmp:
        (tmp / "error_budget.md").write_text(
            f"# Error budget: {title}\n\nError: max over the output times "
            f"{', '.join(f'{t:g}' for t in times[1:])} of the relative error.\n\n{table}\n")
        (tmp / "error_budget.json").write_text(json.dumps(
            {"command": command, "scene": params.describe(), "times": list(times),
             "budget": _jsonable(result), "versions": _versions()},
            indent=2, default=str) + "\n")
    print(table)
    print(f"outputs in {out}")
    return 0
