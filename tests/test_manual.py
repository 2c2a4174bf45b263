"""The reference manual (docs/manual): it builds with Sphinx with every warning
an error, holds its pages and the API it documents, and the code of its
pages prints what the pages show.

A page with code (the tutorial, ``docs/manual/tutorial.rst``; the
``solve_ivp`` comparison; the ``problems.granular`` page) is a sequence of
``.. code-block:: python`` blocks, each followed by the
``.. code-block:: text`` block of what it prints (or by none: then it prints
nothing).  :func:`run_page` runs the blocks in order in one namespace
and captures what each prints; the words must be the page's, every number
within :data:`REL` or :data:`ABS` of the page's (the tolerance the page
states)."""
from __future__ import annotations

import contextlib
import io
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
MANUAL = ROOT / "docs" / "manual"
TUTORIAL = MANUAL / "tutorial.rst"
#: The pages of the manual, by the file the build writes for each.
PAGES = ("index", "contract", "tutorial", "solve_ivp", "granular")
#: How closely a printed number must match the page (the page says so).
REL, ABS = 1e-3, 1e-2
NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


# ------------------------------------------------------------------ the build
@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("manual")
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q",
                           "-b", "html", str(MANUAL), str(out)],
                          capture_output=True, text=True, cwd=tmp_path_factory.getbasetemp(),
                          timeout=600)
    assert done.returncode == 0, f"sphinx-build failed:\n{done.stdout}\n{done.stderr}"
    return out


def test_the_manual_builds_without_a_warning_and_has_its_pages(built):
    for page in PAGES:
        html = built / f"{page}.html"
        assert html.is_file() and html.stat().st_size > 2000, page
    index = (built / "index.html").read_text(encoding="utf-8")
    for page in PAGES[1:]:
        assert f'href="{page}.html"' in index, page


def _text(html: str) -> str:
    """The words of a page: its block tags a space, its inline tags removed,
    its spaces collapsed."""
    import html as entities
    html = re.sub(r"</?(?:p|td|th|tr|div|dt|dd|li|h\d|table|thead|tbody|br)\b[^>]*>", " ", html)
    return " ".join(entities.unescape(re.sub(r"<[^>]+>", "", html)).split())


def _summary(obj) -> str:
    """The first line of ``obj``'s docstring as a page shows it."""
    line = obj.__doc__.strip().splitlines()[0].replace("``", "")
    line = re.sub(r":(?:func|meth):`~?([^`]+)`", r"\1()", line)
    return re.sub(r":\w+:`~?([^`]+)`", r"\1", line)


def _ids(html: str) -> set[str]:
    return set(re.findall(r'<dt class="sig sig-object py" id="([^"]+)"', html))


def test_the_contract_page_documents_the_toolkit_from_its_docstrings(built):
    html = (built / "contract.html").read_text(encoding="utf-8")
    ids = _ids(html)
    for name in ("mol.solve", "mol.SemiDiscreteSystem", "mol.Grid2D", "mol.Grid2D.index",
                 "mol.Solution", "mol.SolverStats", "mol.SparsityPattern", "mol.SolverFailure"):
        assert name in ids, name
    import mol
    text = _text(html)
    for obj in (mol.solve, mol.Grid2D, mol.Solution, mol.SparsityPattern):
        assert _summary(obj) in text, obj                 # rendered from the docstrings
    assert "Parameters" in text and "Attributes" in text   # their numpydoc sections
    for words in ("on_output(t, u, observables) -> bool", "on_step(t)", "algebraic_mask",
                  "stencil_width", "u[k * ny + i]", "shape (pattern.nnz,)"):
        assert words in text, words
    assert "mol.SemiDiscreteSystem.rhs" in ids


def test_the_granular_page_documents_every_public_name(built):
    import problems.granular as granular
    ids = _ids((built / "granular.html").read_text(encoding="utf-8"))
    missing = [n for n in granular.__all__ if f"problems.granular.{n}" not in ids]
    assert missing == []
    for member in ("problems.granular.ChannelParams", "problems.granular.RunResult.to_xarray"):
        assert member in ids, member
    text = _text((built / "granular.html").read_text(encoding="utf-8"))
    for obj in (granular.run, granular.RunConfig, granular.ChannelParams):
        assert _summary(obj) in text, obj


