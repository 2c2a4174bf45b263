"""What compiled libraries print, into a log file instead of the terminal.

Solver libraries write their diagnostics straight to the process's standard
output: C code through ``printf`` or ``write(1, ...)`` (file descriptor 1),
and the compiled wrappers of some libraries (scikit-sundae's SUNDIALS error
handler) through Python's ``print`` while the library runs.  Either way it
lands in the middle of a program's own output, which other programs parse.

:class:`LibraryOutput` diverts both into a log file for the duration of a
block:

* file descriptor 1 (and, with ``stderr=True``, file descriptor 2) points at
  the log, so whatever C code writes there goes to the log; processes
  started inside the block inherit it;
* ``sys.stdout`` becomes a stream that writes to the original descriptor 1,
  so the program's own ``print`` still reaches the terminal, a pipe or a
  file as before; what is printed inside :func:`library_call` (the extent in
  which a library runs) goes to the log instead;
* at the end C's stdio buffers are flushed (``fflush(NULL)``) into the log,
  so no buffered library text comes out on the terminal later, and every
  descriptor and stream is put back, also on an exception, a
  KeyboardInterrupt or a signal's exception.  The signals that end a
  program politely (SIGINT, SIGTERM) are held back while descriptors are
  being swapped, so a swap is never left half done.

Standard error is not diverted by default: it carries the program's
progress and errors, and a library's fatal message there must stay
visible.

The log is opened for appending.  A log this block created and left empty
is removed again, so a quiet library leaves no file behind.
"""
from __future__ import annotations

import ctypes
import fcntl
import io
import os
import signal
import sys
import threading
from contextlib import contextmanager
from pathlib import Path

__all__ = ["LibraryOutput", "library_call", "flush_c_stdio"]

_state = threading.local()


@contextmanager
def library_call():
    """Mark a call into a compiled library: what is printed to ``sys.stdout``
    in this thread meanwhile is the library's (its wrapper's ``print``) and
    goes to the log of an enclosing :class:`LibraryOutput` (without one it is
    printed as usual)."""
    _state.depth = getattr(_state, "depth", 0) + 1
    try:
        yield
    finally:
        _state.depth -= 1


def _in_library() -> bool:
    return getattr(_state, "depth", 0) > 0


