"""The path a command writes into, as every writer sees it: a ``~`` is
expanded once, up front, and every writer (CSV, numpy, NetCDF, matplotlib)
gets that one absolute path; a path that is not UTF-8 or not a path at all is
refused before anything runs.  Each test runs the real command line (or the
API) in a subprocess and compares the file tree before and after."""
from __future__ import annotations

import json
import os
import subprocess
import sys

from .test_safe_outputs import ROOT, cli, snapshot

BASE = ["run", "--angle", "28", "--t-end", "2", "--grid", "4x20", "--no-plots", "--quiet"]


def _env(home) -> dict:
    return {**os.environ, "HOME": str(home),
            "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def _cli_home(args, cwd, home):
    cmd = [sys.executable, "-m", "problems.granular.cli", *args]
    return subprocess.run(cmd, cwd=cwd, env=_env(home), capture_output=True, text=True,
                          timeout=300)


def test_a_quoted_tilde_is_the_home_folder_for_every_writer(tmp_path):
    home, work = tmp_path / "home", tmp_path / "work"
    home.mkdir()
    work.mkdir()
    done = _cli_home(BASE + ["--out", "~/X"], work, home)
    assert done.returncode == 0, done.stderr
    assert os.listdir(work) == []                       # no literal ./~ folder
    written = set(os.listdir(home / "X"))
    assert {"run.json", "timeseries.csv", "units.csv", "run.nc", "profiles.npz"} <= written
    assert not any(n.endswith(".tmp") for n in written)
    assert json.loads((home / "X" / "run.json").read_text())["state"] == "finished"
    # a sweep's own files as well
    done = _cli_home(["sweep", "--angles", "28", *BASE[3:], "--out", "~/S"], work, home)
    assert done.returncode == 0, done.stderr
    assert os.listdir(work) == []
    assert {"summary.csv", "sweep.nc", "theta_28"} <= set(os.listdir(home / "S"))


def test_the_api_expands_a_tilde_and_refuses_an_out_that_is_not_a_path(tmp_path):
    home, work = tmp_path / "home", tmp_path / "work"
    home.mkdir()
    work.mkdir()
    code = ("import problems.granular as g\n"
            "from problems.granular.errors import InputError\n"
            "r = g.run(angle=28, out='~/X', t_end=2, grid=(4, 20))\n"
            "print('OUT', r.out)\n"
            "for bad in (42, b'x', 1.5):\n"
            "    try:\n"
            "        g.run(angle=28, out=bad, t_end=2, grid=(4, 20))\n"
            "    except InputError as exc:\n"
            "        print('REFUSED', exc)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=work, env=_env(home),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"OUT {home / 'X'}" in done.stdout
    refused = [line for line in done.stdout.splitlines() if line.startswith("REFUSED")]
    assert len(refused) == 3 and all("out = " in r and "allowed a folder path" in r
                                     for r in refused), done.stdout
    assert os.listdir(work) == []
    assert (home / "X" / "run.nc").exists()


def test_a_folder_name_that_is_not_utf8_is_refused_before_anything_runs(tmp_path):
    work = tmp_path / "work"
    (work / "out").mkdir(parents=True)
    before = snapshot(tmp_path)
    bad = os.fsdecode(b"out/bad\xff")
    for args in (BASE + ["--out", bad], ["sweep", "--angles", "28", *BASE[3:], "--out", bad]):
        done = cli(args, work)
        assert done.returncode == 2, done.stderr
        assert "--out" in done.stderr and "not valid UTF-8" in done.stderr, done.stderr
        assert "Traceback" not in done.stderr
        assert snapshot(tmp_path) == before


def test_a_lock_whose_process_id_cannot_be_written_is_removed(tmp_path, monkeypatch, capsys):
    """The disk is full when the lock file's process id is written (injected
    at that write): the run is refused naming the folder and the cause, and
    no empty lock file is left to refuse every later run."""
    import errno

    from problems.granular.app.output_folder import LOCK_NAME
    from problems.granular.entry import entry

    real = os.fdopen

    class Full:
        def __init__(self, fd):
            self.fd = fd

        def __enter__(self):
            return self

        def write(self, text):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        def __exit__(self, *exc):
            os.close(self.fd)
            return False

    def fdopen(fd, *args, **kwargs):
        if os.readlink(f"/proc/self/fd/{fd}").endswith(LOCK_NAME):
            return Full(fd)
        return real(fd, *args, **kwargs)

    out = tmp_path / "full"
    out.mkdir()
    before = snapshot(tmp_path)
    monkeypatch.setattr(os, "fdopen", fdopen)
    assert entry(BASE + ["--out", str(out)]) == 2
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert f"--out {out} cannot be written: No space left on device" in err, err
    assert LOCK_NAME in err and "Traceback" not in err
    assert snapshot(tmp_path) == before


def test_a_stale_lock_is_reported_as_stale_with_the_command_that_removes_it(tmp_path):
    work = tmp_path / "work"
    (work / "empty_lock").mkdir(parents=True)
    (work / "empty_lock" / ".granular-flow.lock").write_text("")
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    (work / "dead_lock").mkdir()
    (work / "dead_lock" / ".granular-flow.lock").write_text(f"{gone.pid}\n")
    before = snapshot(tmp_path)
    for name, says in (("empty_lock", "is empty"), ("dead_lock", f"names process {gone.pid}, "
                                                                 f"which no longer runs")):
        done = cli(BASE + ["--out", name, "--overwrite"], work)
        assert done.returncode == 2, done.stderr
        assert f"--out {name} holds a stale lock file" in done.stderr, done.stderr
        assert says in done.stderr and f"rm {name}/.granular-flow.lock" in done.stderr
        assert "in use" not in done.stderr and "Traceback" not in done.stderr
    assert snapshot(tmp_path) == before
    # removed as the message says, the folder is used again
    os.unlink(work / "empty_lock" / ".granular-flow.lock")
    assert cli(BASE + ["--out", "empty_lock"], work).returncode == 0


def test_a_full_disk_while_run_nc_is_written_is_said_with_the_path_and_recorded(
        tmp_path, monkeypatch, capsys):
    """The NetCDF library fails half way through run.nc as it does on a full
    disk ("NetCDF: HDF error", injected at that write, with free space below
    the full-disk mark): exit 2 naming the file and the cause, run.json says
    failed and why, and no temporary is left."""
    import netCDF4

    from problems.granular import atomic
    from problems.granular.entry import entry

    def full(path, *args, **kwargs):
        with open(path, "wb") as fh:
            fh.write(b"\x89HDF partial")
        raise RuntimeError("NetCDF: HDF error")

    # run.nc is written through the NetCDF library itself (netCDF4.Dataset)
    monkeypatch.setattr(netCDF4, "Dataset", full)
    monkeypatch.setattr(atomic, "NEARLY_FULL_BYTES", 1 << 62)
    out = tmp_path / "r"
    assert entry(BASE + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"run.nc could not be written: No space left on device" in err, err
    assert str(out / "run.nc") in err and "Traceback" not in err and "internal" not in err
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "failed" and "No space left on device" in record["message"]
    assert str(out / "run.nc") in record["message"]
    left = set(os.listdir(out))
    assert "run.nc" not in left and not any(n.endswith(".tmp") for n in left), left
    assert ".granular-flow.lock" not in left


def test_overwrite_refuses_a_users_file_of_a_product_name_and_touches_nothing(tmp_path):
    work = tmp_path / "work"
    (work / "d").mkdir(parents=True)
    for name in ("Vs.png", "run.json", "timeseries.csv", "units.csv"):
        (work / "d" / name).write_text("U\n")
    before = snapshot(tmp_path)
    done = cli(BASE[:-2] + ["--quiet", "--out", "d", "--overwrite"], work)
    assert done.returncode == 2, done.stderr
    assert "--out d with --overwrite: d/" in done.stderr and "is not a file that granular-flow " \
           "wrote" in done.stderr and "Traceback" not in done.stderr
    assert snapshot(tmp_path) == before
    # a run's own files are replaced; a file it did not list (no plots were made) is not
    assert cli(BASE + ["--out", "r"], work).returncode == 0
    assert "Vs.png" not in json.loads((work / "r" / "run.json").read_text())["files"]
    (work / "r" / "Vs.png").write_text("the user's figure\n")
    before = snapshot(tmp_path)
    done = cli(BASE[:-2] + ["--quiet", "--out", "r", "--overwrite"], work)
    assert done.returncode == 2 and "r/Vs.png is not a file" in done.stderr, done.stderr
    assert snapshot(tmp_path) == before
    os.unlink(work / "r" / "Vs.png")
    again = cli(BASE + ["--out", "r", "--overwrite", "--t-end", "1"], work)
    assert again.returncode == 0, again.stderr
    assert json.loads((work / "r" / "run.json").read_text())["t_reached"] == 1.0


def test_a_sweep_with_overwrite_keeps_a_users_summary_and_run_record(tmp_path):
    work = tmp_path / "work"
    sweep = ["sweep", "--angles", "28", *BASE[3:]]
    (work / "s").mkdir(parents=True)
    (work / "s" / "summary.csv").write_text("U\n")
    before = snapshot(tmp_path)
    done = cli(sweep + ["--out", "s", "--overwrite"], work)
    assert done.returncode == 2 and "s/summary.csv is not a file" in done.stderr, done.stderr
    assert snapshot(tmp_path) == before
    assert cli(sweep + ["--out", "t"], work).returncode == 0
    (work / "t" / "theta_28" / "run.json").write_text("U\n")
    before = snapshot(tmp_path)
    done = cli(sweep + ["--out", "t", "--overwrite"], work)
    assert done.returncode == 2, done.stderr
    assert "theta_28/run.json is not a file" in done.stderr, done.stderr
    assert snapshot(tmp_path) == before
    for name in os.listdir(work / "t" / "theta_28"):     # the user clears the folder
        os.unlink(work / "t" / "theta_28" / name)
    done = cli(sweep + ["--out", "t", "--overwrite"], work)
    assert done.returncode == 0, done.stderr
    assert "summary.csv" in json.loads((work / "t" / "sweep.json").read_text())["files"]