def test_the_solve_ivp_page_compares_in_a_table(built):
    html = (built / "solve_ivp.html").read_text(encoding="utf-8")
    table = _text(html[html.index("<table"):html.rindex("</table>")])
    assert table.startswith("scipy.integrate.solve_ivp mol.solve")
    for words in ("rtol, atol defaults 1e-3 and 1e-6", "defaults 1e-6 and 1e-10", "t_eval",
                  "method \"RK45\"", "\"scipy-bdf\"", "\"cvode\"", "events events=",
                  "observers=", "y, shape (n, m)", "fields, shape (m, n)", "mol.UnknownOptionError"):
        assert words in table, words


# ------------------------------------------------------------------ the tutorial
def blocks(text: str) -> list[tuple[str, str]]:
    """``(language, code)`` of every ``code-block`` of a reStructuredText page,
    the code dedented, in page order."""
    out, lines = [], text.splitlines()
    i = 0
    while i < len(lines):
        found = re.match(r"^\.\. code-block:: (\w+)\s*$", lines[i])
        i += 1
        if not found:
            continue
        body = []
        while i < len(lines) and (not lines[i].strip() or lines[i].startswith("   ")):
            body.append(lines[i])
            i += 1
        indent = min(len(l) - len(l.lstrip()) for l in body if l.strip())
        out.append((found.group(1), "\n".join(l[indent:] for l in body).strip("\n")))
    return out


def pairs(text: str) -> list[tuple[str, str]]:
    """``(code, expected output)`` of every Python block: the text block
    right after it, '' when a Python block follows it or it is last."""
    found, out = blocks(text), []
    for n, (lang, code) in enumerate(found):
        if lang == "python":
            after = found[n + 1] if n + 1 < len(found) else ("", "")
            out.append((code, after[1] if after[0] == "text" else ""))
    return out


def agree(printed: str, shown: str) -> str | None:
    """Why ``printed`` is not what the page ``shown`` (None when it is): the
    same words, each number within REL or ABS."""
    a, b = printed.strip().splitlines(), shown.strip().splitlines()
    if len(a) != len(b):
        return f"{len(a)} lines printed, {len(b)} shown"
    for got, want in zip(a, b):
        if NUMBER.sub("#", got).split() != NUMBER.sub("#", want).split():
            return f"printed {got!r}, shown {want!r}"
        for x, y in zip(NUMBER.findall(got), NUMBER.findall(want)):
            if not math.isclose(float(x), float(y), rel_tol=REL, abs_tol=ABS):
                return f"printed {got!r}, shown {want!r}: {x} is not {y}"
    return None


def test_agree_compares_words_and_numbers():
    assert agree("rate 19.69865 (6, 400)", "rate 19.699 (6, 400)") is None
    assert agree("rate 19.8", "rate 19.699") is not None            # 0.5 % off
    assert agree("spread 0.004", "spread 0.00") is None              # within ABS
    assert agree("status 1", "status 0") is not None
    assert agree("stopped by an observer", "reached the final time") is not None
    assert agree("one\ntwo", "one") is not None


def test_the_tutorial_has_code_and_what_it_prints():
    found = pairs(TUTORIAL.read_text(encoding="utf-8"))
    assert len(found) >= 8
    assert sum(bool(shown) for _, shown in found) >= 6


def run_page(page: Path) -> dict:
    """Run every Python block of ``page`` in order in one namespace, each
    printing what the text block after it shows; returns the namespace."""
    namespace: dict = {"__name__": page.stem}
    for n, (code, shown) in enumerate(pairs(page.read_text(encoding="utf-8")), 1):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, f"{page.name} block {n}", "exec"), namespace)
        why = agree(out.getvalue(), shown)
        assert why is None, f"{page.name} block {n}: {why}\n--- printed\n{out.getvalue()}"
    return namespace