def flush_c_stdio() -> None:
    """Flush every C stdio stream (``fflush(NULL)``), so that text a library
    buffered goes where its descriptor points now."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):       # no C library to ask: nothing buffered there
        pass


def _high_dup(fd: int) -> int | None:
    """A close-on-exec copy of ``fd`` numbered 3 or higher (never one of the
    standard descriptors, which are being swapped); ``None`` if ``fd`` is
    closed or invalid."""
    try:
        return fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 3)
    except OSError:
        return None


def _fileno(stream) -> int | None:
    try:
        return stream.fileno()
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return None


class _Router(io.TextIOBase):
    """``sys.stdout`` while diverted: text goes to ``terminal`` (the original
    stream, or a stream on the saved descriptor 1), or to the log while a
    library runs (:func:`library_call`)."""

    def __init__(self, terminal, saved_fd: int | None, owner: "LibraryOutput") -> None:
        super().__init__()
        self._terminal = terminal
        self._saved_fd = saved_fd
        self._owner = owner

    def write(self, text: str) -> int:
        if _in_library():
            self._owner._write_log(text)
        elif self._terminal is not None:
            self._terminal.write(text)
        return len(text)

    def flush(self) -> None:
        if self._terminal is not None:
            self._terminal.flush()

    def isatty(self) -> bool:
        return self._terminal is not None and self._terminal.isatty()

    def fileno(self) -> int:
        if self._saved_fd is None:
            raise io.UnsupportedOperation("fileno")
        return self._saved_fd

    def writable(self) -> bool:
        return True

    @property
    def encoding(self):
        return getattr(self._terminal, "encoding", "utf-8")

    @property
    def errors(self):
        return getattr(self._terminal, "errors", "strict")


_HELD = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def _signals_held():
    """SIGINT and SIGTERM wait (they are delivered right after) while the
    descriptors are swapped."""
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
    except (AttributeError, OSError, ValueError):
        old = None
    try:
        yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


class LibraryOutput:
    """Divert what libraries print into ``log`` (a path, appended to) while
    the block runs; see the module docstring.  After the block
    :attr:`lines` is the number of non-blank lines that went to the log and
    :attr:`written` whether the log holds any of this block's text.

    ``stderr``: divert file descriptor 2 as well (Python's ``sys.stderr``
    keeps its destination).  ``enabled=False``: divert nothing (for output a
    user asked a library for)."""

    def __init__(self, log, *, stderr: bool = False, enabled: bool = True) -> None:
        self.path = Path(log)
        self.fds = (1, 2) if stderr else (1,)
        self.enabled = enabled
        self.lines = 0
        self.written = False
        self._log_fd: int | None = None
        self._created = False
        self._start = 0
        self._saved: dict[int, int | None] = {}
        self._streams: dict[str, object] = {}
        self._own_streams: list = []

    # ------------------------------------------------------------ entering
    def __enter__(self) -> "LibraryOutput":
        if not self.enabled:
            return self
        with _signals_held():
            self._open_log()
            try:
                self._divert()
            except BaseException:
                self._restore()
                raise
        return self

    def _open_log(self) -> None:
        flags = os.O_RDWR | os.O_APPEND | os.O_CLOEXEC | getattr(os, "O_NOFOLLOW", 0)
        try:
            fd = os.open(self.path, flags | os.O_CREAT | os.O_EXCL, 0o644)
            self._created = True
        except FileExistsError:
            fd = os.open(self.path, flags)
        if fd < 3:              # a standard descriptor was closed: keep the log off it
            high = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 3)
            os.close(fd)
            fd = high
        self._log_fd = fd
        self._start = os.fstat(fd).st_size

    def _divert(self) -> None:
        for name in ("stdout", "stderr"):
            stream = getattr(sys, name)
            if stream is not None:
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
        flush_c_stdio()
        for fd in self.fds:
            self._saved[fd] = _high_dup(fd)
        for fd in self.fds:
            os.dup2(self._log_fd, fd)
        for fd, name in ((1, "stdout"), (2, "stderr")):
            if fd in self.fds:
                self._streams[name] = getattr(sys, name)
                setattr(sys, name, self._rebound(name, fd))

    def _rebound(self, name: str, fd: int):
        """The stream that stands for ``sys.<name>`` while ``fd`` is the log:
        the same stream when it does not write to ``fd`` (a test's capture,
        an earlier diversion), else a like stream on the saved descriptor."""
        stream = self._streams[name]
        saved = self._saved[fd]
        terminal = stream
        if stream is not None and _fileno(stream) == fd:
            terminal = None
            if saved is not None:
                terminal = io.TextIOWrapper(
                    io.FileIO(saved, "w", closefd=False),
                    encoding=getattr(stream, "encoding", None) or "utf-8",
                    errors=getattr(stream, "errors", None) or "strict",
                    line_buffering=bool(getattr(stream, "line_buffering", True)),
                    write_through=True)
                self._own_streams.append(terminal)
        if name == "stdout":
            return _Router(terminal, saved, self)
        if terminal is None:
            terminal = open(os.devnull, "w")
            self._own_streams.append(terminal)
        return terminal

    def _write_log(self, text: str) -> None:
        if self._log_fd is None or not text:
            return
        flush_c_stdio()                    # the library's C text first, in order
        data = text.encode("utf-8", "replace")
        while data:
            data = data[os.write(self._log_fd, data):]

    # ------------------------------------------------------------- leaving
    def __exit__(self, *exc) -> bool:
        if self.enabled:
            with _signals_held():
                self._restore()
        return False

    def _restore(self) -> None:
        for name in ("stdout", "stderr"):
            stream = getattr(sys, name)
            try:
                if stream is not None:
                    stream.flush()
            except (OSError, ValueError):
                pass
        flush_c_stdio()
        for name, stream in self._streams.items():
            setattr(sys, name, stream)
        self._streams = {}
        for stream in self._own_streams:
            try:
                stream.close()              # never the saved descriptor (closefd=False)
            except (OSError, ValueError):
                pass
        self._own_streams = []
        for fd, saved in self._saved.items():
            if saved is None:
                try:
                    os.close(fd)            # it was closed before: closed again
                except OSError:
                    pass
            else:
                os.dup2(saved, fd)
                os.close(saved)
        self._saved = {}
        self._close_log()

    def _close_log(self) -> None:
        fd, self._log_fd = self._log_fd, None
        if fd is None:
            return
        try:
            size = os.fstat(fd).st_size
            new = os.pread(fd, size - self._start, self._start) if size > self._start else b""
        finally:
            os.close(fd)
        self.written = bool(new)
        self.lines = sum(1 for line in new.splitlines() if line.strip())
        if self._created and size == 0:
            try:
                self.path.unlink()          # created by this block and left empty
            except OSError:
                pass
