"""The figure process the program starts before its imports
(figure_process.ahead): started only for a ``run`` whose words leave
figures likely, taken by the run (one process, not two), stopped when the
run's checked configuration draws none, and by a command that ends before
its run."""
from __future__ import annotations

import pytest

from problems.granular.app import figure_process as fp


class _Started:
    def __init__(self):
        self.closed = 0

    def close(self):
        self.closed += 1


@pytest.fixture
def starts(monkeypatch):
    """FigureProcess.start recorded: the processes it was asked for."""
    made = []

    def start(cls=None):
        made.append(_Started())
        return made[-1]

    monkeypatch.setattr(fp.FigureProcess, "start", classmethod(lambda cls: start()))
    yield made
    fp._AHEAD.clear()


@pytest.mark.parametrize("argv, ranks", [
    (["sweep", "--angles", "28"], 1), (["run", "--angle", "28", "--no-plots"], 1),
    (["run", "--angle", "28", "--formats", "netcdf"], 1), (["run", "--formats=csv"], 1),
    (["run", "--help"], 1), (["run", "-h"], 1), (["run", "--angle", "28"], 2), ([], 1),
    # abbreviations, which the parser takes as the options themselves
    (["run", "--angle", "28", "--no-plot"], 1), (["run", "--form", "csv"], 1),
    (["run", "--forma=csv"], 1), (["run", "--he"], 1)])
def test_no_process_ahead_where_the_words_leave_figures_unlikely(argv, ranks, starts):
    assert fp.ahead(argv, ranks) is None and starts == []
    assert fp.take_ahead() is None


@pytest.mark.parametrize("word", ["--nz", "--angle", "--out", "--", "--n-rows"])
def test_other_options_keep_the_process_ahead(word, starts):
    assert fp.ahead(["run", word, "1"], 1) is starts[-1]


def test_a_run_process_ahead_is_taken_once(starts):
    started = fp.ahead(["run", "--angle", "28", "--out", "r"], 1)
    assert started is starts[0]
    assert fp.take_ahead() is started and fp.take_ahead() is None


def _entry(argv, monkeypatch, tmp_path):
    from problems.granular.entry import entry

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(fp.ENVIRONMENT, "1")
    return entry(argv)


def test_a_run_whose_scene_draws_no_figures_stops_the_process_ahead(starts, monkeypatch,
                                                                    tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text("[inclination]\nangle = 28.0\n[numerics]\ngrid = [4, 20]\n"
                     "[output]\nt_end = 0.5\nplots = false\n")
    assert _entry(["run", str(scene), "--quiet", "--out", "r"], monkeypatch,
                  tmp_path) == 0
    assert len(starts) == 1 and starts[0].closed >= 1      # the guess, stopped
    assert not list((tmp_path / "r").glob("*.png"))


def test_a_bad_input_stops_the_process_ahead(starts, monkeypatch, tmp_path, capsys):
    assert _entry(["run", "--angle", "95", "--out", "r"], monkeypatch, tmp_path) == 2
    assert len(starts) == 1 and starts[0].closed >= 1
    assert "--angle" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_a_run_draws_with_the_one_process_started_ahead(monkeypatch, tmp_path):
    """The real process: started once, before the run's imports, and the
    figure is drawn (by it: the run starts no second one)."""
    real = fp.FigureProcess.start.__func__
    made = []
    monkeypatch.setattr(fp.FigureProcess, "start",
                        classmethod(lambda cls: made.append(real(cls)) or made[-1]))
    assert _entry(["run", "--angle", "28", "--grid", "4x20", "--t-end", "0.5", "--quiet",
                   "--out", "r"], monkeypatch, tmp_path) == 0
    assert len(made) == 1 and made[0] is not None
    assert made[0].done and made[0].proc.returncode == 0        # it drew, and answered
    assert (tmp_path / "r" / "summary.png").stat().st_size > 0
    assert fp.take_ahead() is None
