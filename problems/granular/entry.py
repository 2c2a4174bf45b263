"""The ``granular-flow`` program: :func:`~problems.granular.cli.main` with
every error turned into a message and an exit status (docs/cli.md "Exit
status"); ``--debug`` shows the traceback instead."""
from __future__ import annotations

import signal
import sys
import threading

from .errors import InputError


class _Terminated(BaseException):
    """SIGTERM (or SIGHUP, or another signal that would kill the process)
    outside a run's own handling: unwinds like Ctrl-C."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(signum)
        self.signum = signum


#: The signals that end every command as SIGTERM does (a run, a sweep and
#: the long commands handle their own while they work).
_TERMINATING = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1",
                                                        "SIGUSR2", "SIGXCPU")
                     if hasattr(signal, name))


#: Set once SIGTERM came: an exception raised inside compiled code (the solver
#: library calling back into Python) reaches Python as a SystemError wrapping
#: it, which still means "terminated".
_SIGTERM_RECEIVED = []
#: Set once a signal unwound the command outside a run's own handling.
_UNWOUND = []


class Interrupted(KeyboardInterrupt):
    """Ctrl-C outside a run's own handling.  A subclass, not KeyboardInterrupt
    itself: CPython remembers a bare KeyboardInterrupt that leaves code run by
    ``exec`` (dataclasses build their methods that way, so any import can be
    inside one) and then ends ``python -m`` with SIGINT instead of the exit
    status the program chose, even when the program caught it."""

    signum = signal.SIGINT


#: Set once Ctrl-C reached the program's own handler.
_SIGINT_RECEIVED = []


def _interrupted(signum, frame) -> None:
    _SIGINT_RECEIVED.append(signum)
    raise Interrupted()


def _terminated(signum, frame) -> None:
    _SIGTERM_RECEIVED.append(signum)
    raise _Terminated(signum)


def _terminated_words(signum: int) -> str:
    return f"granular-flow: terminated ({signal.Signals(signum).name})"


#: BLAS threads of the program (and of its sweep, fit and ensemble workers,
#: which inherit the environment), unless the caller's environment sets
#: OPENBLAS_NUM_THREADS.  A run is one process on one core; OpenBLAS's
#: threads only compete with it and with the other runs: LAPACK's band LU
#: of 15,040 unknowns (bandwidth 66) took 38 ms of CPU and 23 ms of wall
#: time on its threads against 17 and 17 ms on one (docs/performance.md).
BLAS_THREADS = "1"


def _reader_gone() -> bool:
    """Whether the standard output is a pipe whose reader has closed it."""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):
        return False


def _discard_stdout() -> None:
    """The standard output sent to the null device, so that nothing left in
    its buffer fails again on the way out."""
    import os

    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (AttributeError, OSError, ValueError):
        pass


def _said_os_error(debug: bool) -> int:
    """The message of the OSError being handled, status 2 (``--debug``: raised)."""
    exc = sys.exc_info()[1]
    if debug:
        raise exc
    where = f" ({exc.filename})" if exc.filename else ""
    print(f"granular-flow: {exc.strerror or exc}{where} (--debug shows the traceback)",
          file=sys.stderr)
    return 2


def program() -> None:
    """The ``granular-flow`` command (and ``python -m problems.granular.cli``):
    :func:`entry`, then the process ends with its status.

    Every file of the command is closed by then, so the interpreter's
    teardown of its modules (numpy, scipy, xarray: 0.1-0.3 s on a 2-core
    machine, longer than some commands' own work) is skipped: the exit
    handlers run and the standard streams are flushed, then the process
    ends (with status 2 if what it printed could not be written: a full
    disk).  Under MPI (mpi4py finalises MPI in that teardown) or with a
    thread still working (the teardown would wait for it; a daemon thread,
    such as tqdm's monitor, it would not) the interpreter ends as usual."""
    import atexit
    import errno
    import os

    status = entry()
    # a daemon thread (tqdm's monitor) is not waited for by the interpreter either
    working = [t for t in threading.enumerate()
               if t is not threading.main_thread() and not t.daemon and t.is_alive()]
    if "mpi4py" in sys.modules or working:
        sys.exit(status)
    status = status if isinstance(status, int) else 1
    for s in _TERMINATING + (signal.SIGINT,):
        # the command has ended with its status: a signal now changes nothing
        signal.signal(s, signal.SIG_IGN)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except ValueError:                  # closed: nothing more can be said
            pass
        except OSError as exc:
            if exc.errno == errno.EPIPE or status != 0:
                # a closed pipe (nobody reads any more), or a command that
                # failed already and said why (its output may be what failed)
                continue
            # what the command printed is lost (a full disk): not a success
            # (exit status 2, as for any disk error)
            try:
                print(f"granular-flow: {exc.strerror or exc} (standard "
                      f"{'output' if stream is sys.stdout else 'error'})", file=sys.stderr,
                      flush=True)
            except (OSError, ValueError):
                pass
            status = 2
    os._exit(status)


def entry(argv=None) -> int:
    """:func:`_entry`; under ``mpiexec -n N`` the ranks then agree on the
    exit status (:mod:`.app.ranks`), and only rank 0 speaks."""
    import os

    # before numpy is imported, which reads it once
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)
    from .app import ranks

    ranks.quiet_other_ranks()
    try:
        status = _entry(argv)
    except SystemExit as exc:           # argparse: usage errors, --help, --version
        status = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except ranks.RanksStopped as exc:
        return exc.status
    # a signal outside the solve may have left the other ranks in another
    # collective call: a bounded wait for them (ranks.agree)
    return ranks.agree(status, within=ranks.AGREE_WITHIN_S if _UNWOUND else None)


def _entry(argv=None) -> int:
    """The ``granular-flow`` program: :func:`main` with every error turned
    into a message and an exit status instead of a traceback (``--debug``
    shows it).  Exit 2 for input and environment (no memory, a disk error,
    a value out of range found late), 3 for an error of the program itself;
    1 stays the integration that failed."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv == ["--version"]:
        # answered before the command line's modules are imported (numpy,
        # scipy: 0.6 s), in the words of the parser's own --version
        from problems import __version__

        try:
            print(f"granular-flow {__version__}", flush=True)
        except OSError as exc:              # standard output that cannot be written
            print(f"granular-flow: {exc.strerror or exc} (standard output)", file=sys.stderr)
            return 2
        return 0
    if threading.current_thread() is threading.main_thread():
        # SIGTERM (and SIGHUP, ...) ends every command as Ctrl-C does, so that its folder's lock
        # and staging are cleaned up on the way out (run and sweep install
        # their own handlers, which stop at the next output time instead)
        for s in _TERMINATING:
            signal.signal(s, _terminated)
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, _interrupted)
    try:
        from .app.figure_process import ahead, take_ahead
        from .app.ranks import mpi_launch

        # started before the program's imports, which matplotlib's then overlaps
        figure_process = ahead(argv, mpi_launch()[1])
    except _Terminated as exc:
        # nothing started yet (a figure process started just before ends at
        # the end of its input, when this process has gone)
        print(_terminated_words(exc.signum), file=sys.stderr)
        return 128 + int(exc.signum)
    except KeyboardInterrupt:
        print("granular-flow: interrupted", file=sys.stderr)
        return 130
    try:
        return _commands(argv)
    finally:
        if figure_process is not None:          # stopped however the command ended
            take_ahead()
            figure_process.close()


def _commands(argv: list[str]) -> int:
    """:func:`_entry` once its signals are set and the figure process, if
    any, is started."""
    try:
        import mol

        from .app.ranks import RanksStopped
        from .cli import main
        from .model.params import ParameterError
    except _Terminated as exc:              # during the imports: nothing started yet
        print(_terminated_words(exc.signum), file=sys.stderr)
        return 128 + int(exc.signum)
    except KeyboardInterrupt:
        print("granular-flow: interrupted", file=sys.stderr)
        return 130
    except ImportError:
        # a signal inside a compiled module's own import (numpy's) comes out
        # as an ImportError of that module: the signal's, not a broken install
        if _SIGTERM_RECEIVED:
            print(_terminated_words(_SIGTERM_RECEIVED[0]), file=sys.stderr)
            return 128 + int(_SIGTERM_RECEIVED[0])
        if _SIGINT_RECEIVED:
            print("granular-flow: interrupted", file=sys.stderr)
            return 130
        raise

    debug = "--debug" in argv

    try:
        return main(argv)
    except RanksStopped:
        raise
    except _Terminated as exc:
        _UNWOUND.append(exc.signum)
        print(_terminated_words(exc.signum), file=sys.stderr)
        return 128 + int(exc.signum)
    except KeyboardInterrupt:
        _UNWOUND.append(signal.SIGINT)
        print("granular-flow: interrupted", file=sys.stderr)
        return 130
    except (MemoryError, OverflowError) as exc:
        if debug:
            raise
        print(f"granular-flow: the run is too large for the memory available ({type(exc).__name__}"
              f"{': ' + str(exc) if str(exc) else ''}); allowed a smaller grid, depth or "
              f"width (--debug shows the traceback)", file=sys.stderr)
        return 2
    except BrokenPipeError:
        if debug or not _reader_gone():         # another pipe: said as any disk error
            return _said_os_error(debug)
        # nobody reads the standard output any more (``| head``): the command
        # ends silently, with the status of a program ended by SIGPIPE (its
        # work was cut short); one whose work was done keeps its own status
        # (:func:`program`)
        _discard_stdout()
        return 128 + int(signal.SIGPIPE)
    except OSError as exc:
        if debug:
            raise
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"granular-flow: {exc.strerror or exc}{where} (--debug shows the traceback)",
              file=sys.stderr)
        return 2
    except (InputError, mol.UnknownOptionError, ParameterError) as exc:
        if debug:
            raise
        print(f"granular-flow: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:     # noqa: BLE001 - the last word: a message, not a traceback
        if _SIGTERM_RECEIVED:
            _UNWOUND.append(_SIGTERM_RECEIVED[0])
            print(_terminated_words(_SIGTERM_RECEIVED[0]), file=sys.stderr)
            return 128 + int(_SIGTERM_RECEIVED[0])
        if debug:
            raise
        print(f"granular-flow: internal error: {type(exc).__name__}: {exc} (a bug; --debug "
              f"shows the traceback)", file=sys.stderr)
        return 3
