"""Accuracy studies: reference solutions (made once, cached, with their own
error estimate), error norms against them, and work-precision sweeps.

Error norms (of an observable time series ``x(t_j)`` against the reference
``r(t_j)``, over the output times after the first, where both start from the
same state):

* ``max_rel``: ``max_j |x_j - r_j| / |r_j|``
* ``rms_rel``: ``sqrt(mean_j (|x_j - r_j| / |r_j|)^2)``
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import time as _time
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .solving import FIXED_STEP_METHODS, solve

NORMS = ("max_rel", "rms_rel")


def relative_errors(values, reference) -> dict:
    """The two norms of :data:`NORMS` of ``values`` against ``reference``
    (arrays over the output times, the first one skipped)."""
    x, r = np.asarray(values, float)[1:], np.asarray(reference, float)[1:]
    rel = np.abs(x - r) / np.abs(r)
    return {"max_rel": float(np.max(rel)), "rms_rel": float(np.sqrt(np.mean(rel ** 2)))}


@dataclass
class Reference:
    """A reference solution: the observables ``keys`` at ``times``, how it
    was made, and its own estimated error (``max_rel`` per key)."""

    times: np.ndarray
    values: dict
    estimated_error: dict
    how: dict

    def __getitem__(self, key: str) -> np.ndarray:
        return self.values[key]


def time_reference(make_system, times, keys, *, method: str = "cvode", rtol: float = 1e-10,
                   atol: float = 1e-14, check_factor: float = 10.0, **options) -> Reference:
    """Integrate at ``rtol`` and at ``rtol / check_factor``; the tighter run
    is the reference, and the difference of the two its estimated
    time-integration error (an upper estimate: the difference is mostly the
    looser run's error).  Raises if either run fails."""
    runs, seconds = [], []
    for tol in (rtol, rtol / check_factor):
        sol = solve(make_system(), times, method=method, rtol=tol, atol=atol / (rtol / tol),
                    **options)
        if not sol.success:
            raise RuntimeError(f"the reference run ({method}, rtol {tol:g}) failed: {sol.message}")
        runs.append(sol)
        seconds.append(sol.stats.wall_time)
    check, ref = runs
    return Reference(
        times=np.asarray(times, float), values={k: np.array(ref[k]) for k in keys},
        estimated_error={k: relative_errors(check[k], ref[k])["max_rel"] for k in keys},
        how={"kind": "time", "method": method, "rtol": rtol / check_factor,
             "atol": atol / check_factor, "check_rtol": rtol, "options": options,
             "seconds": seconds, "steps": [r.stats.n_steps for r in runs],
             "estimate": "max_rel difference from the run at check_rtol (an upper estimate)"})


class ReferenceCache:
    """References stored as ``<key>.npz`` + ``<key>.json`` in ``directory``;
    the key is a hash of everything that defines the reference."""

    def __init__(self, directory) -> None:
        self.directory = Path(directory)

    @staticmethod
    def key(definition: dict) -> str:
        text = json.dumps(definition, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def load(self, definition: dict) -> Reference | None:
        """The stored reference, or ``None`` when there is none or its files
        cannot be read as one (they are then recomputed by :meth:`get`)."""
        stem = self.directory / self.key(definition)
        if not (stem.with_suffix(".npz").exists() and stem.with_suffix(".json").exists()):
            return None
        try:
            meta = json.loads(stem.with_suffix(".json").read_text())
            # never pickles: a cache file is data, and may come from anywhere
            with np.load(stem.with_suffix(".npz"), allow_pickle=False) as data:
                times = np.array(data["times"], dtype=float)
                values = {k: np.array(data[k], dtype=float) for k in meta["keys"]}
            ref = Reference(times=times, values=values,
                            estimated_error=dict(meta["estimated_error"]), how=dict(meta["how"]))
        except (ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile,
                UnicodeDecodeError):
            # a damaged entry (a write cut short, a file edited by hand) is
            # one not cached: :meth:`get` computes it again and replaces it
            return None
        if times.ndim != 1 or any(v.shape[:1] != times.shape for v in values.values()):
            return None
        return ref

    def store(self, definition: dict, ref: Reference) -> Path:
        self.directory.mkdir(parents=True, exist_ok=True)
        stem = self.directory / self.key(definition)
        # Write to temporary names and rename, so a reader never sees half a file.
        tmp_npz, tmp_json = stem.with_suffix(".tmp.npz"), stem.with_suffix(".tmp.json")
        try:
            np.savez(tmp_npz, times=ref.times, **ref.values)
            tmp_json.write_text(json.dumps({"definition": definition, "keys": list(ref.values),
                                            "estimated_error": ref.estimated_error,
                                            "how": ref.how}, indent=2, default=str) + "\n")
            tmp_npz.rename(stem.with_suffix(".npz"))
            tmp_json.rename(stem.with_suffix(".json"))
        except BaseException:
            # a full disk (or a signal) part-way: no temporary is left in
            # the cache, and an entry is either whole or absent
            for leftover in (tmp_npz, tmp_json):
                leftover.unlink(missing_ok=True)
            raise
        return stem.with_suffix(".json")

    def get(self, definition: dict, compute) -> tuple[Reference, bool]:
        """The cached reference, or ``compute()`` stored; second value: was
        it cached."""
        ref = self.load(definition)
        if ref is not None:
            return ref, True
        ref = compute()
        self.store(definition, ref)
        return ref, False


# ------------------------------------------------------------ work-precision
@dataclass
class WorkPoint:
    """One method at one setting: errors (both norms, per observable),
    solve time (minimum over repeats), counters and outcome."""

    method: str
    setting: str
    errors: dict                 # key -> {"max_rel": .., "rms_rel": ..} (empty on failure)
    seconds: float
    setup_seconds: float
    repeats: int
    steps: int | None
    rhs_evals: int
    jac_evals: int
    status: str                  # "ok", "failed at t = ... (reason)", "unavailable: ..."
    message: str = ""
    info: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)   # key -> the run's values at the times

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def error(self, key: str, norm: str = "max_rel") -> float:
        return self.errors[key][norm] if self.ok else math.nan


#: Counters of :class:`SolverStats` a work point keeps (``info["counters"]``;
#: None where the backend reports none): the steps and evaluations a method
#: needs, apart from the time its implementation takes for them.
WORK_COUNTERS = ("n_steps", "n_rhs", "n_jac", "n_lin_setups", "n_nonlin_iters")


def work_point(make_system, times, method: str, setting: str, reference: Reference,
               keys, *, rtol: float, atol: float, repeats: int = 3,
               repeat_below: float = 2.0, **options) -> WorkPoint:
    """Run ``method`` once, and again up to ``repeats`` times in all while a
    run takes less than ``repeat_below`` seconds; the solve time is the
    minimum (the system is built apart and its set-up timed on its own).
    The run's :data:`WORK_COUNTERS` are kept in ``info["counters"]``."""
    best, setup, sol, n = math.inf, math.inf, None, 0
    while n < repeats:
        start = _time.perf_counter()
        system = make_system()
        setup = min(setup, _time.perf_counter() - start)
        sol = solve(system, times, method=method, rtol=rtol, atol=atol, **options)
        best, n = min(best, sol.stats.wall_time), n + 1
        if not sol.success or sol.stats.wall_time >= repeat_below:
            break
    if sol.success:
        errors = {k: relative_errors(sol[k], reference[k]) for k in keys}
        status = "ok"
    else:
        where = f" at t = {sol.t_fail:.4g}" if sol.t_fail is not None else ""
        limit = sol.info.get("stability_limit_dt")
        why = (f" ({sol.stats.reason}" + (f"; stability limit dt {limit:.2g}" if limit else "")
               + ")") if sol.stats.reason else ""
        errors, status = {}, f"failed{where}{why}"
    counters = {name: getattr(sol.stats, name) for name in WORK_COUNTERS}
    return WorkPoint(method=method, setting=setting, errors=errors, seconds=best,
                     setup_seconds=setup, repeats=n, steps=sol.stats.n_steps,
                     rhs_evals=sol.stats.n_rhs, jac_evals=sol.stats.n_jac, status=status,
                     message=sol.message, info={**_plain(sol.info), "counters": counters},
                     values={k: [float(v) for v in sol[k]] for k in keys} if sol.success else {})


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def csv_columns(keys) -> tuple[str, ...]:
    """The columns of :func:`write_csv` for the observables ``keys``."""
    return ("method", "setting", *(f"error_{k}" for k in keys), "seconds", "steps",
            "rhs_evals", "jac_evals", "status")


def write_csv(points, path, keys) -> None:
    """``method,setting,error_<key>...,seconds,steps,rhs_evals,jac_evals,status``
    for the observables ``keys``; errors in the max_rel norm, empty for a
    failed setting; seconds of solve time."""
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(csv_columns(keys))
        for p in points:
            wr.writerow([p.method, p.setting, *(_num(p.error(k)) for k in keys),
                         f"{p.seconds:.4g}", p.steps if p.steps is not None else "",
                         p.rhs_evals, p.jac_evals, p.status])


def write_json(points, reference: Reference, path, extra: dict | None = None) -> None:
    path.write_text(json.dumps({"norms": {"max_rel": "max over output times t > t0 of "
                                          "|x - ref| / |ref|",
                                          "rms_rel": "root mean square of the same"},
                                "reference": {"estimated_error": reference.estimated_error,
                                              "how": reference.how},
                                **(extra or {}),
                                "points": [asdict(p) for p in points]},
                               indent=2, default=str) + "\n")


def _num(x: float) -> str:
    return "" if not math.isfinite(x) else f"{x:.4e}"


def fastest_within(points, target: float, key: str, fixed: bool | None = None):
    """The quickest successful point with ``max_rel`` error of ``key`` at
    most ``target``; ``fixed`` restricts to fixed-step (True) or adaptive
    (False) methods."""
    good = [p for p in points if p.ok and p.error(key) <= target
            and (fixed is None or (_base(p.method) in FIXED_STEP_METHODS) == fixed)]
    return min(good, key=lambda p: p.seconds) if good else None


def _base(method: str) -> str:
    return method.split(":", 1)[0]


def markdown_table(points, keys) -> str:
    """One row per point: both norms of the error of each observable in
    ``keys``, solve time (seconds), counters and status."""
    head = " | ".join(f"err {k} ({n.split('_')[0]})" for k in keys for n in NORMS)
    rows = [f"| method | setting | {head} | solve [s] | steps | RHS | Jac | status |",
            "|---|---|" + "---|" * (len(keys) * len(NORMS)) + "---|---|---|---|---|"]
    for p in points:
        e = [f"{p.error(k, n):.2e}" if p.ok else "—" for k in keys for n in NORMS]
        rows.append(f"| {p.method} | {p.setting} | {' | '.join(e)} | {p.seconds:.3g} | "
                    f"{p.steps if p.steps is not None else '—'} | {p.rhs_evals} | "
                    f"{p.jac_evals} | {p.status} |")
    return "\n".join(rows)


def plot(points, path, title: str, reference: Reference | None = None, *, key: str) -> None:
    """Log-log error of ``key`` (max_rel) against solve time, one curve per
    method; failed settings are left out of the curves (they are in the
    table and the CSV)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    never = []
    for method in dict.fromkeys(p.method for p in points):
        # In the order of the settings (tolerance or step ladder), not of time.
        good = [p for p in points if p.method == method and p.ok and p.error(key) > 0]
        if not good:
            never.append(method)
        else:
            fixed = _base(method) in FIXED_STEP_METHODS
            ax.loglog([p.seconds for p in good], [p.error(key) for p in good],
                      "s--" if fixed else "o-", label=method + (" (fixed step)" if fixed else ""))
    if reference is not None and reference.estimated_error.get(key, 0) > 0:
        ax.axhline(reference.estimated_error[key], color="grey", lw=0.8, ls=":",
                   label="reference's own error")
    if never:
        ax.text(0.02, 0.02, "no successful setting: " + ", ".join(never), fontsize=8,
                transform=ax.transAxes)
    ax.set_xlabel("solve time [s]")
    ax.set_ylabel(f"max relative error of {key}(t) against the reference")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
