"""One version for the distribution, both packages and the command line."""
from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import mol
import problems
import problems.granular

ROOT = Path(__file__).resolve().parents[1]


def test_one_version_everywhere():
    assert re.fullmatch(r"\d+\.\d+\.\d+", mol.__version__)
    assert mol.__version__ == problems.__version__ == problems.granular.__version__
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "problems.__version__"}
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert f"## {mol.__version__} " in changelog        # the current version has its entry


def test_the_command_says_its_version():
    out = subprocess.run([sys.executable, "-m", "problems.granular.cli", "--version"],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == f"granular-flow {mol.__version__}"
