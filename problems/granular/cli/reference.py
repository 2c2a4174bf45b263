"""``granular-flow reference``: compute and cache the time and refinement
references of a scene (times in sqrt(d/g))."""
from __future__ import annotations

from ..studies import study
from ..app.solver_log import SolverLog
from .common import cache_of, cache_writes, checked_scene


def reference_command(args, command) -> int:
    t_end, params = checked_scene(args, scale=1 if args.kind == "time" else 4)
    times = study.study_times(t_end)
    cache = cache_of(args)
    with SolverLog(None), cache_writes(cache):      # no output folder: a temporary log
        return _reference(args, params, times, cache)


def _reference(args, params, times, cache) -> int:
    ref, cached = study.get_time_reference(params, times, cache)
    print(f"time reference (CVODE rtol {ref.how['rtol']:g}, checked at {ref.how['check_rtol']:g}"
          f"{', cached' if cached else ''}): estimated error Vs {ref.estimated_error['Vs']:.1e}, "
          f"Q {ref.estimated_error['Q']:.1e}")
    if args.kind in ("refinement", "both"):
        fine, cached = study.get_refinement_reference(params, times, cache)
        print(f"refinement reference (grid {fine.how['grid']}, delta {fine.how['delta']:g}, "
              f"eps {fine.how['eps']:g}{', cached' if cached else ''}): space + "
              f"regularisation error of the scene Vs {fine.estimated_error['Vs']:.1e}, "
              f"Q {fine.estimated_error['Q']:.1e}")
    print(f"cache: {cache.directory}")
    return 0
