"""The command line as a user drives it, in subprocesses: every bad input
exits 2 naming the parameter, prints no traceback and leaves the file tree
exactly as it was (a pre-existing --out with a user's file in it, the
current directory and its parent); output folders are never deleted or
mixed; two runs at once never share a folder; signals end a run with its
end files written."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
SMALL = ["--grid", "4x20", "--t-end", "3", "--quiet", "--no-plots"]
#: A run long enough to be caught while it runs (minutes to t = 2000).
LONG = ["run", "--angle", "28", "--backend", "scipy-bdf", "--rtol", "1e-10", "--grid", "38x140",
        "--t-end", "2000", "--quiet", "--no-plots"]


def cli(args, cwd, wait=True):
    """``granular-flow ARGS`` in a subprocess (the real entry point)."""
    cmd = [sys.executable, "-m", "problems.granular.cli", *args]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    if not wait:
        return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def snapshot(root: Path) -> dict:
    """Every entry under ``root``: its kind, and its bytes' hash or link target."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = ("link", os.readlink(p))
            elif p.is_dir():
                out[rel] = ("dir", oct(p.stat().st_mode))
            else:
                out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def sandbox(root: Path) -> Path:
    """A parent folder with a user's file, and in it the current directory
    of the command: a user's file, a user's folder with a file (a
    pre-existing --out), a plain file, a symbolic link to the folder, and
    scene files with bad names and options."""
    work = root / "work"
    (work / "user_out").mkdir(parents=True)
    (root / "parent_keep.txt").write_text("the parent's file\n")
    (work / "keep.txt").write_text("the user's file\n")
    (work / "user_out" / "notes.txt").write_text("the user's results\n")
    (work / "afile").write_text("a file, not a folder\n")
    (work / "alink").symlink_to("user_out")
    for stem, name in (("up", "../escape"), ("abs", "/tmp/escape"), ("slash", "a/b"),
                       ("bell", "ring\\u0007"), ("dot", ".")):
        (work / f"name_{stem}.toml").write_text(f'name = "{name}"\n[inclination]\nangle = 28.0\n')
    (work / "opts.toml").write_text("[inclination]\nangle = 28.0\n[numerics]\n"
                                    "options = { max_order = 99 }\n")
    return work


