"""Every command shown in README.md and docs/cli.md, run as a reader would.

The documents are the source of truth: :func:`shown_commands` extracts every
command line of their shell code blocks (fenced or indented) and every inline
code span that shows a command (``granular-flow ...``, ``mpiexec ...
granular-flow ...``, ``python examples/...``, a run's flags ``--angle 28
...``, a subcommand with its flags ``sweep --angles ...``).  Each is run in a
fresh folder, as written, or scaled to seconds by its entry in :data:`RULES`
(a shorter ``--t-end``, ``--no-plots``, a shorter ladder for a study; never a
grid the command does not give), and its outputs are checked against what the
documents say of them.  A command without an entry is run as written with the
generic scaling of :func:`generic` (``--t-end 20 --no-plots`` for a run or a
sweep without a ``--t-end``, ``--quick`` where the command has it) and must
exit 0.  Synopsis lines (with placeholders: ``--angle DEG [--rtol R]``) are
not run; every flag they show must be one the subcommand accepts.  Lines that
set up an environment (``pip install``, ``scripts/test``) and names of
commands in prose are in :data:`NOT_RUN`, with why.

Commands with ``--backend petsc`` need petsc4py, those under ``mpiexec`` also
mpi4py and an ``mpiexec``: without them they fail, saying why (as the PETSc
tests do: the suite's set-up installs them).
``scripts/granular-flow`` is the set-up of ``.venv`` followed by
``.venv/bin/granular-flow`` with the same arguments (checked below); the tests
run that program directly.  The slow ones are marked ``slow``."""
from __future__ import annotations

import csv
import importlib.util
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import problems
from problems.granular.studies import converged as pde

ROOT = Path(__file__).resolve().parents[1]
DOCS = ("README.md", "docs/cli.md")
SUBCOMMANDS = ("run", "sweep", "ensemble", "scenes", "reference", "study", "budget", "reproduce",
               "stress", "fit")
#: Languages of fenced blocks that hold shell commands (the Python and TOML
#: blocks are not commands).
SHELL_FENCES = ("", "sh", "bash", "console", "shell")
#: The programs a code block line may start with to be a command; other lines
#: of a block (what a command prints) are not commands.
PROGRAMS = ("granular-flow", "scripts/granular-flow", "mpiexec", "python", "python3", "pip",
            "source", "scripts/test", "scripts/setup-venv", "scripts/install-petsc")
#: An inline code span that shows a command.
INLINE_COMMAND = re.compile(
    r"^(?:(?:scripts/)?granular-flow(?: |$)|mpiexec .*\bgranular-flow\b|python3? examples/"
    r"|--angle \d|(?:" + "|".join(SUBCOMMANDS) + r") [-\[])")
#: A placeholder word of a synopsis (DEG, NAME, DIR/...).
PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*(?:[/:].*)?$")
#: The paper's seven angles (docs/model.md).
PAPER_ANGLES = [26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15]


# ------------------------------------------------------------------ extraction
@dataclass(frozen=True)
class Shown:
    """A command as a document shows it (whitespace normalised, the trailing
    ``# comment`` removed)."""

    doc: str
    line: int
    text: str
    inline: bool

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def _strip_comment(line: str) -> str:
    """The line without its ``# comment`` (a ``#`` after a space, outside
    quotes), whitespace normalised, quotes kept as shown."""
    quote = None
    for i, c in enumerate(line):
        if quote:
            quote = None if c == quote else quote
        elif c in "'\"":
            quote = c
        elif c == "#" and (i == 0 or line[i - 1].isspace()):
            line = line[:i]
            break
    return " ".join(line.split())


def is_command(text: str) -> bool:
    """A code block line that runs a program (not a line of its output):
    ``granular-flow`` followed by a subcommand or a flag, or another program
    of :data:`PROGRAMS`."""
    words = text.split()
    if not words or words[0] not in PROGRAMS:
        return False
    if words[0] in ("granular-flow", "scripts/granular-flow"):
        return len(words) > 1 and (words[1] in SUBCOMMANDS or words[1].startswith("-"))
    return True


