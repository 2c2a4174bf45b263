"""Which code wrote an output: the package version and, when the package is
run from a git checkout, the commit (``None`` otherwise; never an error);
and the line every generated table and report starts from (when it was
made, by which version, on what class of machine, by which command)."""
from __future__ import annotations

import datetime as _dt
import functools
import os
import platform
import subprocess
from pathlib import Path

#: The distribution name of the package.
DISTRIBUTION = "granular-mol"


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown"


@functools.lru_cache(maxsize=1)
def git_commit() -> str | None:
    """``git rev-parse HEAD`` of the checkout this package is imported from,
    or ``None``: no git, not a checkout, or a checkout of something else (an
    installed copy inside another project's repository is not this code)."""
    here = Path(__file__).resolve()
    try:
        done = subprocess.run(["git", "rev-parse", "--show-toplevel", "HEAD"], cwd=here.parent,
                              capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    lines = done.stdout.split()
    if done.returncode != 0 or len(lines) != 2:
        return None
    top, commit = lines
    try:
        ours = (Path(top) / "problems" / "granular" / "app" / here.name).resolve() == here
    except OSError:
        return None
    return commit if ours and len(commit) == 40 else None


def provenance() -> dict:
    """``{"version": ..., "git_commit": ...}`` (the commit may be ``None``)."""
    return {"version": package_version(), "git_commit": git_commit()}


def machine_class() -> str:
    """``"2-core x86_64 Linux"``: cores, architecture and system, the figures
    that set how a timing compares with another machine's."""
    return f"{os.cpu_count() or '?'}-core {platform.machine() or '?'} {platform.system() or '?'}"


def generated_by(command) -> str:
    """``Generated 2026-12-17 (UTC) by granular-mol 0.4.0 on a 2-core x86_64
    Linux machine: `granular-flow ...`.`` for ``command`` (a list of
    arguments or one string)."""
    from ... import __version__

    text = command if isinstance(command, str) else " ".join(str(c) for c in command)
    today = _dt.datetime.now(_dt.timezone.utc).date().isoformat()
    return (f"Generated {today} (UTC) by granular-mol {__version__} on a {machine_class()} "
            f"machine: `{text}`.")
