"""``granular-flow stress``: run every (case, backend) of
:mod:`problems.granular.studies.stress` in a fresh process (its peak memory is its
own), and write ``stress.csv`` and ``stress.md``."""
from __future__ import annotations

import csv
import json
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from . import stress

#: The files the command writes into its --out folder (what --overwrite replaces).
STRESS_FILES = ("stress.csv", "stress.md", "stress.json")
COLUMNS = ("group", "case", "backend", "status", "error_Vs", "steps", "failures", "restarts", "rhs", "jac",
           "seconds", "peak_mb", "check_ok", "check")


def _reference_task(case):
    ref = stress.reference_run(case)
    return None if ref is None else {"t": ref["t"], "Vs": ref["Vs"], "steps": ref["steps"],
                                     "seconds": ref["seconds"]}


def _case_task(case, method, reference):
    return stress.run_case(case, method, reference)


def _isolated(fn, *args):
    """``fn(*args)`` in a spawned process of its own, so that its peak memory
    is its own and a crash of a library takes down only that run."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        return pool.submit(fn, *args).result()


def _crash_row(case, method, exc) -> dict:
    return {"case": case.name, "group": case.group, "backend": method,
            "status": f"failed: the process crashed ({type(exc).__name__}: {exc})",
            "check": "no result", "check_ok": False}


def run_suite(cases, jobs: int, methods=None, progress=None) -> list[dict]:
    """References first, then every (case, backend), each in a process of its
    own, ``jobs`` at a time; rows in the order of the cases."""
    def reference(case):
        try:
            return _isolated(_reference_task, case)
        except Exception:             # noqa: BLE001 - a crashed reference is no reference
            return None

    def one(case, method, ref):
        try:
            row = _isolated(_case_task, case, method, ref)
        except Exception as exc:      # noqa: BLE001 - BrokenProcessPool and the like
            row = _crash_row(case, method, exc)
        if progress:
            progress(row)
        return row

    with ThreadPoolExecutor(max_workers=jobs) as threads:
        refs = list(threads.map(reference, cases))
        tasks = [(case, m, ref) for case, ref in zip(cases, refs) for m in case.methods
                 if not methods or m in methods or m in ("euler", "rk4")]
        return list(threads.map(lambda task: one(*task), tasks)), refs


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


def write(rows, out: Path, header: str, convergence=()) -> None:
    with open(out / "stress.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(COLUMNS)
        for r in rows:
            wr.writerow([_fmt(r.get(c)) for c in COLUMNS])
    verdict = {True: "yes", False: "**no**", None: "measured"}
    lines = [f"# Stress suite\n\n{header}\n\n'time err Vs': the time-integration error alone, "
             "against a tight run of the same case on the same grid (not the error against the "
             "PDE).\n",
             "| group | case | backend | outcome | time err Vs | steps | failures | restarts | RHS | Jac "
             "| solve [s] | peak RSS [MB] | check | what the check found |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        err = f"{r['error_Vs']:.1e}" if r.get("error_Vs") is not None else "—"
        lines.append(f"| {r['group']} | {r['case']} | {r['backend']} | {r['status']} | {err} | "
                     f"{_fmt(r.get('steps')) or '—'} | {_fmt(r.get('failures')) or '—'} | "
                     f"{_fmt(r.get('restarts')) or '—'} | "
                     f"{_fmt(r.get('rhs'))} | {_fmt(r.get('jac'))} | {_fmt(r.get('seconds'))} | "
                     f"{_fmt(r.get('peak_mb'))} | {verdict[r.get('check_ok')]} | {r['check']} |")
    if convergence:
        lines += ["", "Convergence as delta = eps falls (IDA at rtol 1e-9; max over t >= 0.5 of "
                  "the relative change of Vs(t)):", "", "| from -> to | change of Vs |",
                  "|---|---|", *convergence]
    (out / "stress.md").write_text("\n".join(lines) + "\n")
    (out / "stress.json").write_text(json.dumps(rows, indent=2, default=str) + "\n")
