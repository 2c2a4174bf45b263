"""``granular-flow stress``: run every (case, backend) of
:mod:`problems.granular.studies.stress` in a fresh process (its peak memory is its
own), and write ``stress.csv`` and ``stress.md``."""
from __future__ import annotations

import csv
import json
import math
import multiprocessing
import os
import signal
import threading
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from . import stress

#: The files the command writes into its --out folder (what --overwrite replaces).
STRESS_FILES = ("stress.csv", "stress.md", "stress.json")
COLUMNS = ("group", "case", "backend", "status", "rtol", "atol", "error_Vs", "steps", "failures", "restarts", "rhs", "jac",
           "seconds", "peak_mb", "check_ok", "check")


def _reference_task(case):
    ref = stress.reference_run(case)
    return None if ref is None else {"t": ref["t"], "Vs": ref["Vs"], "steps": ref["steps"],
                                     "seconds": ref["seconds"]}


def _case_task(case, method, reference):
    return stress.run_case(case, method, reference)


#: Set when the suite is being stopped (a signal): no new run starts, and
#: the runs under way are ended (:func:`stop`).
_STOP = threading.Event()
#: The process pools of the runs under way (each holds one run's process).
_POOLS: set = set()
_POOLS_LOCK = threading.Lock()


class Stopped(Exception):
    """The suite is being stopped: the run was not started, or was ended."""


def _isolated(fn, *args):
    """``fn(*args)`` in a spawned process of its own, so that its peak memory
    is its own and a crash of a library takes down only that run."""
    if _STOP.is_set():
        raise Stopped()
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        with _POOLS_LOCK:
            _POOLS.add(pool)
        try:
            return pool.submit(fn, *args).result()
        finally:
            with _POOLS_LOCK:
                _POOLS.discard(pool)


def stop() -> None:
    """End the suite: no run starts any more, and the processes of the runs
    under way (started by this suite) get SIGTERM."""
    _STOP.set()
    with _POOLS_LOCK:
        pools = list(_POOLS)
    for pool in pools:
        for pid in list(getattr(pool, "_processes", None) or {}):
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass


def _crash_row(case, method, exc) -> dict:
    return {"case": case.name, "group": case.group, "backend": method,
            "status": f"failed: the process crashed ({type(exc).__name__}: {exc})",
            "check": "no result", "check_ok": False}


def run_suite(cases, jobs: int, methods=None, progress=None, finished=None) -> list[dict]:
    """References first, then every (case, backend), each in a process of its
    own, ``jobs`` at a time; rows in the order of the cases.  ``finished``: a
    dict that holds ``"refs"`` once the references are made and ``"rows"``,
    each row as it finishes (what an interruption keeps); on any exception
    (a signal's) the runs under way are ended (:func:`stop`) before it
    propagates."""
    finished = {} if finished is None else finished
    finished.setdefault("rows", [])
    _STOP.clear()

    def reference(case):
        try:
            return _isolated(_reference_task, case)
        except Exception:             # noqa: BLE001 - a crashed reference is no reference
            return None

    def one(case, method, ref):
        try:
            row = _isolated(_case_task, case, method, ref)
        except Exception as exc:      # noqa: BLE001 - BrokenProcessPool and the like
            if _STOP.is_set():        # ended by the stop: not a finished row
                return None
            row = _crash_row(case, method, exc)
        if _STOP.is_set():
            return None
        finished["rows"].append(row)
        if progress:
            progress(row)
        return row

    threads = ThreadPoolExecutor(max_workers=jobs)
    try:
        refs = list(threads.map(reference, cases))
        finished["refs"] = refs
        tasks = [(case, m, ref) for case, ref in zip(cases, refs) for m in case.methods
                 if not methods or m in methods or m in ("euler", "rk4")]
        rows = list(threads.map(lambda task: one(*task), tasks))
    except BaseException:
        stop()
        threads.shutdown(wait=True, cancel_futures=True)
        raise
    threads.shutdown()
    return rows, refs


def in_case_order(rows, cases) -> list[dict]:
    """``rows`` (finished in any order) in the order of the cases and their backends."""
    order = {(c.group, c.name, m): j for j, c in enumerate(cases) for m in c.methods}
    return sorted(rows, key=lambda r: order.get((r["group"], r["case"], r["backend"]),
                                                len(order)))


def regularisation_convergence(cases, refs) -> list[str]:
    """Markdown rows: how much Vs(t) and the cost of the reference run change
    from one delta to the next (from the IDA rtol 1e-9 references)."""
    rows, previous = [], None
    for case, ref in zip(cases, refs):
        if case.group != "regularisation" or ref is None:
            continue
        m = ref["t"] >= 0.5
        if previous is not None:
            prev = np.interp(ref["t"][m], previous["t"], previous["Vs"])
            change = float(np.max(np.abs(ref["Vs"][m] - prev) / ref["Vs"][m]))
            rows.append(f"| {previous['name']} -> {case.name} | {change:.1e} |")
        previous = {**ref, "name": case.name}
    return rows


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.3g}" if math.isfinite(v) else str(v)
    return str(v)


def write(rows, out: Path, header: str, convergence=(), state=None) -> None:
    """``stress.csv``, ``stress.md`` and ``stress.json`` of ``rows``;
    ``state``: how the suite ended (``{"state": "finished"}`` unless told), in
    ``stress.json`` beside the rows."""
    with open(out / "stress.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(COLUMNS)
        for r in rows:
            wr.writerow([_fmt(r.get(c)) for c in COLUMNS])
    verdict = {True: "yes", False: "**no**", None: "measured"}
    lines = [f"# Stress suite\n\n{header}\n\n'time err Vs': the time-integration error alone, "
             "against a tight run of the same case on the same grid (not the error against the "
             "PDE).\n",
             "| group | case | backend | rtol, atol | outcome | time err Vs | steps | failures | restarts | RHS | Jac "
             "| solve [s] | peak RSS [MB] | check | what the check found |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        err = f"{r['error_Vs']:.1e}" if r.get("error_Vs") is not None else "—"
        tols = (f"{r['rtol']:g}, {r['atol']:g}" if r.get("rtol") is not None else "—")
        lines.append(f"| {r['group']} | {r['case']} | {r['backend']} | {tols} | {r['status']} | {err} | "
                     f"{_fmt(r.get('steps')) or '—'} | {_fmt(r.get('failures')) or '—'} | "
                     f"{_fmt(r.get('restarts')) or '—'} | "
                     f"{_fmt(r.get('rhs'))} | {_fmt(r.get('jac'))} | {_fmt(r.get('seconds'))} | "
                     f"{_fmt(r.get('peak_mb'))} | {verdict[r.get('check_ok')]} | {r['check']} |")
    if convergence:
        lines += ["", "Convergence as delta = eps falls (IDA at rtol 1e-9; max over t >= 0.5 of "
                  "the relative change of Vs(t)):", "", "| from -> to | change of Vs |",
                  "|---|---|", *convergence]
    (out / "stress.md").write_text("\n".join(lines) + "\n")
    record = {**(state or {"state": "finished"}), "rows": rows}
    (out / "stress.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