RUN = ["run", "--angle", "28", *SMALL]
#: (command line, the parameter the message must name)
BAD = [
    # output folders: never touched
    (RUN + ["--out", "user_out"], "--out user_out exists and is not empty"),
    (RUN + ["--out", "user_out/"], "--out user_out"),
    (RUN + ["--out", "."], "--out ."),
    (RUN + ["--out", ".", "--overwrite"], "current directory"),
    (RUN + ["--out", "..", "--overwrite"], "current directory"),
    (RUN + ["--out", ""], "--out ''"),
    (RUN + ["--out", "afile"], "--out afile is a file"),
    (RUN + ["--out", "alink"], "--out alink is a symbolic link"),
    (RUN + ["--out", "afile/sub"], "--out afile/sub"),
    (RUN + ["--overwrite"], "--overwrite"),
    (["sweep", "--angles", "28", "29", *SMALL, "--out", "user_out"], "--out user_out"),
    (["sweep", "--angles", "28", "29", *SMALL, "--out", "alink"], "--out alink"),
    (["reference", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--cache", "afile"],
     "--cache afile"),
    (["reference", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--cache", "alink"],
     "--cache alink"),
    (["study", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--cache", "cache",
      "--out", "user_out"], "--out user_out"),
    (["budget", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--cache", "cache",
      "--out", "afile"], "--out afile"),
    (["reproduce", "--quick", "--out", "alink"], "--out alink"),
    (["stress", "--quick", "--cases", "threshold", "--out", "user_out"], "--out user_out"),
    (["run", "name_up.toml", *SMALL], "name = '../escape'"),
    (["run", "name_abs.toml", *SMALL], "name = '/tmp/escape'"),
    (["run", "name_slash.toml", *SMALL], "name = 'a/b'"),
    (["run", "name_bell.toml", *SMALL], "name = 'ring\\x07'"),
    (["run", "name_dot.toml", *SMALL], "name = '.'"),
    # backend options, each checked before anything is built
    (RUN + ["--option", "max_order=99"], "max_order"),
    (RUN + ["--option", "max_order=abc"], "max_order"),
    (RUN + ["--option", "max_order=None"], "max_order"),
    (RUN + ["--option", "max_order=(1,2)"], "max_order"),
    (RUN + ["--option", "max_order=2.7"], "max_order"),
    (RUN + ["--option", "max_step=-1"], "max_step"),
    (RUN + ["--option", "max_steps=abc"], "max_steps"),
    (RUN + ["--option", "max_steps=-5"], "max_steps"),
    (RUN + ["--option", "first_step=nan"], "first_step"),
    (RUN + ["--backend", "ida", "--option", "calc_ic=bogus"], "calc_ic"),
    (RUN + ["--backend", "bdf2", "--option", "dt=1e9"], "dt"),
    (RUN + ["--backend", "bdf2", "--dt", "1e-300"], "--dt"),
    (RUN + ["--backend", "scipy-bdf", "--option", "max_step=0"], "max_step"),
    (["run", "opts.toml", *SMALL], "[numerics] options"),
    (["study", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--cache", "cache",
      "--methods", "cvode:garbage"], "--methods"),
    # tolerances, regularisation, size
    (RUN + ["--atol", "1e300"], "--atol"),
    (RUN + ["--rtol", "1e-300"], "--rtol"),
    (RUN + ["--t-end", "1e30"], "--t-end"),
    (RUN + ["--delta", "1e-300"], "--delta"),
    (RUN + ["--eps", "1e-300"], "--eps"),
    (["run", "--angle", "28", "--grid", "100000x100000", "--quiet"], "--grid"),
    (["run", "--angle", "89.9999", "--quiet"], "--angle"),
    (["run", "--angle", "28", "--angle-ramp", "10:89.9999", "--quiet"], "--angle"),
    (["run", "--angle", "28", "--mu-w", "1e-12", "--quiet"], "--mu-w"),
    (["run", "--angle", "28", "--depth", "1e308", "--quiet"], "--depth"),
    (["run", "--angle", "28", "--width", "1e308", "--quiet"], "--width"),
    (["run", "--angle", "28", "--grid", "400x400", "--max-unknowns", "1000"], "--max-unknowns"),
    (["reproduce", "--spacing", "0"], "--spacing"),
    (["sweep", "--angles", "28", "95", *SMALL], "--angles"),
    (["sweep", "--angles", "28", "28.0", *SMALL], "--angles"),
]


def test_every_bad_input_exits_2_names_it_and_leaves_every_file_as_it_was(tmp_path):
    def one(k):
        args, named = BAD[k]
        root = tmp_path / f"case{k}"
        work = sandbox(root)
        before = snapshot(root)
        done = cli(args, work)
        problems = []
        if done.returncode != 2:
            problems.append(f"exit {done.returncode}")
        if named not in done.stderr:
            problems.append(f"{named!r} not named")
        if "Traceback" in done.stderr:
            problems.append("a traceback")
        if snapshot(root) != before:
            problems.append("the files changed")
        return f"{' '.join(args)}: {', '.join(problems)}\n{done.stderr}" if problems else None

    with ThreadPoolExecutor(max_workers=4) as pool:
        failures = [f for f in pool.map(one, range(len(BAD))) if f]
    assert not failures, "\n".join(failures)


def test_an_unwritable_or_immutable_folder_is_refused_before_anything_runs(tmp_path):
    if shutil.which("chattr") is None:
        pytest.skip("chattr is not available")
    work = sandbox(tmp_path)
    frozen = work / "frozen"
    frozen.mkdir()
    if subprocess.run(["chattr", "+i", str(frozen)], capture_output=True).returncode != 0:
        pytest.skip("this file system does not take the immutable attribute")
    try:
        before = snapshot(tmp_path)
        for out in ("frozen", "frozen/sub"):
            done = cli(RUN + ["--out", out], work)
            assert done.returncode == 2 and f"--out {out}" in done.stderr, done.stderr
            assert "not permitted" in done.stderr and "Traceback" not in done.stderr
        done = cli(["reference", "--angle", "28", "--grid", "4x20", "--t-end", "3",
                    "--cache", "frozen/cache"], work)
        assert done.returncode == 2 and "--cache frozen/cache" in done.stderr, done.stderr
        assert snapshot(tmp_path) == before
    finally:
        subprocess.run(["chattr", "-i", str(frozen)])


def test_overwrite_replaces_only_the_runs_own_files(tmp_path):
    work = sandbox(tmp_path)
    first = cli(RUN + ["--out", "user_out", "--overwrite"], work)
    assert first.returncode == 0, first.stderr
    out = work / "user_out"
    assert (out / "notes.txt").read_text() == "the user's results\n"
    assert {"run.json", "scene.toml", "timeseries.csv", "run.nc"} <= set(os.listdir(out))
    # A second run writes no NetCDF: the first run's run.nc goes (a known
    # name, so that two runs never mix); the user's file stays.
    second = cli(RUN + ["--out", "user_out", "--overwrite", "--formats", "csv", "--t-end", "2"],
                 work)
    assert second.returncode == 0, second.stderr
    assert not (out / "run.nc").exists() and (out / "notes.txt").exists()
    assert json.loads((out / "run.json").read_text())["t_reached"] == 2.0
    assert not (out / ".granular-flow.lock").exists()


def test_default_folders_are_claimed_and_keep_the_digits_of_the_angle(tmp_path):
    work = sandbox(tmp_path)
    (work / "theta_28").mkdir()                      # a user's empty folder of that name
    assert cli(RUN, work).returncode == 0
    assert os.listdir(work / "theta_28") == []       # not used, not touched
    assert (work / "theta_28-2" / "run.json").exists()
    sweep = cli(["sweep", "--angles", "28", "28.0000001", *SMALL], work)
    assert sweep.returncode == 0, sweep.stderr
    assert sorted(os.listdir(work / "sweep")) == ["summary.csv", "sweep.json", "sweep.nc",
                                                  "theta_28", "theta_28.0000001", "units.csv"]
    angles = [json.loads((work / "sweep" / d / "run.json").read_text())["system"]["params"]
              ["angle_deg"] for d in ("theta_28", "theta_28.0000001")]
    assert angles == [28.0, 28.0000001]


def test_two_runs_started_together_get_two_folders(tmp_path):
    work = sandbox(tmp_path)
    runs = [cli(RUN, work, wait=False) for _ in range(2)]
    outs = [r.communicate(timeout=300) for r in runs]
    assert [r.returncode for r in runs] == [0, 0], outs
    said = sorted(line for out, _ in outs for line in out.splitlines()
                  if line.startswith("outputs in"))
    assert said == ["outputs in theta_28", "outputs in theta_28-2"]
    for name in ("theta_28", "theta_28-2"):
        assert json.loads((work / name / "run.json").read_text())["state"] == "finished"


def _started(proc, out: Path, rows: int = 5) -> None:
    """Wait until ``proc`` has written ``rows`` output rows into ``out``."""
    deadline = time.monotonic() + 120
    series = out / "timeseries.csv"
    while time.monotonic() < deadline and proc.poll() is None:
        if series.exists() and len(series.read_text().splitlines()) > rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"the run ended or stalled before it could be caught: "
                         f"{proc.communicate()}")


def test_a_second_run_on_the_same_out_is_refused_naming_the_first(tmp_path):
    work = sandbox(tmp_path)
    first = cli(LONG + ["--out", "shared"], work, wait=False)
    try:
        _started(first, work / "shared")
        for extra in ([], ["--overwrite"]):
            second = cli(RUN + ["--out", "shared", *extra], work)
            assert second.returncode == 2, second.stderr
            assert "--out shared is in use" in second.stderr
            assert f"process {first.pid}" in second.stderr
        assert first.poll() is None, "the first run ended before the second was refused"
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    record = json.loads((work / "shared" / "run.json").read_text())
    assert "38x140" in record["command"] and record["state"] == "interrupted"
    assert not (work / "shared" / ".granular-flow.lock").exists()


def test_sigterm_stops_at_the_next_output_and_writes_the_end_files(tmp_path):
    work = sandbox(tmp_path)
    run = cli(LONG + ["--out", "term"], work, wait=False)
    _started(run, work / "term")
    run.send_signal(signal.SIGTERM)
    _, err = run.communicate(timeout=120)
    assert run.returncode == 143, err
    record = json.loads((work / "term" / "run.json").read_text())
    rows = (work / "term" / "timeseries.csv").read_text().splitlines()[1:]
    assert record["state"] == "interrupted" and "SIGTERM" in record["message"]
    assert record["outputs_written"] == len(rows) and record["t_reached"] < 2000
    assert (work / "term" / "run.nc").exists() and (work / "term" / "profiles.npz").exists()


@pytest.mark.parametrize("signum,status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_after_the_solve_still_lets_the_end_files_be_written(signum, status, tmp_path,
                                                                     monkeypatch):
    """The signal arrives while the end files are written (here: just as
    the writer starts them): the data files are still all written, and the
    run says it was interrupted after its solve had finished."""
    from problems.granular.cli import main
    from problems.granular.app.outputs import RunWriter

    real = RunWriter.close

    def close_under_signal(self, record):
        os.kill(os.getpid(), signum)
        time.sleep(0.05)               # the handler runs here
        real(self, record)

    monkeypatch.setattr(RunWriter, "close", close_under_signal)
    out = tmp_path / "ended"
    assert main(RUN + ["--out", str(out)]) == status
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "interrupted" and record["t_reached"] == 3.0
    assert "the solution is complete" in record["message"]
    assert (out / "run.nc").exists() and (out / "profiles.npz").exists()


def test_a_scene_with_any_description_reruns_from_its_scene_toml(tmp_path):
    work = sandbox(tmp_path)
    (work / "odd.toml").write_text(
        'name = "odd"\ndescription = "two\\nlines, \\"quoted\\", a \\\\ and a tab\\t"\n'
        "[inclination]\nangle = 28.0\n[numerics]\ngrid = [4, 20]\n[output]\nt_end = 3.0\n"
        "plots = false\n")
    assert cli(["run", "odd.toml", "--quiet"], work).returncode == 0
    again = cli(["run", "odd/scene.toml", "--quiet", "--out", "again"], work)
    assert again.returncode == 0, again.stderr
    first, second = (json.loads((work / d / "run.json").read_text()) for d in ("odd", "again"))
    assert second["scene"]["description"] == "two\nlines, \"quoted\", a \\ and a tab\t"
    assert (work / "odd" / "timeseries.csv").read_text() == \
        (work / "again" / "timeseries.csv").read_text()


def test_an_error_of_the_program_is_a_message_and_exit_3_unless_debug(tmp_path, monkeypatch,
                                                                      capsys):
    from problems.granular.app import run_command
    from problems.granular.entry import entry

    def broken(*args, **kwargs):
        raise RuntimeError("injected fault")

    monkeypatch.setattr(run_command, "run_one", broken)
    assert entry(RUN + ["--out", str(tmp_path / "a")]) == 3
    err = capsys.readouterr().err
    assert "internal error: RuntimeError: injected fault" in err and "Traceback" not in err
    with pytest.raises(RuntimeError, match="injected fault"):
        entry(RUN + ["--out", str(tmp_path / "b"), "--debug"])
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_a_path_with_a_null_byte_is_refused(tmp_path, monkeypatch, capsys):
    """(A null byte cannot reach a real command line; a caller of main can pass one.)"""
    from problems.granular.cli import main

    monkeypatch.chdir(tmp_path)
    for args in (RUN + ["--out", "a\0b"],
                 ["reference", "--angle", "28", "--grid", "4x20", "--cache", "c\0d"]):
        with pytest.raises(SystemExit) as info:
            main(args)
        assert info.value.code == 2 and "null byte" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []
