"""Property tests of the input layer: whatever value a scene key or a
backend option is given (nan, inf, negative, huge, strings, the wrong TOML
type), the outcome is a valid run configuration or the input error, never
another exception.  No solve runs; each property takes about a second."""
from __future__ import annotations

import math
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mol
from problems.granular.cli import build_parser, check_inputs
from problems.granular.app.config import to_toml
from problems.granular.errors import InputError
from problems.granular.app.scene import KEYS, parse_scene

FAST = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e-30, 1e300, 1e308, 0.5, 2.0, 28.0, 89.9999]),
    st.integers(min_value=-2**63, max_value=2**63 - 1),
    st.sampled_from([0, 1, 2, 3, 5, 100, 10**6]))
#: Any TOML value: numbers, booleans, strings, lists and tables of them.
TOML_VALUES = st.recursive(
    st.one_of(NUMBERS, st.booleans(), st.text(max_size=8),
              st.sampled_from(["auto", "half", "full", "ode", "dae", "steady", "end", "csv",
                               "cvode", "ida", "bdf2", "../x", "a/b", "", "."])),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.sampled_from(["max_order", "max_steps", "dt",
                                                             "first_step", "bogus"]),
                                            inner, max_size=2)),
    max_leaves=5)
#: What a user may type after --option KEY=.
OPTION_TEXT = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1", "2", "5", "99", "1e308", "1e-300",
                     "None", "(1,2)", "[1]", "{}", "abc", "2.7", "True", "'band'", "band",
                     "sparse", "auto", "always", "1e6", "1e999", "-5", "''"]),
    st.text(max_size=6), st.floats().map(repr), st.integers(-10, 10**7).map(str))

BASE = {"inclination": {"angle": 28.0}, "numerics": {"grid": [4, 20]},
        "output": {"t_end": 3.0, "plots": False}}


def _input_layer(argv: list[str]):
    """The run's input layer end to end, without a solve: the checks, then
    the resolved scene as the run would write it, read back."""
    args = build_parser().parse_args(argv)
    checked = check_inputs(args)
    for p in checked.params:
        scene = checked.config.at_angle(p.angle_deg).to_scene(p)
        parse_scene(tomllib.loads(to_toml(scene)))
    return checked.params, checked.config.numerics.solver_options


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


@FAST
@given(key=st.sampled_from(KEYS), value=TOML_VALUES)
def test_any_value_of_any_scene_key_is_a_configuration_or_the_input_error(folder, key, value):
    import tomli_w

    scene = {s: dict(t) for s, t in BASE.items()}
    if key.section:
        scene.setdefault(key.section, {})[key.name] = value
    else:
        scene[key.name] = value
    path = folder / "scene.toml"
    path.write_text(tomli_w.dumps(scene))
    try:
        params, _ = _input_layer(["run", str(path), "--quiet"])
    except InputError as exc:
        assert key.name in str(exc) or "scene" in str(exc) or "--" in str(exc)
        return
    assert len(params) == 1 and 0 < params[0].angle_deg < 90


@FAST
@given(method=st.sampled_from([m for m in mol.METHODS if m != "petsc"]), data=st.data())
def test_any_text_for_any_backend_option_is_a_configuration_or_the_input_error(method, data):
    name = data.draw(st.sampled_from(sorted(mol.backend_options(method))))
    text = data.draw(OPTION_TEXT)
    argv = ["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet",
            "--backend", method, "--option", f"{name}={text}"]
    if method in mol.FIXED_STEP_METHODS and name != "dt":
        argv += ["--dt", "0.1"]
    try:
        _, options = _input_layer(argv)
    except InputError as exc:
        assert name in str(exc) or "--dt" in str(exc)
        return
    value = options[name]
    assert not (isinstance(value, float) and math.isnan(value))


@FAST
@given(method=st.sampled_from(list(mol.METHODS)), data=st.data())
def test_the_library_checks_any_python_value_of_any_option(method, data):
    names = sorted(k for k in mol.backend_options(method) if k != "petsc")
    name = data.draw(st.sampled_from(names))
    value = data.draw(st.one_of(TOML_VALUES, st.none(), st.tuples(NUMBERS, NUMBERS)))
    try:
        checked = mol.check_options(method, {name: value})
    except (mol.UnknownOptionError, mol.BackendUnavailableError):
        return
    assert set(checked) == {name}


@FAST
@given(text=st.text())
def test_any_description_reads_back_from_the_written_scene(text):
    scene = parse_scene(tomllib.loads(to_toml({"name": "s", "description": text})))
    assert scene.values["scene_description"] == text
