"""Grids refused before anything is built: too many unknowns for one
process by default (``--max-unknowns`` raises the limit)."""
from __future__ import annotations

import os

import pytest

from problems.granular.app.size_guard import DEFAULT_MAX_UNKNOWNS, check_size, default_max_unknowns
from problems.granular.cli import main
from problems.granular.errors import InputError
from problems.granular.model.params import ChannelParams

RUN = ["run", "--angle", "28", "--t-end", "2", "--no-plots", "--quiet"]
HUGE = ["--growth", "1", "--surface-spacing", "0.001", "--spacing", "1"]


def refused(tmp_path, monkeypatch, capsys, args) -> str:
    """Run the CLI in an empty folder: exit 2, one error line, no traceback,
    nothing written.  Returns the error line."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(args)
    err = capsys.readouterr().err
    assert info.value.code == 2, err
    assert "Traceback" not in err and "internal error" not in err, err
    assert os.listdir(tmp_path) == []
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    return lines[0]


def test_a_grid_of_millions_of_unknowns_is_refused_by_default_naming_the_limit_and_its_flag(
        tmp_path, monkeypatch, capsys):
    err = refused(tmp_path, monkeypatch, capsys, RUN + HUGE)
    assert "3.27e+06 unknowns" in err
    assert f"{DEFAULT_MAX_UNKNOWNS:,} unknowns" in err and "--max-unknowns" in err
    assert "--spacing 1" in err and "--surface-spacing 0.001" in err and "--growth 1" in err


def test_max_unknowns_sets_the_limit_instead_of_the_default():
    big = ChannelParams(28.0, growth=1, surface_spacing=0.001, spacing=1)
    assert check_size(big, max_unknowns=4_000_000).n > DEFAULT_MAX_UNKNOWNS
    with pytest.raises(InputError, match="--max-unknowns 1000"):
        check_size(big, max_unknowns=1000)


def test_the_default_limit_counts_every_mpi_rank(monkeypatch):
    for name in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS"):
        monkeypatch.delenv(name, raising=False)
    assert default_max_unknowns() == DEFAULT_MAX_UNKNOWNS
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "4")
    assert default_max_unknowns() == 4 * DEFAULT_MAX_UNKNOWNS


@pytest.mark.parametrize("refine, scale", [(1, 1), (2, 1), (2, 4), (8, 1), (1, 64)])
def test_the_default_grid_refined_and_the_study_grids_stay_allowed(refine, scale):
    p = ChannelParams(28.0)
    p = p if refine == 1 else p.refined(refine)
    assert check_size(p, scale=scale).n <= DEFAULT_MAX_UNKNOWNS