@pytest.fixture(scope="module")
def tutorial() -> dict:
    """The namespace after every block of the tutorial ran."""
    return run_page(TUTORIAL)


def test_the_granular_example_prints_what_the_page_shows():
    done = run_page(MANUAL / "granular.rst")
    assert done["sol"].success and done["sol"].t[-1] == 20.0


def test_the_solve_ivp_example_prints_what_the_page_shows():
    done = run_page(MANUAL / "solve_ivp.rst")
    ref, sol = done["ref"], done["sol"]
    assert ref.y.shape == (3, 5) and sol.fields.shape == (5, 3)
    assert np.allclose(ref.y, sol.fields.T, rtol=1e-6, atol=1e-12)


def test_the_heat_equation_decays_at_its_analytic_rate(tutorial):
    """The mode decays as exp(-rate t): the semi-discrete rate to 1e-6, the
    PDE's 2 k pi^2 within the grid's error (pi h)^2 / 12."""
    heat, h = tutorial["heat"], tutorial["h"]
    rate, semi, exact = tutorial["rate"], tutorial["semi_discrete"], tutorial["exact"]
    assert exact == pytest.approx(2 * heat.k * np.pi ** 2)
    assert abs(rate - semi) < 1e-6 * semi
    assert 0 < (exact - rate) / exact < 1.1 * (np.pi * h) ** 2 / 12


def test_the_front_moves_at_nearly_the_kpp_speed_and_flattens(tutorial):
    speed, front, sol = tutorial["speed"], tutorial["front"], tutorial["sol"]
    assert 1.85 < speed < 2.0                       # below 2 sqrt(D r), close to 2 - 3/(2t)
    assert sol.status == 1 and sol.success and sol.t[-1] == front.t[-1]
    assert np.ptp(front.position[-1]) < 0.01 * np.ptp(front.position[0])
    assert front.position[-1].min() > front.stop_at > front.position[-2].min()


def _conf():
    """The manual's conf.py as a module (its warning filter lasts for the
    test that loads it: pytest restores the filters after each test)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("manual_conf", MANUAL / "conf.py")
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    return conf


def test_a_section_numpydoc_would_drop_fails_the_build():
    """numpydoc drops an unknown section with a Python warning, which -W does
    not see: the configuration makes it an error."""
    from numpydoc.docscrape import NumpyDocString
    _conf()
    NumpyDocString("Summary.\n\nParameters\n----------\nx : int\n    A number.\n")
    with pytest.raises(UserWarning, match="Unknown section"):
        NumpyDocString("Summary.\n\nHow it works\n------------\nText.\n")


def test_a_public_name_the_page_leaves_out_is_still_documented():
    """``.. granular-rest::`` becomes a directive for every name of
    ``problems.granular.__all__`` the page does not document by hand."""
    import problems.granular as granular
    conf = _conf()
    source = [".. autofunction:: problems.granular.run\n\n"
              ".. autoclass:: problems.granular.RunResult(params, system)\n\n"
              ".. autoclass:: problems.granular.RunConfig.of\n\n.. granular-rest::\n"]
    conf._public_rest(None, "granular", source)
    assert source[0].count(":: problems.granular.run") == 1
    assert source[0].count(":: problems.granular.RunResult") == 1     # given a signature
    assert ".. autoclass:: problems.granular.RunConfig\n" in source[0]   # a member is not it
    for name in granular.__all__:
        assert re.search(rf":: problems\.granular\.{name}[\n(]", source[0]), name
    assert ".. autoexception:: problems.granular.InputError" in source[0]
    assert ".. autoclass:: problems.granular.RunConfig" in source[0]
    untouched = [".. granular-rest::\n"]
    conf._public_rest(None, "tutorial", untouched)
    assert untouched == [".. granular-rest::\n"]


def test_every_page_with_code_is_run_by_these_tests():
    with_code = {p.stem for p in MANUAL.glob("*.rst")
                 if any(lang == "python" for lang, _ in blocks(p.read_text(encoding="utf-8")))}
    assert with_code == {"tutorial", "solve_ivp", "granular"}