def _blocks(lines: list[str]):
    """``(line number, command)`` of every shell code block line (a line
    indented further that starts with ``[``, or the line after one ending in
    a backslash, continues the command above), and the line numbers that
    are inside a code block of any kind."""
    found, inside = [], set()
    fence, indented = None, False
    for i, raw in enumerate(lines, 1):
        stripped = raw.strip()
        if fence is not None:
            inside.add(i)
            if stripped.startswith("```"):
                fence = None
            elif fence in SHELL_FENCES and stripped:
                found.append([i, stripped, len(raw) - len(raw.lstrip())])
            continue
        if stripped.startswith("```"):
            fence, indented = stripped[3:].strip().lower(), False
            inside.add(i)
            continue
        previous_blank = i == 1 or not lines[i - 2].strip()
        if raw.startswith("    ") and stripped and (indented or previous_blank):
            indented = True
            inside.add(i)
            found.append([i, stripped, len(raw) - len(raw.lstrip())])
        elif stripped:
            indented = False
    commands = []
    for i, text, indent in found:
        if commands and (commands[-1][1].endswith("\\")
                         or (text.startswith("[") and indent > commands[-1][2])):
            commands[-1][1] = commands[-1][1].rstrip("\\").rstrip() + " " + text
        else:
            commands.append([i, text.removeprefix("$ "), indent])
    return [(i, t) for i, t, _ in commands], inside


def shown_commands() -> list[Shown]:
    """Every command line of README.md and docs/cli.md, in document order."""
    out = []
    for doc in DOCS:
        lines = (ROOT / doc).read_text(encoding="utf-8").splitlines()
        commands, inside = _blocks(lines)
        out += [Shown(doc, i, _strip_comment(t), inline=False) for i, t in commands
                if is_command(_strip_comment(t))]
        prose = "\n".join("" if i in inside else l for i, l in enumerate(lines, 1))
        for m in re.finditer(r"(?<!`)`([^`]+)`(?!`)", prose):
            text = " ".join(m.group(1).split())
            if "\n\n" not in m.group(1) and INLINE_COMMAND.match(text):
                out.append(Shown(doc, prose.count("\n", 0, m.start()) + 1, text, inline=True))
    return out


def is_synopsis(text: str) -> bool:
    """A line with placeholders: the form of a command, not one to run."""
    return ("[" in text or "..." in text
            or any(PLACEHOLDER.match(w) for w in text.split()))


# ---------------------------------------------------------------- running
@dataclass
class Done:
    """A finished command: its status, output and folder."""

    command: str
    returncode: int
    stdout: str
    stderr: str
    folder: Path

    def __str__(self) -> str:
        return (f"$ {self.command}\nexit {self.returncode}\n--- stdout\n{self.stdout[-4000:]}"
                f"\n--- stderr\n{self.stderr[-4000:]}")


def _have(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def _program() -> list[str]:
    """``granular-flow`` of this environment."""
    beside = Path(sys.executable).with_name("granular-flow")
    if beside.exists():
        return [str(beside)]
    return [sys.executable, "-c", "import sys; from problems.granular.entry import entry; "
                                  "sys.argv[0] = 'granular-flow'; entry()"]


def needs(text: str) -> str | None:
    """Why the command cannot run here, or None."""
    words = shlex.split(text)
    if "petsc" in words and not _have("petsc4py"):
        return "petsc4py is not installed (the petsc extra)"
    if words[0] == "mpiexec":
        if not (_have("petsc4py") and _have("mpi4py")):
            return "petsc4py and mpi4py are not installed (the petsc extra)"
        if shutil.which("mpiexec") is None:
            return "no mpiexec on the PATH"
    return None


def argv(text: str) -> list[str]:
    """The words to execute for a command text: ``granular-flow`` (or
    ``scripts/granular-flow``) is this environment's program, a run's flags
    alone are ``granular-flow run FLAGS``, a subcommand alone is
    ``granular-flow SUBCOMMAND ...``, ``python`` is this interpreter."""
    words = shlex.split(text)
    if words[0] in ("granular-flow", "scripts/granular-flow"):
        return _program() + words[1:]
    if words[0] == "mpiexec":
        at = words.index("granular-flow")
        return [shutil.which("mpiexec") or "mpiexec", *words[1:at], *_program(), *words[at + 1:]]
    if words[0] in ("python", "python3"):
        return [sys.executable, *words[1:]]
    if words[0].startswith("--"):
        return _program() + ["run", *words]
    if words[0] in SUBCOMMANDS:
        return _program() + words
    raise AssertionError(f"no way to run {text!r}")


def execute(text: str, folder: Path, timeout: float = 1200) -> Done:
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]),
           "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    done = subprocess.run(argv(text), cwd=folder, env=env, capture_output=True, text=True,
                          timeout=timeout)
    return Done(text, done.returncode, done.stdout, done.stderr, folder)


