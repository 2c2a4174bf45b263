"""Files written whole or not at all: into a temporary name beside the
target, then one rename, so that a reader (or a run stopped half way) sees
the old file or the complete new one, never a part."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable


def replace_atomically(path: Path, write: Callable[[Path], None], tmp: Path | None = None) -> None:
    """``write(tmp)`` then rename ``tmp`` onto ``path`` (``tmp`` default:
    ``.<name>.tmp`` in the same folder, so the rename stays on one file
    system)."""
    # absolute: a writer that resolves a relative path its own way (xarray
    # expands "~") still gets the one folder meant
    path = Path(os.path.abspath(path))
    tmp = path.with_name(f".{path.name}.tmp") if tmp is None else Path(os.path.abspath(tmp))
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        # the temporary is this call's own; a failed write leaves no trace
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_text_atomically(path: Path, text: str, tmp: Path | None = None) -> None:
    replace_atomically(path, lambda p: p.write_text(text), tmp)
