"""docs/toolkit.md as a reader runs it: every ``python`` code block, in order
in one namespace, and what it prints equal to the ``text`` block that follows
it (a block with no ``text`` block after it must print nothing)."""
from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "toolkit.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```$", re.M | re.S)


def blocks(text: str) -> list[tuple[str, str | None]]:
    """``(code, expected output or None)`` for every ``python`` block."""
    found = [(m.group(1), m.group(2)) for m in FENCE.finditer(text)]
    out = []
    for j, (lang, body) in enumerate(found):
        if lang == "python":
            after = found[j + 1] if j + 1 < len(found) else None
            out.append((body, after[1] if after and after[0] == "text" else None))
        elif lang not in ("text",):
            raise AssertionError(f"docs/toolkit.md: a {lang or 'plain'} code block cannot be run")
    return out


def test_the_extractor_finds_code_and_output():
    doc = "a\n```python\nprint(1)\n```\n\n```text\n1\n```\n```python\nx = 2\n```\n"
    assert blocks(doc) == [("print(1)\n", "1\n"), ("x = 2\n", None)]


def test_every_block_of_the_toolkit_page_runs_and_prints_what_it_says():
    found = blocks(DOC.read_text())
    assert len(found) >= 8
    namespace: dict = {"__name__": "toolkit_doc"}
    for number, (code, expected) in enumerate(found, 1):
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(code, f"docs/toolkit.md block {number}", "exec"), namespace)
        lines = [line.rstrip() for line in printed.getvalue().splitlines()]
        want = [line.rstrip() for line in (expected or "").splitlines()]
        assert lines == want, f"block {number} printed:\n" + "\n".join(lines)