# ------------------------------------------------------------------ checks
def run_json(folder: Path) -> dict:
    return json.loads((folder / "run.json").read_text())


def series(folder: Path) -> dict[str, np.ndarray]:
    with open(folder / "timeseries.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def pde_error(ts: dict, angle: float, key: str) -> float:
    """The largest relative error of ``key`` against the converged solution of
    the PDE at the output times from t = 1 that its table holds."""
    times = [t for t in ts["t"] if t >= pde.ERROR_FROM and np.isclose(pde.TIMES, t).any()]
    exact = pde.from_table(angle, times)
    assert exact is not None and len(times) >= 3, times
    values = np.array([ts[key][np.flatnonzero(np.isclose(ts["t"], t))[0]] for t in times])
    return float(np.max(np.abs(values - exact[key]) / np.abs(exact[key])))


def finished(folder: Path) -> dict:
    info = run_json(folder)
    assert info["state"] == "finished" and info["success"] is True, info["message"]
    return info


def the_default_run(done: Done) -> None:
    """The main job: within 0.03 % in Vs and 0.29 % in Q of the converged
    solution from t = 1 to 200 (README)."""
    folder = done.folder / "theta_28"
    info = finished(folder)
    assert info["final"]["t"] == 200.0
    ts = series(folder)
    assert pde_error(ts, 28.0, "Vs") < 3e-4 and pde_error(ts, 28.0, "Q") < 2.9e-3
    assert "theta = 28 deg" in done.stdout and "outputs in theta_28" in done.stdout


def the_default_run_with_plots(done: Done) -> None:
    the_default_run(done)
    png = (done.folder / "theta_28" / "summary.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert not (done.folder / "theta_28" / "Vs.png").exists()      # --plots all draws it


def target_error(done: Done) -> None:
    """``--target-error 1e-3`` meets 1e-3 at 28 deg (README), and the error
    estimate is written."""
    folder = done.folder / "theta_28"
    finished(folder)
    assert "target error 0.001" in done.stdout
    ts = series(folder)
    assert pde_error(ts, 28.0, "Vs") < 1e-3 and pde_error(ts, 28.0, "Q") < 1e-3
    import xarray as xr
    with xr.open_dataset(folder / "run.nc", mask_and_scale=False) as ds:
        for key in ("Vs_error", "Q_error"):
            estimate = ds[key].values
            assert np.all(np.isfinite(estimate[-1:])) and estimate[-1] > 0, key
    assert re.search(r"estimated error from t = 1: Vs \S+", done.stdout)


def paper_sweep(done: Done) -> None:
    """The paper's seven angles, each finished, Vs and Q growing with the angle."""
    with open(done.folder / "sweep" / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [float(r["angle_deg"]) for r in rows] == PAPER_ANGLES
    assert all(r["state"] == "finished" for r in rows)
    vs, q = (np.array([float(r[k]) for r in rows]) for k in ("Vs", "Q"))
    assert np.all(vs > 0) and np.all(np.diff(vs) > 0) and np.all(np.diff(q) > 0)
    t_end = float(rows[0]["t_reached"])
    for angle, row in zip(PAPER_ANGLES, rows):
        exact = pde.from_table(angle, [t_end])
        if exact is not None:                   # the default grid, within 0.1 % at every angle
            assert abs(float(row["Vs"]) - exact["Vs"][0]) < 1e-3 * exact["Vs"][0], angle
    assert (done.folder / "sweep" / "sweep.nc").stat().st_size > 0


def scene_list(done: Done) -> None:
    names = re.findall(r"^(paper-\S+)\s+(\S+)", done.stdout, flags=re.M)
    assert [float(a) for _, a in names] == PAPER_ANGLES
    assert all(n == f"paper-{a}" for n, a in names)


def scene_printed(done: Done) -> None:
    scene = tomllib.loads(done.stdout)
    assert scene["name"] == "paper-28" and scene["inclination"]["angle"] == 28.0


def paper_28(done: Done) -> None:
    """To the steady state: stopped there, with Vs and Q of the paper's 28 deg."""
    info = finished(done.folder / "paper-28")
    assert "steady state" in info["verdict"]
    assert 200 < info["t_steady"] < 2000 and info["t_reached"] == pytest.approx(info["t_steady"])
    assert 2.5 < info["final"]["Vs"] < 2.6 and 10.7 < info["final"]["Q"] < 11.0


def fields_at_200(done: Done) -> None:
    import xarray as xr
    info = finished(done.folder / "a")
    with xr.open_dataset(done.folder / "a" / "run.nc", mask_and_scale=False) as ds:   # sqrt(d/g)
        assert ds["field_time"].values.tolist() == [200.0]
        v = ds["V"].values
    assert v.shape[0] == 1 and np.all(np.isfinite(v)) and v.max() > 0
    assert info["final"]["Vs"] > 0


def from_a_at_200(done: Done) -> None:
    """From a's state at t = 200, at 29 deg: its series starts at 200 from
    a's flow and grows (the steeper angle)."""
    info = finished(done.folder / "b")
    a, b = series(done.folder / "a"), series(done.folder / "b")
    assert b["t"][0] == 200.0 and info["t_reached"] > 200
    assert b["Vs"][0] == pytest.approx(a["Vs"][-1], rel=1e-2)
    assert b["Q"][0] == pytest.approx(a["Q"][-1], rel=1e-2)
    assert b["Vs"][-1] > 1.05 * b["Vs"][0]


def study_report(done: Done) -> None:
    """The grids crossed with the methods; the space error falls with the grid."""
    folder = done.folder / "study_theta_28"
    report = json.loads((folder / "work_precision.json").read_text())
    grids = {g["spec"]: g for g in report["grids"]}
    assert list(grids) == ["x0.5", "x1", "x2"]
    assert grids["x2"]["error_space"]["Q"] < grids["x1"]["error_space"]["Q"] \
        < grids["x0.5"]["error_space"]["Q"]
    assert grids["x1"]["cells"] == [19, 160]                 # the default grid at 28 deg
    methods = {(r["grid"], r["method"]) for r in report["rows"]}
    assert methods == {(g, m) for g in grids for m in ("ida", "cvode", "bdf2")}
    ida = [r for r in report["rows"] if r["method"] == "ida"]
    assert all(0 < r["error_total"]["Q"] < 0.1 for r in ida)
    assert (folder / "work_precision.png").stat().st_size > 10_000


def two_ranks(done: Done) -> None:
    info = finished(done.folder / "theta_28")
    assert info["mpi_ranks"] == 2 and info["backend"] == "petsc"
    ts = series(done.folder / "theta_28")
    assert pde_error(ts, 28.0, "Vs") < 1e-3


def version(done: Done) -> None:
    assert done.stdout.strip() == f"granular-flow {problems.__version__}"


def angle_step(done: Done) -> None:
    """``--angle 28 --angle-step 100:20`` stops at t = 120.5, 20.5 after the step
    (outputs 0.1 apart after the step resolve it)."""
    info = finished(done.folder / "theta_28")
    stop = re.search(r"the flow stopped at t = (\S+) \((\S+) after the step to 20 deg at "
                     r"t = 100\b", info["verdict"])
    assert stop, info["verdict"]
    assert float(stop.group(1)) == pytest.approx(120.5, abs=0.15)
    assert float(stop.group(2)) == pytest.approx(20.5, abs=0.15)
    assert info["angle_schedule"]


def angle_ramp(done: Done) -> None:
    """``--angle 28 --angle-ramp 10:20`` crosses the threshold at t = 8.875
    (where tan theta(t) = mu_s) and stops at t = 12.88."""
    info = finished(done.folder / "theta_28")
    found = re.search(r"the flow stopped at t = (\S+) \(\S+ after theta\(t\) fell to the "
                      r"threshold at t = (\S+);", info["verdict"])
    assert found, info["verdict"]
    # theta(t) = 28 - 8 t / 10 deg reaches arctan mu_s = 20.9 deg at t = 8.875
    assert float(found.group(2)) == pytest.approx((28 - 20.9) / 0.8, abs=1e-3)
    assert float(found.group(1)) == pytest.approx(12.88, abs=0.15)


def steady_26(done: Done) -> None:
    """``--angle 26.1 --stop-steady --t-end 1000`` stops at t = 160.3."""
    info = finished(done.folder / "theta_26.1")
    assert info["t_steady"] == pytest.approx(160.3, abs=0.05)
    assert "steady state" in info["verdict"] and info["final"]["Vs"] > 0


def refused_size(done: Done) -> None:
    """Refused before anything runs: exit 2, the size and its cause, nothing written."""
    assert "unknowns" in done.stderr and "automatic depth" in done.stderr
    assert "Traceback" not in done.stderr
    assert list(done.folder.iterdir()) == []


def two_folders(done: Done) -> None:
    """Angles kept apart in the folder names: ``theta_28`` and ``theta_28.0000001``."""
    folder = done.folder / "sweep"
    assert {p.name for p in folder.iterdir() if p.is_dir()} == {"theta_28", "theta_28.0000001"}
    for name in ("theta_28", "theta_28.0000001"):
        finished(folder / name)
    a, b = (run_json(folder / n)["final"]["Vs"] for n in ("theta_28", "theta_28.0000001"))
    assert a > 0 and b == pytest.approx(a, rel=1e-5)


def rerun_identical(done: Done) -> None:
    """``granular-flow run DIR/scene.toml`` reruns exactly the same run."""
    first, again = series(done.folder / "DIR"), series(done.folder / "again")
    assert np.array_equal(first["t"], again["t"]) and np.array_equal(first["Vs"], again["Vs"])
    assert first["Vs"][-1] > 0


def estimated(done: Done) -> None:
    """A study command first says how long it will take (docs/cli.md)."""
    found = re.search(r"estimated duration (\S+) (s|min)\b", done.stderr)
    assert found and float(found.group(1)) > 0, done.stderr[:2000]


def small_study(done: Done) -> None:
    estimated(done)
    folder = done.folder / "study_theta_28"
    report = json.loads((folder / "work_precision.json").read_text())
    assert [g["spec"] for g in report["grids"]] == ["x1", "x2"]
    assert len(report["rows"]) == 12                  # 2 grids x (2 methods x 2 rtol + 2 dt)
    ok = [r["error_total"]["Vs"] for r in report["rows"] if r["method"] == "ida"]
    assert all(0 < e < 1 for e in ok)


def shown_ensemble_table(doc: str = "docs/cli.md") -> list[list[str]]:
    """The rows of the ensemble example's table in ``doc`` (member, mu_w,
    I0, status, Vs, Q)."""
    rows = []
    for line in (ROOT / doc).read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and cells[0].isdigit() and cells[3] == "finished":
            rows.append(cells)
    return rows


def ensemble_as_shown(done: Done, folder: str = "e") -> None:
    """The ensemble example of docs/cli.md: its table, to the digits shown,
    and the signs of the sensitivities that the text reads off it."""
    with open(done.folder / folder / "ensemble.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    shown = shown_ensemble_table()
    assert len(shown) == len(rows) == 4
    for cells, row in zip(shown, rows):
        assert cells[0] == row["member"] and cells[3] == row["status"]
        for text, key in zip(cells[1:3] + cells[4:6], ("mu_w", "I0", "Vs", "Q")):
            digits = len(text.replace(".", "").lstrip("0"))
            assert float(row[key]) == pytest.approx(float(text), rel=10 ** (1 - digits)), key
    with open(done.folder / folder / "sensitivity.csv", newline="") as f:
        found = {(r["response"], r["parameter"]): r for r in csv.DictReader(f)}
    assert round(float(found["Vs", "mu_w"]["pearson"]), 2) == -0.98
    assert round(float(found["Q", "mu_w"]["pearson"]), 2) == -1.00
    assert float(found["Vs", "mu_w"]["spearman"]) == float(found["Q", "mu_w"]["spearman"]) == -1
    record = json.loads((done.folder / folder / "ensemble.json").read_text())
    assert record["design"]["method"] == "lhs" and record["design"]["seed"] == 0
    assert [m["status"] for m in record["members"]] == ["finished"] * 4


ENSEMBLE_EXAMPLE = ("granular-flow ensemble --vary mu_w=0.2:0.3 --vary I0=0.25:0.3 --samples 4 "
                    "--angle 28 --grid 4x20 --t-end 10 --jobs 2 --out e")


def ensemble_resumed(done: Done) -> None:
    """``--resume`` after the example: every member kept, the table as shown;
    then, with member 3 marked interrupted, the same command runs it alone
    again and the table is still the one shown."""
    assert "resuming e: 4 member(s) kept, 0 to run" in done.stdout, str(done)
    ensemble_as_shown(done)
    path = done.folder / "e" / "member_0003" / "run.json"
    record = json.loads(path.read_text())
    path.write_text(json.dumps({**record, "state": "interrupted"}))
    again = execute(done.command, done.folder)
    assert again.returncode == 0, str(again)
    assert "resuming e: 3 member(s) kept, 1 to run" in again.stdout, str(again)
    ensemble_as_shown(again)


def manual_built(done: Done) -> None:
    """The reference manual's pages, written where the command says."""
    out = done.folder / "build" / "manual"
    for page in ("index", "contract", "tutorial", "solve_ivp", "granular"):
        assert (out / f"{page}.html").stat().st_size > 2000, page


# ------------------------------------------------------------------ rules
@dataclass(frozen=True)
class Rule:
    """How one shown command is run and checked.  ``run``: the command as
    run, when it is not run as shown (the scaling); ``before``: commands run
    first in the same folder; ``status``: the documented exit status;
    ``tree``: paths of the repository that the command reads from the
    repository root, linked into the fresh folder first."""

    check: Callable[[Done], None]
    run: str | None = None
    before: tuple[str, ...] = ()
    status: int = 0
    slow: bool = False
    tree: tuple[str, ...] = ()


DEFAULT_28 = "granular-flow run --angle 28"
FIELDS_A = "granular-flow run --angle 28 --fields 200 --out a"
#: Shown command -> how it is run and checked.
RULES: dict[str, Rule] = {
    "scripts/granular-flow run --angle 28": Rule(the_default_run_with_plots),
    DEFAULT_28: Rule(the_default_run, run=DEFAULT_28 + " --no-plots"),
    "granular-flow run --angle 28 --target-error 1e-3 --error-estimate": Rule(
        target_error, run="granular-flow run --angle 28 --target-error 1e-3 --error-estimate "
                          "--no-plots", slow=True),
    "granular-flow sweep --jobs 2": Rule(paper_sweep, run="granular-flow sweep --jobs 2 "
                                                          "--t-end 20 --no-plots", slow=True),
    "granular-flow scenes": Rule(scene_list),
    "granular-flow run paper-28": Rule(paper_28, run="granular-flow run paper-28 --no-plots"),
    FIELDS_A: Rule(fields_at_200, run=FIELDS_A + " --no-plots"),
    "granular-flow run --angle 29 --depth 35 --initial a --t-end 400 --out b": Rule(
        from_a_at_200, run="granular-flow run --angle 29 --depth 35 --initial a --t-end 400 "
                           "--out b --no-plots", before=(FIELDS_A + " --no-plots",)),
    # the tolerance and step ladders cut to one rung each, to t = 5; the grids as shown
    "granular-flow study --angle 28 --grids x0.5 x1 x2 --methods ida cvode --fixed bdf2": Rule(
        study_report, run="granular-flow study --angle 28 --grids x0.5 x1 x2 --methods ida "
                          "cvode --fixed bdf2 --t-end 5 --tolerances 1e-6 --dts 0.1 "
                          "--repeats 1 --cache cache", slow=True),
    "mpiexec -n 2 granular-flow run --angle 28 --backend petsc": Rule(
        two_ranks, run="mpiexec -n 2 granular-flow run --angle 28 --backend petsc --no-plots",
        slow=True),
    "granular-flow --version": Rule(version),
    # the shared reference cache replaced by one in the fresh folder
    "granular-flow study --angle 28 --grid 4x20 --t-end 10 --grids x1 x2 --methods ida cvode "
    "--tolerances 1e-4 1e-6 --fixed bdf2 --dts 0.2 0.1 --repeats 1": Rule(
        small_study, run="granular-flow study --angle 28 --grid 4x20 --t-end 10 --grids x1 x2 "
                         "--methods ida cvode --tolerances 1e-4 1e-6 --fixed bdf2 --dts 0.2 0.1 "
                         "--repeats 1 --cache cache"),
    "stress --quick": Rule(estimated, slow=True),
    "reproduce --quick": Rule(estimated),
    # as shown, to t = 200: the stop time is read off the output times, which --t-end sets
    "--angle 28 --angle-step 100:20": Rule(angle_step, run="--angle 28 --angle-step 100:20 "
                                                           "--no-plots", slow=True),
    # as shown, to t = 200: the stop time is read off the output times, which --t-end sets
    "--angle 28 --angle-ramp 10:20": Rule(angle_ramp, run="--angle 28 --angle-ramp 10:20 "
                                                          "--no-plots", slow=True),
    "--angle 26.1 --stop-steady --t-end 1000": Rule(
        steady_26, run="--angle 26.1 --stop-steady --t-end 1000 --no-plots"),
    "--angle 89.9999": Rule(refused_size, status=2),
    "sweep --angles 28 28.0000001": Rule(two_folders, run="sweep --angles 28 28.0000001 "
                                                          "--t-end 20 --no-plots"),
    "granular-flow scenes NAME": Rule(scene_printed, run="granular-flow scenes paper-28"),
    "granular-flow run DIR/scene.toml": Rule(
        rerun_identical, run="granular-flow run DIR/scene.toml --out again --no-plots",
        before=("granular-flow run --angle 28 --t-end 20 --no-plots --out DIR",)),
    # run from the repository root, as the README says: its docs/ linked into the folder
    "python -m sphinx -W -b html docs/manual build/manual": Rule(manual_built, tree=("docs",)),
    ENSEMBLE_EXAMPLE: Rule(ensemble_as_shown),
    ENSEMBLE_EXAMPLE + " --resume": Rule(ensemble_resumed, before=(ENSEMBLE_EXAMPLE,)),
}
#: Shown lines that are not commands of the product to run here, with why.
NOT_RUN = {
    "scripts/test": "the whole test suite, of which this is a part",
    "pip install -e .": "sets up an environment",
    "pip install -e '.[test]'": "sets up an environment",
    "pip install -e '.[petsc]'": "sets up an environment (builds PETSc)",
    "source .venv/bin/activate": "puts .venv/bin on the PATH, which the tests do for every command",
    "granular-flow": "the program's name",
    "scripts/granular-flow": "the program's name",
    "granular-flow study": "names the command in prose; its run is the study line of the quick start",
    "granular-flow ...": "the form every command is written in",
    "scripts/granular-flow ...": "the form every command is written in",
    "sweep --out": "names a flag",
    "run --backend petsc": "names the distributed run; its command is the mpiexec line",
    "granular-flow ensemble": "names the command in prose; its run is the example below it",
}


def generic(text: str) -> str:
    """A command without a rule, scaled to seconds: a run or a sweep without
    ``--t-end`` ends at 20 and draws no plots; ``reproduce`` and ``stress``
    take ``--quick``."""
    words = shlex.split(text)
    sub = next((w for w in words if w in SUBCOMMANDS), "run" if words[0].startswith("--") else None)
    extra = []
    if sub in ("run", "sweep"):
        if "--t-end" not in words and not any(w.endswith(".toml") for w in words):
            extra.append("--t-end 20")
        if "--no-plots" not in words and "--plot-format" not in words:
            extra.append("--no-plots")
    if sub in ("reproduce", "stress") and "--quick" not in words:
        extra.append("--quick")
    return " ".join([text, *extra])


SHOWN = shown_commands()
#: Each command once (the first place that shows it), in document order.
RUNNABLE = list({s.text: s for s in reversed(SHOWN) if s.text not in NOT_RUN
                 and (s.text in RULES or not is_synopsis(s.text))}.values())[::-1]
SYNOPSES = [s for s in SHOWN if s.text not in NOT_RUN and s.text not in RULES and is_synopsis(s.text)]


def _param(shown: Shown):
    rule = RULES.get(shown.text)
    marks = [pytest.mark.slow] if rule is not None and rule.slow else []
    return pytest.param(shown, id=f"{shown.where} {shown.text}", marks=marks)


# ------------------------------------------------------------------ tests
def test_the_documents_show_the_quick_start():
    """The extraction finds the commands a reader sees (a guard against an
    extraction that finds nothing)."""
    texts = [s.text for s in SHOWN]
    for text in ("scripts/granular-flow run --angle 28", DEFAULT_28, "granular-flow scenes",
                 "granular-flow run paper-28", FIELDS_A, "--angle 28 --angle-step 100:20",
                 "granular-flow --version", "scripts/test", "source .venv/bin/activate"):
        assert text in texts, text
    assert sum(s.text.startswith("granular-flow run [SCENE] --angle DEG") for s in SYNOPSES) == 1
    assert len(RUNNABLE) >= 15 and len(SYNOPSES) >= 10


def test_every_rule_and_exception_is_shown():
    """No rule or exception for a command the documents no longer show."""
    texts = {s.text for s in SHOWN}
    assert sorted(set(RULES) - texts) == [] and sorted(set(NOT_RUN) - texts) == []


def test_every_scaling_keeps_what_the_command_shows():
    """A rule runs the command as shown with arguments added (placeholders
    filled), and never a grid the command does not give."""
    for text, rule in RULES.items():
        if rule.run is None:
            continue
        shown, run = shlex.split(text), shlex.split(rule.run)
        if not is_synopsis(text):
            assert run[:len(shown)] == shown, (text, rule.run)
        else:
            assert len(run) >= len(shown) and all(
                PLACEHOLDER.match(a) or a == b for a, b in zip(shown, run)), (text, rule.run)
        added = run[len(shown):]
        for flag in ("--grid", "--refine", "--spacing"):
            assert flag not in added, (text, rule.run)


def test_scripts_granular_flow_is_the_set_up_and_the_program():
    """``scripts/granular-flow ARGS``: the set-up of .venv, then its program
    with the same arguments (the tests run that program)."""
    lines = [l for l in (ROOT / "scripts" / "granular-flow").read_text().splitlines()
             if l.strip() and not l.startswith("#")]
    assert lines[-2:] == ['"$root/scripts/setup-venv"', 'exec "$root/.venv/bin/granular-flow" "$@"']


@pytest.mark.parametrize("shown", [_param(s) for s in RUNNABLE])
def test_shown_command(shown: Shown, tmp_path):
    rule = RULES.get(shown.text)
    text = rule.run if rule is not None and rule.run else (
        shown.text if rule is not None else generic(shown.text))
    why = needs(text)
    if why:
        # the suite's set-up installs PETSc, mpi4py and MPICH: one missing is a
        # failure of the set-up, never a command left untried
        pytest.fail(f"{text} cannot run: {why}")
    for path in (rule.tree if rule else ()):
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).symlink_to(ROOT / path)
    for earlier in (rule.before if rule else ()):
        done = execute(earlier, tmp_path)
        assert done.returncode == 0, str(done)
    done = execute(text, tmp_path)
    status = rule.status if rule else 0
    assert done.returncode == status, str(done)
    assert "Traceback" not in done.stderr, str(done)
    if rule is not None:
        rule.check(done)
    elif shlex.split(text)[0] != "python":
        for info in tmp_path.rglob("run.json"):   # every run a command made has finished
            assert json.loads(info.read_text())["state"] in ("finished", "not integrated"), info


def _flags(text: str) -> set[str]:
    """The flags a synopsis shows, ``--[no-]walls`` as both."""
    flags = set()
    for m in re.finditer(r"--(\[no-\])?([a-zA-Z][\w-]*)", text):
        flags.add("--" + m.group(2))
        if m.group(1):
            flags.add("--no-" + m.group(2))
    return flags


@pytest.fixture(scope="module")
def helps(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("help")
    out = {}
    for sub in SUBCOMMANDS:
        done = execute(f"granular-flow {sub} --help", folder)
        assert done.returncode == 0, str(done)
        out[sub] = done.stdout
    return out


@pytest.mark.parametrize("shown", [pytest.param(s, id=f"{s.where} {s.text[:60]}")
                                   for s in SYNOPSES])
def test_synopsis_shows_flags_the_command_takes(shown: Shown, helps):
    words = shown.text.split()
    words = words[1:] if words[0] in ("granular-flow", "scripts/granular-flow") else words
    sub = words[0]
    assert sub in SUBCOMMANDS, shown.text
    accepted = set(re.findall(r"--[a-zA-Z][\w-]*", helps[sub]))
    assert _flags(shown.text) - accepted == set(), shown.text
