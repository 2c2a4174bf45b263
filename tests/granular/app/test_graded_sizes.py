"""Graded sizes that contradict each other are refused before anything is
built: a fine size (surface, wall) above the size it grows to (the flowing
layer's, the centre's)."""
from __future__ import annotations

from dataclasses import replace

import pytest

from problems.granular.app.config import RunConfig
from problems.granular.app.validate import check_fine_sizes
from tests.granular.app.test_grid_limits import RUN, refused


@pytest.mark.parametrize("args, flags, rule", [
    (["--surface-spacing", "2", "--spacing", "0.1"], ("--surface-spacing = 2", "--spacing = 0.1"),
     "allowed --surface-spacing <= --spacing"),
    (["--wall-spacing", "5", "--centre-spacing", "0.1"],
     ("--wall-spacing = 5", "--centre-spacing = 0.1"), "allowed --wall-spacing <= --centre-spacing"),
    (["--surface-spacing", "0.2"], ("--surface-spacing = 0.2", "--spacing = 0.125"),
     "allowed --surface-spacing <= --spacing"),
    (["--wall-spacing", "1"], ("--wall-spacing = 1", "--centre-spacing = 0.75"),
     "allowed --wall-spacing <= --centre-spacing"),
])
def test_a_fine_size_above_the_size_it_grows_to_is_refused_naming_both(
        tmp_path, monkeypatch, capsys, args, flags, rule):
    err = refused(tmp_path, monkeypatch, capsys, RUN + args)
    assert all(f in err for f in flags) and rule in err, err


def test_a_default_fine_size_follows_a_smaller_coarse_size():
    config = RunConfig()
    for changes in (dict(spacing=0.02), dict(centre_spacing=0.05),
                    dict(surface_spacing=0.1, spacing=0.1)):
        check_fine_sizes(_with(config, **changes))


def _with(config, **changes):
    return replace(config, numerics=replace(config.numerics, **changes))
