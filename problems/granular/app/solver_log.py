"""The solver libraries' own messages (SUNDIALS' ``[IDAHandleFailure, ...]``
lines, PETSc's warnings, anything C code prints) go to ``solver.log`` in the
command's output folder, never to standard output, which carries the
command's own results (docs/cli.md, "Outputs").

The file is appended to, and it is created only when a library prints: a
run whose solvers stay quiet leaves none.  When a command ends with lines in
a log it says once on stderr how many went where.  Output a user asked a
library for (PETSc's monitors and viewers given through ``--petsc`` or a
``petsc:OPTIONS`` method) is not diverted: it is the answer asked for.
Under ``mpiexec`` only rank 0 writes a log; the other ranks' library output
goes to the null device.  A command without an output folder logs into a
temporary file and names it."""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from mol.backends.petsc_options import asks_for_output
from mol.library_output import LibraryOutput

from . import ranks
from .output_folder import LOG_NAME


def petsc_of_methods(specs) -> list[str]:
    """The PETSc options strings in ``petsc:OPTIONS`` method specs."""
    return [spec.partition(":")[2] for spec in specs or () if spec.startswith("petsc:")]


class SolverLog:
    """Divert the libraries' messages into ``folder / solver.log`` while the
    block runs (``folder`` ``None``: a temporary log).  ``petsc``: the PETSc
    options strings the command passes on (when one asks for printed output
    nothing is diverted).  ``say``: report the lines logged on stderr at the
    end; :attr:`lines` and :attr:`path` tell them otherwise.  ``replace``
    (``--overwrite``): a ``solver.log`` already in the folder is one of the
    command's own files and is replaced, not appended to."""

    def __init__(self, folder, *, petsc=(), say: bool = True, replace: bool = False) -> None:
        self.asked = any(asks_for_output(p) for p in petsc if p)
        self.say = say and ranks.is_writer()
        self.temporary = False
        if not ranks.is_writer():
            self.path = Path(os.devnull)
        elif folder is None:
            fd, name = tempfile.mkstemp(prefix="granular-flow-", suffix=f"-{LOG_NAME}")
            os.close(fd)
            os.unlink(name)                 # LibraryOutput creates it, and removes it if empty
            self.path, self.temporary = Path(name), True
        else:
            self.path = Path(folder) / LOG_NAME
            if replace and (self.path.is_symlink() or self.path.is_file()):
                self.path.unlink()
        self._out = LibraryOutput(self.path, enabled=not self.asked)
        self.lines = 0

    def __enter__(self) -> "SolverLog":
        self._out.__enter__()
        return self

    def __exit__(self, *exc) -> bool:
        self._out.__exit__(*exc)
        self.lines = self._out.lines if self.path != Path(os.devnull) else 0
        if self.say and self.lines:
            print(f"granular-flow: {lines_in(self.lines, self.path)}"
                  f"{' (this command has no output folder)' if self.temporary else ''}",
                  file=sys.stderr, flush=True)
        return False


def lines_in(lines: int, path) -> str:
    """``"2 lines of solver messages in r/solver.log"``."""
    return f"{lines} line{'s' * (lines != 1)} of solver messages in {path}"
