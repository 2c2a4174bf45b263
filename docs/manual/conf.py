"""Sphinx configuration of the reference manual (docs/manual).

Built by ``python -m sphinx -W -b html docs/manual build/manual`` from the
repository root: the packages are imported from the tree this file is in,
and any warning fails the build (``-W``)."""
from __future__ import annotations

import re
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import mol  # noqa: E402

project = "granular-mol"
author = "The granular-mol authors"
copyright = "the granular-mol authors, BSD-3-Clause"
version = release = mol.__version__

# The docstrings are numpydoc's (Parameters, Returns, Raises, Attributes).
# numpydoc drops a section it does not know with a Python warning, which
# -W does not see: such a warning stops the build here instead.
extensions = ["sphinx.ext.autodoc", "numpydoc"]
numpydoc_show_class_members = False     # the pages list the members they document
numpydoc_class_members_toctree = False
warnings.filterwarnings("error", category=UserWarning,
                        message=r"(Unknown section|The section .* appears twice)")
autodoc_member_order = "bysource"
autodoc_typehints = "signature"

exclude_patterns = ["_build"]
html_theme = "alabaster"
html_static_path: list[str] = []
html_show_sourcelink = False


# ``.. granular-rest::`` in granular.rst stands for every name of
# ``problems.granular.__all__`` that the page does not document by hand, so
# that a name added to the API is in the manual without an edit here.
def _public_rest(app, docname, source):
    if docname != "granular" or ".. granular-rest::" not in source[0]:
        return
    import inspect

    import problems.granular as granular

    lines = []
    for name in granular.__all__:
        target = f"problems.granular.{name}"
        if re.search(rf"^\.\. auto\w+:: {re.escape(target)}\b(?!\.)", source[0], re.M):
            continue                        # on the page already (with or without a signature)
        obj = getattr(granular, name)
        kind = ("autoexception" if inspect.isclass(obj) and issubclass(obj, BaseException)
                else "autoclass" if inspect.isclass(obj) else
                "autofunction" if callable(obj) else "autodata")
        if not lines:
            lines += ["Other names", "-----------", ""]
        lines += [f".. {kind}:: {target}", ""]
    source[0] = source[0].replace(".. granular-rest::", "\n".join(lines))


def setup(app):
    app.connect("source-read", _public_rest)
