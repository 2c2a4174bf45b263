"""The product speaks of itself: no word about how it was developed in any
tracked text file (code, comments, tests, README, docs, data)."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The words of a work log (a ticket, a sitting, the computer at hand), and
#: the phrases they make that speak of the development, not of the product.
TICKET, SITTING, HOST = "issue", "session", "machine"
FORBIDDEN = re.compile(rf"\b({TICKET}\s*#?\s*\d+|(in|until|since|of) {SITTING}\s*\d*|"
                       rf"{SITTING}\s+\d+|this {SITTING}|this {HOST}|the {TICKET}'s)\b",
                       re.IGNORECASE)
TEXT = (".py", ".md", ".rst", ".toml", ".json", ".csv", ".txt", ".cfg", ".sh")


def tracked_text_files():
    out = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=ROOT)
    if out.returncode != 0:                     # not a checkout: the files as they are
        return [p for p in ROOT.rglob("*") if p.suffix in TEXT and ".venv" not in p.parts]
    return [ROOT / f for f in out.stdout.split() if f.endswith(TEXT) or "." not in Path(f).name]


def test_no_development_words():
    found = []
    for path in tracked_text_files():
        if path == Path(__file__).resolve() or not path.is_file():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if FORBIDDEN.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert not found, "\n".join(found)


def test_the_check_finds_what_it_looks_for():
    assert FORBIDDEN.search(f"as measured in {SITTING} 5") and FORBIDDEN.search(f"see {TICKET} 9")
    assert FORBIDDEN.search(f"Measured on this {HOST}")
    assert not FORBIDDEN.search("start_new_session=True") and not FORBIDDEN.search(
        '@pytest.fixture(scope="session")')
