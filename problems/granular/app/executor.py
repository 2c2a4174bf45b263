"""Where many independent runs go: one :class:`concurrent.futures.Executor`
for ``sweep``, ``ensemble`` and ``fit``, chosen by an ``--executor`` spec.

``local`` / ``local:N``
    A process pool on this computer (``N`` processes; ``local`` alone takes
    ``--jobs``).  Processes are spawned, not forked: forking a process whose
    BLAS or SuperLU threads hold locks can deadlock the children.
``dask:ADDRESS``
    A running ``dask.distributed`` scheduler (``dask:tcp://host:8786``); the
    runs go to its workers through ``Client(ADDRESS).get_executor()``.  The
    main cluster path (docs/ensembles.md says why).
``mpi``
    ``mpi4py.futures.MPIPoolExecutor``, under ``mpiexec -n N python -m
    mpi4py.futures -m problems.granular.cli ...``: the N - 1 ranks other
    than the first are the workers.

:func:`run_all` hands a list of items to an executor and returns one
:class:`Outcome` per item, in input order.  A worker that dies during a
run (a process killed, a node lost) costs that run one attempt; it is
retried (``retries`` times, alone), then reported as failed with the
reason, and the other runs go on.  An exception that the function itself
raises is the run's own answer: reported, not retried."""
from __future__ import annotations

import concurrent.futures as cf
import math
import queue as queue_module
import re
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from ..errors import InputError

#: The forms of ``--executor``, as every refusal names them.
EXECUTOR_FORMS = ("local", "local:N (N >= 1 processes)", "dask:ADDRESS (a dask.distributed "
                  "scheduler, e.g. dask:tcp://host:8786)", "mpi (under mpiexec -n N python -m "
                  "mpi4py.futures)")
#: Exceptions (by class name, so that neither dask nor mpi4py need be
#: installed to recognise them) that mean the worker was lost, not that the
#: run failed: worth one more attempt.
LOST_WORKER = ("BrokenProcessPool", "BrokenExecutor", "KilledWorker", "CommClosedError",
               "WorkerLost", "BrokenPipeError", "EOFError")
#: How often (seconds) :func:`run_all` looks at its ``stop`` while no run ends.
POLL_S = 0.2


@dataclass(frozen=True)
class ExecutorSpec:
    """A parsed ``--executor``: ``kind`` (local, dask, mpi), ``workers``
    (local processes) and ``address`` (the dask scheduler)."""

    kind: str
    workers: int | None = None
    address: str | None = None

    def describe(self) -> str:
        if self.kind == "local":
            return f"local:{self.workers}"
        return f"dask:{self.address}" if self.kind == "dask" else "mpi"


def parse_executor(spec: str | None, jobs: int = 1, flag: str = "--executor") -> ExecutorSpec:
    """``spec`` as an :class:`ExecutorSpec` (``None``: a local pool of
    ``jobs``); an :class:`InputError` naming ``flag`` and the allowed forms
    on anything else."""
    allowed = f"allowed {', '.join(EXECUTOR_FORMS)}"
    if spec is None or spec.strip() == "local":
        if not (isinstance(jobs, int) and jobs >= 1):
            raise InputError(f"--jobs = {jobs!r} is invalid: allowed an integer >= 1")
        return ExecutorSpec("local", workers=jobs)
    text = spec.strip()
    kind, colon, rest = text.partition(":")
    if kind == "local" and colon:
        if not re.fullmatch(r"[1-9]\d*", rest):
            raise InputError(f"{flag} {spec!r}: the number of processes must be an integer "
                             f">= 1; {allowed}")
        return ExecutorSpec("local", workers=int(rest))
    if kind == "dask":
        if not rest or not re.fullmatch(r"([a-z+]+://)?[^\s/:]+(:\d+)?/?", rest):
            raise InputError(f"{flag} {spec!r}: a scheduler address is needed after dask: "
                             f"(tcp://host:8786); {allowed}")
        return ExecutorSpec("dask", address=rest)
    if kind == "mpi" and not colon:
        return ExecutorSpec("mpi")
    raise InputError(f"{flag} {spec!r} is not an executor: {allowed}")


class LocalPool(cf.Executor):
    """A :class:`~concurrent.futures.ProcessPoolExecutor` that starts a
    fresh pool when a worker of the old one died: the standard pool is
    broken for good then, and the runs still to come deserve a pool.
    ``initializer(*initargs)`` runs in every worker process."""

    kind = "local"

    def __init__(self, workers: int, initializer=None, initargs=()) -> None:
        import multiprocessing

        self.workers = workers
        self._context = multiprocessing.get_context("spawn")
        self._initializer, self._initargs = initializer, tuple(initargs)
        self._lock = threading.Lock()
        self._pool = self._new_pool()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=self._context,
                                      initializer=self._initializer, initargs=self._initargs)

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        with self._lock:
            try:
                return self._pool.submit(fn, *args, **kwargs)
            except cf.process.BrokenProcessPool:
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = self._new_pool()
                return self._pool.submit(fn, *args, **kwargs)

    def worker_pids(self) -> list[int]:
        """The process ids of the pool's workers (for passing a signal on)."""
        return list(getattr(self._pool, "_processes", None) or {})

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


