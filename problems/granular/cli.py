"""``python -m problems.granular.cli``: the command line of
:mod:`problems.granular.app.cli`, under its first name."""
from __future__ import annotations

import sys

from .app.cli import PAPER_ANGLES, InputError, build_parser, check_inputs, main

__all__ = ["PAPER_ANGLES", "InputError", "build_parser", "check_inputs", "main"]

if __name__ == "__main__":  # pragma: no cover
    from .entry import entry

    sys.exit(entry())
