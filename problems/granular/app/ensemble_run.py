"""An ensemble (``granular-flow ensemble``, :func:`ensemble`): every member
of a :class:`~.ensemble_design.Design` a run of its own, in a folder of its
own (``member_0000``, ...), handed to one executor (:mod:`.executor`) by the
sweep's run path (:func:`.sweep_run._run_item`); then the ensemble's files:

``ensemble.csv``
    One row per member: ``member``, the varied parameters, ``status`` (how
    the run ended: finished, failed, interrupted, not integrated, not run),
    ``reason`` (why it failed), then as the sweep's ``summary.csv``:
    ``t_reached, t_steady, Vs, Q, h`` (at the last output time: ``t_end``,
    or the steady state when the run stopped there; Vs in sqrt(g d), Q in d
    sqrt(g d), h in d, times in sqrt(d/g)), ``steps, wall_time_s, folder``.
``sensitivity.csv``
    First-order sensitivity of Vs and Q to each varied parameter over the
    members that ended with an answer (``finished`` or ``not integrated``;
    not an interrupted or failed member's value where it stopped): Pearson's and Spearman's correlation,
    and the standardised coefficient of a linear regression on every
    varied parameter at once (with its R^2).
``ensemble.json``
    The command, the design and its seed, the settings (the first
    member's scene), every member's parameters, status and reason, the
    versions, and the files written (what a later ``--overwrite`` may
    replace); after a ``--resume``, each resumption under ``"resumed"``.

``--resume`` (:func:`resumable`) continues the ensemble of a folder with
the same design and settings: a member whose ``run.json`` says finished or
not integrated is kept as it is, and so is one whose run failed by itself
(``run.json`` says failed or crashed: the run's own answer) unless
``--rerun-failed``; every other member (interrupted, not run, or failed
because its worker was lost: ``run.json`` absent or still ``running``) is
run again in its folder, whose files its ``run.json`` lists (written with
this ensemble's command); then the ensemble's files are written over every
member.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError
from .ensemble_design import CheckedEnsemble, check_ensemble, make_design

ENSEMBLE_RECORD = "ensemble.json"
#: The ensemble's own files beside its members' folders.
ENSEMBLE_FILES = (ENSEMBLE_RECORD, "ensemble.csv", "sensitivity.csv", "solver.log")
#: The observables whose sensitivity is reported.
RESPONSES = ("Vs", "Q")
#: The members' statuses whose values are their answer (the sensitivities'
#: members): run to the end, or answered at rest below the threshold.
ANSWERED = ("finished", "not integrated")


def member_names(count: int) -> list[str]:
    width = max(4, len(str(count - 1)))
    return [f"member_{i:0{width}d}" for i in range(count)]


def _files() -> tuple:
    return ENSEMBLE_FILES + tuple(f".{n}.tmp" for n in ENSEMBLE_FILES)


def _versions(kind: str) -> dict:
    import platform

    import scipy

    from .provenance import git_commit, package_version

    found = {"granular-mol": package_version(), "git_commit": git_commit() or "",
             "python": platform.python_version(), "numpy": np.__version__,
             "scipy": scipy.__version__}
    if kind == "dask":
        import distributed

        found["distributed"] = distributed.__version__
    elif kind == "mpi":
        import mpi4py

        found["mpi4py"] = mpi4py.__version__
    return found


def _write_record(out: Path, record: dict) -> None:
    from ..atomic import write_text_atomically

    write_text_atomically(out / ENSEMBLE_RECORD, json.dumps(record, indent=2) + "\n")


def run_ensemble(checked: CheckedEnsemble, out_arg, overwrite: bool, command: list[str], *,
                 executor=None, jobs: int = 1, progress: bool = False,
                 quiet: bool = False, resume: bool = False,
                 rerun_failed: bool = False) -> tuple[int, Path]:
    """Every member of ``checked`` on ``executor`` (an ``--executor`` spec;
    ``None``: a local pool of ``jobs``), then the ensemble's files.
    ``resume``: only the members of the ensemble in ``out_arg`` that have
    no answer yet (:func:`resumable`; ``rerun_failed``: those whose run
    failed by itself too).
    Returns ``(exit status, folder)``: 0 every member ended with an answer,
    1 some failed, 128 + N a signal N stopped it (what finished is kept).
    Raises :class:`InputError` before anything runs on a folder that
    cannot be claimed or a bad executor spec."""
    import multiprocessing
    from contextlib import ExitStack

    from tqdm import tqdm

    from .executor import open_executor, parse_executor, run_all
    from .output_folder import RUN_RECORD, OutputFolder, claim_out, run_files
    from .outputs import _now
    from .run_command import EXIT_OF_SIGNAL, SIGNAL_WORDS
    from .solver_log import SolverLog
    from .sweep_run import _idle_worker_ignores_signals, _run_item, _SweepSignals

    spec = parse_executor(executor, jobs)
    words = list(command)
    names = member_names(len(checked.members))
    fmt = checked.config.output.plot_format
    if rerun_failed and not resume:
        raise InputError("--rerun-failed goes with --resume: allowed only when an ensemble "
                         "is continued")
    if resume:
        if overwrite:
            raise InputError("--resume and --overwrite: allowed one of them (--resume keeps "
                             "the finished members, --overwrite runs the ensemble again whole)")
        if out_arg is None:
            raise InputError("--resume continues the ensemble in --out DIR: allowed with --out")
        resumable(Path(out_arg), checked, rerun_failed)     # refused before anything is held
    context = multiprocessing.get_context("spawn")
    stopped_event = context.Event() if spec.kind == "local" else None
    with ExitStack() as held:
        # a cluster that does not answer is refused before anything is written
        pool = held.enter_context(open_executor(spec, initializer=_idle_worker_ignores_signals,
                                                initargs=(stopped_event,) if stopped_event
                                                else ()))
        if resume:
            # the ensemble's own files are replaced one by one, atomically: its
            # record stays readable for a later --resume whatever stops this one
            folder = held.enter_context(OutputFolder(out_arg, overwrite=True, names=_files(),
                                                     record=ENSEMBLE_RECORD,
                                                     allowed_by="--resume").claim())
            out = Path(os.path.abspath(folder.path))
            record, todo = resumable(out, checked, rerun_failed)    # again, under the lock
        else:
            folder = held.enter_context(claim_out(out_arg, overwrite=overwrite,
                                                  default="ensemble", names=_files(),
                                                  record=ENSEMBLE_RECORD))
            out = Path(os.path.abspath(folder.path))
            todo = list(range(len(names)))
        subs = [held.enter_context(OutputFolder(
            out / names[i], overwrite=overwrite or resume, names=run_files(fmt),
            record=RUN_RECORD, allowed_by="--resume" if resume else "--overwrite").claim())
            for i in todo]
        for held_folder in ((*subs,) if resume else (folder, *subs)):
            held_folder.clear_known()   # every folder checked before a file goes
        if resume:
            # the members run with the ensemble's first command: their run.json
            # says which ensemble wrote them (what a later --resume checks)
            command = list(record["command"])
            for i in todo:
                record["members"][i].update(status="not run", reason="")
            record.pop("finished", None)
            record.setdefault("resumed", []).append({
                "command": list(words), "started": _now(), "executor": spec.describe(),
                "versions": _versions(spec.kind), "run_again": [names[i] for i in todo]})
            kept = len(names) - len(todo)
            if not quiet:
                print(f"resuming {folder.path}: {kept} member(s) kept, {len(todo)} to run")
        else:
            record = {"command": list(command), "files": list(ENSEMBLE_FILES),
                      "started": _now(), "executor": spec.describe(),
                      "versions": _versions(spec.kind), "design": checked.design.describe(),
                      "settings": _settings(checked),
                      "parameters": list(checked.design.names),
                      "members": [{"folder": name, "parameters": dict(zip(
                          checked.design.names, map(float, row))), "status": "not run",
                          "reason": ""} for name, row in zip(names, checked.points)]}
        _write_record(out, record)
        items = [(checked.members[i][0].replace(plots=False), out / names[i], command)
                 for i in todo]
        lost: dict = {}
        # the local pool's processes start with the first run, inside the log:
        # what they print outside a run goes to the ensemble's solver.log
        with SolverLog(out, petsc=[checked.config.numerics.petsc], say=False), \
                tqdm(total=len(items), desc="members", disable=not progress,
                     file=sys.stderr) as bar:

            def ended(done) -> None:
                bar.update(1)
                member = todo[done.index]
                if done.status == "failed":
                    lost[member] = done.reason
                if not (quiet or progress):
                    state = done.value.state if done.value is not None else done.status
                    print(f"{names[member]}: {state}"
                          + (f" ({done.reason})" if done.reason else ""))

            with _SweepSignals(pool, stopped_event) as signals:
                outcomes = (run_all(pool, _run_item, items, progress=ended, stop=signals.stop)
                            if items else [])
        # a signal now is noted, not obeyed: the members are over, and the
        # ensemble's own files are what keeps their results together
        with _SweepSignals(None) as ending:
            rows = write_ensemble_outputs(out, checked, names, lost)
            for member, row in zip(record["members"], rows):
                member["status"], member["reason"] = row["status"], row["reason"]
            attempts = list(record.get("attempts") or [0] * len(names))
            for i, o in zip(todo, outcomes):
                attempts[i] = o.attempts
            record.update(finished=_now(), attempts=attempts,
                          sensitivity=sensitivity(checked, rows))
            _write_record(out, record)
        signals.received = signals.received or ending.received
    states = [row["status"] for row in rows]
    counts = ", ".join(f"{states.count(s)} {s}" for s in dict.fromkeys(states))
    print(f"{len(rows)} members: {counts}")
    print(f"outputs in {folder.path}")
    if signals.received is not None or "interrupted" in states:
        signum = signals.received or next(
            (o.value.signum for o in outcomes if o.value is not None and o.value.signum), 2)
        print(f"granular-flow: interrupted ({SIGNAL_WORDS.get(signum, 'a signal')}); kept in "
              f"{folder.path}: the {states.count('finished')} finished member(s) of "
              f"{len(rows)} with their folders, and ensemble.csv with every member's status "
              f"({counts}); sensitivity.csv is over the members that ended with an answer",
              file=sys.stderr)
        return EXIT_OF_SIGNAL.get(signum, 130), folder.path
    if "failed" in states:
        print(f"granular-flow: {states.count('failed')} member(s) failed (ensemble.csv says "
              f"why)", file=sys.stderr)
        return 1, folder.path
    return 0, folder.path


def _settings(checked: CheckedEnsemble) -> dict:
    """What every member shares beside the varied values, as a resumed
    ensemble compares it: the first member's scene as it runs (every key of
    ``scene.toml``), as JSON reads it back."""
    config, params = checked.members[0]
    return json.loads(json.dumps(config.replace(plots=False).to_scene(params)))


def _flat(d, prefix: str = "") -> dict:
    out = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


#: How each entry of a design is set on the command line.
_DESIGN_FLAGS = {"method": "--design", "seed": "--seed", "samples": "--samples",
                 "levels": "--levels", "bounds": "--vary"}


def resumable(out: Path, checked: CheckedEnsemble, rerun_failed: bool = False):
    """``(record, to_run)`` of the ensemble in ``out`` that ``--resume``
    continues: its ``ensemble.json``, checked against ``checked`` (the same
    design, members and settings: the first difference is refused, naming
    it), and the indices of the members to run again (see the module's
    docstring).  Every member's ``run.json`` present must carry the
    ensemble's command (it wrote them).  Raises :class:`InputError`; reads
    only."""
    from .sweep_outputs import _read_json

    path = out / ENSEMBLE_RECORD
    refuse = (f"--resume: {path} is not an ensemble's record: allowed --out the folder "
              f"of an ensemble (its {ENSEMBLE_RECORD})")
    if not out.is_dir() or out.is_symlink():
        raise InputError(f"--resume: --out {out} is not a folder of an ensemble: allowed "
                         f"the folder of an ensemble (its {ENSEMBLE_RECORD})")
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        raise InputError(refuse) from None
    if not (isinstance(record, dict) and isinstance(record.get("command"), list)
            and isinstance(record.get("design"), dict)
            and isinstance(record.get("members"), list)
            and ENSEMBLE_RECORD in (record.get("files") or ())):
        raise InputError(refuse)

    def differs(what: str, there, now):
        return InputError(f"--resume: {what} differs from the ensemble's in {out} ({there!r} "
                          f"there, {now!r} now): allowed the same design and settings (a "
                          f"new ensemble: another --out)")

    design = json.loads(json.dumps(checked.design.describe()))
    for key in design:
        if record["design"].get(key) != design[key]:
            raise differs(_DESIGN_FLAGS.get(key, key), record["design"].get(key), design[key])
    names = member_names(len(checked.members))
    if len(record["members"]) != len(names):
        raise differs("the number of members", len(record["members"]), len(names))
    for i, (member, row) in enumerate(zip(record["members"], checked.points)):
        now = dict(zip(checked.design.names, map(float, row)))
        if not isinstance(member, dict) or member.get("folder") != names[i]:
            raise InputError(refuse)
        for name, value in now.items():
            if (member.get("parameters") or {}).get(name) != value:
                raise differs(f"member {i}'s {name}", (member.get("parameters") or {}).get(
                    name), value)
    if not isinstance(record.get("settings"), dict):
        raise InputError(f"--resume: {path} records no settings (an ensemble of an earlier "
                         f"version of granular-flow): allowed --overwrite, which runs it again "
                         f"whole")
    there, now = _flat(record["settings"]), _flat(_settings(checked))
    for key in [*now, *(k for k in there if k not in now)]:
        if there.get(key) != now.get(key):
            raise differs(f"the setting {key}", there.get(key), now.get(key))
    todo = []
    for i, name in enumerate(names):
        run = _read_json(out / name / "run.json")
        if run is not None and run.get("command") != record["command"]:
            raise InputError(f"--resume: {out / name / 'run.json'} was not written by the "
                             f"ensemble in {out} (its command differs): allowed a folder "
                             f"whose members the ensemble wrote")
        state = None if run is None else run.get("state")
        if state in ANSWERED or (state in ("failed", "crashed") and not rerun_failed):
            continue
        todo.append(i)
    return record, todo


def write_ensemble_outputs(out: Path, checked: CheckedEnsemble, names, lost: dict) -> list:
    """``ensemble.csv`` and ``sensitivity.csv``; the rows as dicts."""
    from .outputs import write_csv
    from .sweep_outputs import SUMMARY_COLUMNS, summary_row

    observed = list(SUMMARY_COLUMNS[3:])            # t_reached ... folder
    header = ["member", *checked.design.names, "status", "reason", *observed]
    table, rows = [header], []
    for i, (name, point) in enumerate(zip(names, checked.points)):
        _, status, reason, *values = summary_row(0.0, out / name, lost.get(i))
        cells = [str(i), *(repr(float(v)) for v in point), status, reason, *values]
        table.append(cells)
        rows.append(dict(zip(header, cells)))
    write_csv(out / "ensemble.csv", table)
    found = sensitivity(checked, rows)
    write_csv(out / "sensitivity.csv",
              [["response", "parameter", "pearson", "spearman", "regression_std", "r2",
                "members"]]
              + [[s["response"], s["parameter"], *(_cell(s[k]) for k in (
                  "pearson", "spearman", "regression_std", "r2")), str(s["members"])]
                 for s in found])
    return rows


def _cell(x) -> str:
    return "" if x is None or not np.isfinite(x) else f"{x:.6g}"


def sensitivity(checked: CheckedEnsemble, rows: list) -> list[dict]:
    """First-order sensitivity of each of :data:`RESPONSES` to each varied
    parameter, over the members with a finite value: Pearson's and
    Spearman's correlation, and the standardised regression coefficient
    (the change of the response in its standard deviations per standard
    deviation of the parameter, the others held, from one least-squares
    fit on every parameter) with the fit's R^2.  ``None`` where the members
    do not determine it (fewer than parameters + 2, or a constant column)."""
    from scipy import stats

    names = checked.design.names
    found = []
    for response in RESPONSES:
        # an interrupted or failed member's value is where it stopped, not its answer
        y = np.array([float(r[response]) if r[response] and r["status"] in ANSWERED
                      else np.nan for r in rows])
        keep = np.isfinite(y)
        x = checked.points[keep]
        yk = y[keep]
        n = int(keep.sum())
        std_x, std_y = (x.std(axis=0) if n else np.zeros(len(names))), (yk.std() if n else 0.0)
        coef, r2 = [None] * len(names), None
        if n >= len(names) + 2 and std_y > 0 and np.all(std_x > 0):
            z = (x - x.mean(axis=0)) / std_x
            design = np.column_stack([np.ones(n), z])
            beta, *_ = np.linalg.lstsq(design, (yk - yk.mean()) / std_y, rcond=None)
            coef = [float(b) for b in beta[1:]]
            fitted = design @ beta
            r2 = float(1 - np.sum(((yk - yk.mean()) / std_y - fitted) ** 2) / n)
        for j, name in enumerate(names):
            usable = n >= 3 and std_y > 0 and std_x[j] > 0
            found.append({"response": response, "parameter": name, "members": n,
                          "pearson": float(stats.pearsonr(x[:, j], yk)[0]) if usable else None,
                          "spearman": float(stats.spearmanr(x[:, j], yk)[0]) if usable
                          else None,
                          "regression_std": coef[j], "r2": r2})
    return found


def ensemble(vary, scene=None, *, design: str = "lhs", samples: int = 16, levels: int = 3,
             seed: int = 0, out=None, overwrite: bool = False, executor: str | None = None,
             jobs: int = 1, progress: bool = False, resume: bool = False,
             rerun_failed: bool = False, **settings) -> dict:
    """An ensemble from Python, as ``granular-flow ensemble`` runs it.

    ``vary``: ``{name: (low, high)}`` (or ``"NAME=LOW:HIGH"`` texts) with
    names among mu_w, mu_s, mu_2, I0 (dimensionless) and angle (degrees);
    ``design`` ``"lhs"`` (a Latin hypercube of ``samples`` members,
    ``seed``), ``"random"`` (uniform, ``samples``, ``seed``) or ``"grid"``
    (``levels`` values per parameter); ``scene`` and ``settings``: the runs'
    other settings, as for :func:`problems.granular.run` (e.g. ``angle=28``,
    ``t_end=50``, ``grid=(4, 20)``); ``out``: the new folder (default
    ``ensemble``, ``ensemble-2``, ...); ``executor``: an ``--executor`` spec
    (default a local pool of ``jobs``); ``resume``: continue the ensemble
    in ``out`` (the same design and settings), running again only its
    members without an answer (and, with ``rerun_failed``, those whose run
    failed by itself), as ``--resume`` does.

    Returns a dict: ``status`` (the command's exit status), ``out`` (the
    folder), ``members`` (the rows of ``ensemble.csv`` as dicts of text)
    and ``sensitivity``.  Raises :class:`InputError` naming the keyword
    and the allowed range on bad input; nothing is written then."""
    from .api import configure
    from .output_folder import resolve_text

    if out is not None:
        out = resolve_text(out, "out")
    d = make_design(vary, design, samples, levels, seed,
                    flags={k: k for k in ("vary", "design", "samples", "levels", "seed")})
    clash = [n for n in d.names if n in settings]
    if clash:
        raise InputError(f"{clash[0]} is varied (vary) and set ({clash[0]}=...): allowed one")
    checked = check_ensemble(configure(scene, **settings), d, flag="vary")
    from .executor import parse_executor

    parse_executor(executor, jobs, flag="executor")
    words = ["problems.granular.ensemble", repr(vary)] + [f"{k}={v!r}" for k, v in (
        ("design", design), ("samples", samples), ("levels", levels), ("seed", seed),
        *settings.items())]
    status, folder = run_ensemble(checked, out, overwrite, words, executor=executor,
                                  jobs=jobs, progress=progress, quiet=True, resume=resume,
                                  rerun_failed=rerun_failed)
    record = json.loads((folder / ENSEMBLE_RECORD).read_text())
    import csv

    with open(folder / "ensemble.csv", newline="") as f:
        members = list(csv.DictReader(f))
    return {"status": status, "out": folder, "members": members,
            "sensitivity": record.get("sensitivity", [])}