class _Forwarding(cf.Executor):
    """A cluster's executor as the same interface: ``kind``, ``workers``
    (how many runs it takes at once, ``None``: unknown) and submit."""

    def __init__(self, kind: str, inner, workers: int | None, wrap=None,
                 spec: str | None = None) -> None:
        self.kind, self.workers, self._inner, self._wrap = kind, workers, inner, wrap
        self.spec = spec or kind            # as --executor names it (describe_executor)

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        if self._wrap is not None:
            return self._inner.submit(self._wrap, fn, *args, **kwargs)
        return self._inner.submit(fn, *args, **kwargs)

    def worker_pids(self) -> list[int]:
        return []           # other hosts' processes: their own launcher signals them

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._inner.shutdown(wait=wait)


def _alone_on_its_rank(fn, *args, **kwargs):
    """``fn(*args)`` in an MPI pool worker: its run is one process of its
    own, whatever the launcher's rank variables say (not one rank of a run
    distributed over every rank)."""
    from . import ranks

    ranks.run_alone()
    return fn(*args, **kwargs)


@contextmanager
def open_executor(spec: str | ExecutorSpec | None = None, jobs: int = 1, *,
                  initializer=None, initargs=()):
    """The executor of ``spec`` (see the module docstring; ``None``: a
    local pool of ``jobs`` processes), shut down at the end of the block.
    ``initializer(*initargs)``: run in each local worker process (a cluster's
    workers are started by the cluster).  Raises :class:`InputError` on a
    bad spec, or when the cluster cannot be reached, naming ``--executor``."""
    parsed = spec if isinstance(spec, ExecutorSpec) else parse_executor(spec, jobs)
    if parsed.kind == "local":
        executor = LocalPool(parsed.workers, initializer, initargs)
    elif parsed.kind == "dask":
        executor, client = _dask_executor(parsed.address)
    else:
        executor = _mpi_executor()
    try:
        yield executor
    except BaseException:
        # interrupted or failed: the runs not yet started are not started
        executor.shutdown(wait=True, cancel_futures=True)
        raise
    else:
        executor.shutdown(wait=True)
    finally:
        if parsed.kind == "dask":
            client.close()


def _dask_executor(address: str):
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--executor dask:... needs dask.distributed, which is not installed: "
                         "install the cluster extra (pip install 'granular-mol[cluster]')") \
            from None
    try:
        client = Client(address, timeout=30)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--executor dask:{address}: no dask scheduler answers there "
                         f"({exc}); allowed the address of a running scheduler "
                         f"(dask scheduler prints it)") from None
    workers = sum(client.nthreads().values()) or None
    return _Forwarding("dask", client.get_executor(pure=False), workers,
                       spec=f"dask:{address}"), client


def _mpi_executor():
    try:
        from mpi4py.futures import MPIPoolExecutor
        from mpi4py import MPI
    except ImportError:
        raise InputError("--executor mpi needs mpi4py, which is not installed: install the "
                         "petsc extra") from None
    size = MPI.COMM_WORLD.Get_size()
    if size < 2:
        raise InputError("--executor mpi has no workers: allowed under mpiexec -n N (N >= 2) "
                         "python -m mpi4py.futures -m problems.granular.cli ...")
    return _Forwarding("mpi", MPIPoolExecutor(env=_worker_environment()), size - 1,
                       wrap=_alone_on_its_rank)


#: The variables of this process's environment that an MPI pool's workers
#: are given.  They are started by ``mpiexec`` with the launching shell's
#: environment, not this process's: without them, a worker's OpenBLAS would
#: run on as many threads as cores while a local pool's workers, which
#: inherit the program's setting (one, :data:`~..entry.BLAS_THREADS`), run
#: on one.  mpi4py sets them in each worker before it imports anything of
#: the program (numpy reads the setting once, when it is loaded).
WORKER_ENVIRONMENT = ("OPENBLAS_NUM_THREADS",)


def _worker_environment() -> dict:
    import os

    return {k: os.environ[k] for k in WORKER_ENVIRONMENT if k in os.environ}


def describe_executor(executor) -> str:
    """Where an executor's runs go, in words a record keeps: the
    ``--executor`` spec of one that :func:`open_executor` opened
    (``local:N``, ``dask:ADDRESS``, ``mpi``), ``in-process`` for ``None``
    (the runs one after the other in the calling process), else the
    executor's class (and a dask executor's scheduler address)."""
    if executor is None:
        return "in-process"
    if isinstance(executor, LocalPool):
        return f"local:{executor.workers}"
    if isinstance(executor, _Forwarding):
        return executor.spec
    name = f"{type(executor).__module__}.{type(executor).__qualname__}"
    client = getattr(executor, "_client", None)
    address = getattr(getattr(client, "scheduler", None), "address", None)
    return f"{name} (dask:{address})" if isinstance(address, str) else name


