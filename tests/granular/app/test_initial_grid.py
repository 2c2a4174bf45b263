"""``run --initial`` onto another grid: the stored state is remapped
conservatively onto the run's cells (another depth, spacing, graded or
uniform, half or full channel).  On the default graded grid the documented
pair runs; the remap keeps the flux of the stored field exactly and the wall
profile's Q to 1e-3; onto the same grid it is the identity; a restart onto a
coarser or a deeper grid approaches the run from rest on that grid."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import xarray as xr

import problems.granular as granular
from mol.grid import Grid2D
from problems.granular.app.config import RunConfig
from problems.granular.app.initial import load_start, wall_estimate
from problems.granular.cli import main
from problems.granular.model.params import ChannelParams, channel_grid

T, T_END = 5.0, 8.0
TIMES = [0.0, 1.0, 2.5, T, 5.1, 6.0, T_END]
QUIET = ["--quiet", "--no-plots"]


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """28 deg on the default graded grid (19x160, 35 d), its field kept at t = 5."""
    out = tmp_path_factory.mktemp("stored") / "a"
    granular.run(angle=28, times=TIMES, fields=[T], out=out, plots=False)
    return out


def start(stored, params: ChannelParams):
    config = RunConfig.of(params, t_end=T_END)
    config = replace(config, numerics=replace(config.numerics, initial=str(stored)))
    return load_start(config, params, lambda dest, flag: flag)


def test_the_documented_pair_runs_on_the_default_graded_grid(stored, tmp_path):
    """28 deg stored, 29 deg at depth 35 restarted: the 29 deg grid's flowing
    layer is deeper (19x176 cells), so the state is remapped in z."""
    out = tmp_path / "b"
    assert main(["run", "--angle", "29", "--depth", "35", "--t-end", str(T_END), "--initial",
                 str(stored), "--out", str(out)] + QUIET) == 0
    record = json.loads((out / "run.json").read_text())["initial"]
    assert record["interpolated"] is True and record["time"] == T
    assert (record["stored_grid"]["ny"], record["stored_grid"]["nz"]) == (19, 160)
    assert (record["grid"]["ny"], record["grid"]["nz"]) == (19, 176)
    change = record["effect"]["relative_change"]
    assert abs(change["flux"]) < 1e-12 and abs(change["Q"]) < 1e-12     # conservative in z
    assert abs(change["Vs"]) < 1e-3
    with xr.open_dataset(stored / "run.nc", mask_and_scale=False) as a, \
            xr.open_dataset(out / "run.nc", mask_and_scale=False) as b:     # as stored
        assert float(b["time"][0]) == T and float(b["time"][-1]) == T_END
        for k in ("Vs", "Q"):       # the start at 29 deg is the stored state at 28 deg
            x, y = float(a[k].sel(time=T)), float(b[k].sel(time=T))
            assert abs(y / x - 1) < 1e-3, (k, x, y)
        assert float(b["Vs"][-1]) > 1.2 * float(b["Vs"][0])     # and it accelerates at 29 deg


@pytest.mark.parametrize("params, q_bound", [
    (ChannelParams(28).refined(2), 1e-4),               # finer graded, 38x320
    (ChannelParams(28).refined(0.5), 1e-3),             # coarser graded, 10x80
    (ChannelParams(28, ny=38, nz=140), 1e-3),           # uniform 0.25 d
    (ChannelParams(28, depth=45), 1e-12),               # deeper: the new cells at rest
    (ChannelParams(28, full_channel=True), 1e-12),      # the half channel mirrored
])
def test_the_remap_keeps_the_flux_of_the_stored_field(stored, params, q_bound):
    s = start(stored, params)
    assert s.record["interpolated"] is True
    with xr.open_dataset(stored / "run.nc", mask_and_scale=False) as ds:
        V = ds["V"].sel(field_time=T).values
    source = Grid2D.from_faces(np.array(ds["y_face"]), np.array(ds["z_face"]))
    grid = channel_grid(params)
    a, b = wall_estimate(source, V), wall_estimate(grid, s.V)
    assert abs(b["flux"] / a["flux"] - 1) < 1e-12         # conservative: exact to rounding
    assert abs(b["Q"] / a["Q"] - 1) < q_bound
    assert s.V.min() >= 0 and s.V.max() <= V.max() * (1 + 1e-3)     # no new extrema to speak of
    if params.depth == 45:
        assert s.record["depth"]["below_stored_bed"] == "at rest"
        assert np.all(s.V.reshape(grid.nz, grid.ny)[grid.z_centres > 35.5] == 0)


def test_a_shallower_pile_leaves_the_flow_below_its_bed_out(stored):
    s = start(stored, ChannelParams(28, depth=20))
    share = s.record["depth"]["flux_share_left_out"]
    assert 0 < share < 1e-4                             # the stored bed creeps
    assert abs(s.record["effect"]["relative_change"]["flux"] + share) < 1e-2 * share


def test_the_same_grid_is_the_identity(stored):
    s = start(stored, ChannelParams(28))
    with xr.open_dataset(stored / "run.nc", mask_and_scale=False) as ds:
        V = ds["V"].sel(field_time=T).values
    assert s.record["interpolated"] is False and "effect" not in s.record
    assert np.array_equal(s.V, V.reshape(-1))


def _relative(result, reference, t):
    i = list(result.solution.t).index(t)
    j = list(reference.solution.t).index(t)
    return {k: result.solution[k][i] / reference.solution[k][j] - 1 for k in ("Vs", "Q")}


@pytest.mark.parametrize("grid, after, decays", [
    # the coarser grid's own difference from the stored one is 8e-3 in Q at
    # t = 5 (measured): the restart relaxes toward the coarse grid's solution
    (dict(refine=0.5), 3e-3, True),
    # the deeper pile adds only resting cells: the two runs agree closely
    (dict(depth=45), 1e-4, False),
])
def test_a_restart_on_another_grid_approaches_the_run_from_rest_there(stored, grid, after,
                                                                      decays):
    reference = granular.run(angle=28, times=TIMES, **grid)
    restart = granular.run(angle=28, times=TIMES, **grid, initial=str(stored))
    assert restart.solution.t[0] == T
    late = _relative(restart, reference, T_END)
    assert abs(late["Vs"]) < after and abs(late["Q"]) < after, late
    if decays:
        early = _relative(restart, reference, T)
        assert abs(late["Q"]) < 0.5 * abs(early["Q"]), (early, late)


def test_another_width_is_refused_with_nothing_written(stored, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "28", "--width", "21", "--initial", str(stored)] + QUIET)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--width" in err and "19 d wide" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