@dataclass
class Outcome:
    """What became of one item of :func:`run_all`: ``status`` ``"done"``
    (``value`` is what the function returned), ``"failed"`` (``reason``
    says why: the function's exception, or the worker lost ``attempts``
    times, and then ``lost`` is true) or ``"not run"`` (stopped first)."""

    index: int
    item: Any
    status: str = "not run"
    value: Any = None
    reason: str = ""
    attempts: int = 0
    lost: bool = False

    @property
    def ok(self) -> bool:
        return self.status == "done"


def is_lost_worker(exc: BaseException) -> bool:
    """Whether ``exc`` says the worker was lost rather than the run failing."""
    return any(cls.__name__ in LOST_WORKER for cls in type(exc).__mro__)


def describe_exception(exc: BaseException) -> str:
    """``exc`` as an outcome's reason: its class and its message's first line."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


_reason = describe_exception


def run_all(executor: cf.Executor, fn: Callable, items: Iterable, retries: int = 1,
            progress: Callable[[Outcome], None] | None = None,
            stop: Callable[[], bool] | None = None) -> list[Outcome]:
    """``fn(item)`` for every item on ``executor``; one :class:`Outcome`
    per item, in input order.

    ``fn`` must be picklable (a module-level function).  At most as many
    runs are handed out at once as the executor has workers (its
    ``workers``, else every run at once), so that a pool that breaks holds
    only the runs it was running.  A run whose worker was lost is tried
    again up to ``retries`` times, alone (nothing else is handed out while
    it runs, so that a second loss is its own); after that it is
    ``failed``.  ``progress(outcome)`` is called as each item ends (in the
    calling thread).  ``stop()`` true: nothing more is handed out, the
    runs not started are cancelled (``not run``) and those running are
    waited for."""
    items = list(items)
    outcomes = [Outcome(i, item) for i, item in enumerate(items)]
    if retries < 0 or not math.isfinite(retries):
        raise ValueError(f"retries = {retries!r}: allowed an integer >= 0")
    width = getattr(executor, "workers", None) or getattr(executor, "_max_workers", None) \
        or max(1, len(items))
    queue = list(range(len(items)))           # not yet handed out, in order
    suspects: list[int] = []                  # lost once or more: retried alone
    running: dict[cf.Future, int] = {}
    alone = None                              # the retried run out on its own, if any
    stopped = False

    def finish(index: int, status: str, value=None, reason: str = "") -> None:
        outcome = outcomes[index]
        outcome.status, outcome.value, outcome.reason = status, value, reason
        if progress is not None:
            progress(outcome)

    # each future puts itself here as it ends: a wait costs the same with
    # 1024 runs out as with 2 (cf.wait looks at every future it is given)
    ended: queue_module.SimpleQueue = queue_module.SimpleQueue()

    def hand_out(index: int) -> bool:
        outcomes[index].attempts += 1
        try:
            fut = executor.submit(fn, items[index])
        except Exception as exc:       # noqa: BLE001 - a broken executor takes no more runs
            finish(index, "failed", reason=f"the executor took no more runs: {_reason(exc)}")
            return False
        running[fut] = index
        fut.add_done_callback(ended.put)
        return True

    def wait_for_ended() -> list[cf.Future]:
        """The futures that ended since the last call (at least one, unless
        ``stop`` is given and POLL_S passed first), of those still out."""
        got = []
        try:
            got.append(ended.get(timeout=POLL_S if stop is not None else None))
            while True:
                got.append(ended.get_nowait())
        except queue_module.Empty:
            pass
        return [fut for fut in got if fut in running]

    while queue or suspects or running:
        if not stopped and stop is not None and stop():
            stopped = True
            for fut in list(running):
                if fut.cancel():                # never started: left "not run"
                    outcomes[running.pop(fut)].attempts -= 1
            queue, suspects = [], []
        if not stopped:
            if suspects and not running:
                alone = suspects.pop(0)
                if not hand_out(alone):
                    alone = None
            # while a retried run is out, nothing else is: a second loss is its own
            while not suspects and alone is None and queue and len(running) < width:
                hand_out(queue.pop(0))
        if not running:
            if stopped or not (queue or suspects):
                break
            continue
        for fut in wait_for_ended():
            index = running.pop(fut)
            if index == alone:
                alone = None
            if fut.cancelled():
                continue
            exc = fut.exception()
            if exc is None:
                finish(index, "done", fut.result())
            elif is_lost_worker(exc):
                if outcomes[index].attempts <= retries and not stopped:
                    suspects.append(index)
                else:
                    outcomes[index].lost = True
                    finish(index, "failed", reason=f"the worker running it was lost "
                                                   f"{outcomes[index].attempts} time(s) "
                                                   f"({_reason(exc)})")
            else:
                finish(index, "failed", reason=_reason(exc))
    return outcomes
