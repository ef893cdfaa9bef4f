"""Simulation-agnostic execution of campaign runs: in the calling process, in a local process
pool, or on a Dask cluster.

A campaign is a JSON-able ``spec`` and a pure, deterministic, picklable top-level function
``run_fn(spec, index) -> dict``. :func:`execute` runs it for a set of indices and hands each
record to ``on_result`` in the calling (driver) process as the run finishes; the caller stores
it (see :class:`flexlv.campaigns.store.CampaignStore`). Since a record depends only on
``(spec, index)``, the results are the same whatever the worker count, order or machine.

Failure handling
----------------
* An exception raised by ``run_fn`` is deterministic, so it is not retried: the run is
  reported as ``{"index": i, "status": "error", "cause": "<Type>: <message>"}``.
* A worker process that dies (segfault, ``os._exit``, OOM kill) breaks a local pool: the pool
  is restarted and the unfinished indices resubmitted. When several runs were in flight the
  culprit is unknown, so those runs are retried one at a time; a run that kills a worker while
  running alone is charged one failure and, after ``max_retries`` retries, reported with
  status ``"error"``. Runs are therefore never charged for a neighbour's crash. A worker
  killed while the pool (re)starts only costs that start, which is tried again.
* On Dask, lost workers are handled by the scheduler (``retries=max_retries``); a run that
  keeps killing workers ends in ``KilledWorker`` and is reported with status ``"error"``.
* At most about ``4 * workers`` runs are in flight, so an interruption (Ctrl-C, killed
  driver) loses only those; a ``KeyboardInterrupt`` cancels the pending runs, stops the
  workers and is re-raised.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from flexlv.errors import JobStoppedError

__all__ = ["WorkerPool", "WorkerStartError", "default_workers", "error_record", "execute"]

RunFn = Callable[[dict, int], dict]
IN_FLIGHT_PER_WORKER = 4
#: Consecutive tries to start a local pool whose workers keep being killed while it starts
#: (each after a pause of 0.1 s doubling to at most 2 s, about 10 s in all: an operator's or
#: the OOM killer's kills rarely outlast that; a start that succeeds resets the count).
POOL_START_ATTEMPTS = 8


class WorkerStartError(JobStoppedError, RuntimeError):
    """Local worker processes that cannot be started (killed as they start, every time),
    or that cannot import the run function. The runs finished before are kept."""


def default_workers() -> int:
    """Number of CPUs this process may use (at least 1).

    Returns
    -------
    int
        ``os.process_cpu_count()`` where available (Python >= 3.13), else the size of the
        CPU affinity mask, else ``os.cpu_count()``.
    """
    count = getattr(os, "process_cpu_count", None)
    n = count() if count is not None else None
    if not n and hasattr(os, "sched_getaffinity"):
        n = len(os.sched_getaffinity(0))
    return max(1, n or os.cpu_count() or 1)


def error_record(index: int, cause: str) -> dict:
    """Record of a run that could not produce a result.

    Parameters
    ----------
    index : int
        Run index.
    cause : str
        Why (exception type and message).

    Returns
    -------
    dict
        ``{"index": index, "status": "error", "cause": cause}``.
    """
    return {"index": int(index), "status": "error", "cause": cause}


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _guarded_run(run_fn: RunFn, spec: dict, index: int) -> dict:
    """Run one index; an exception of ``run_fn`` becomes an error record."""
    try:
        record = run_fn(spec, index)
        if not isinstance(record, dict):
            raise TypeError(f"run_fn returned {type(record).__name__}, not dict")
        if record.get("index") != index:
            raise ValueError(f"run_fn returned index {record.get('index')!r} for run {index}")
        return record
    except Exception as exc:  # reported in the record: deterministic, not retried
        return error_record(index, _describe(exc))


def _probe(run_fn: RunFn) -> bool:
    """Task that only proves a worker can start and unpickle (import) ``run_fn``."""
    return callable(run_fn)


def _watch_parent(ppid: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != ppid:
            os._exit(1)


def _exit_now() -> None:
    """At a worker's exit: flush its streams and leave without the interpreter's teardown."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # a closed stream: nothing to flush
            pass
    os._exit(0)


def _init_worker(ppid: int, initializer: Callable[..., Any] | None, initargs: tuple) -> None:
    """Pool worker start: leave Ctrl-C to the driver, exit if orphaned, user warm-up.

    A spawned worker ends with ``sys.exit``, i.e. the whole interpreter teardown (numba,
    scipy, pandas: about 0.5 s, measured), which a campaign's driver waits for when it
    closes its pool; the worker has sent every result by then, so it leaves at once
    (:func:`_exit_now`, registered last, runs first). The pool does not read its workers'
    exit codes (a worker that dies is seen by its process sentinel).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(ppid,), daemon=True).start()
    atexit.register(_exit_now)
    if initializer is not None:
        initializer(*initargs)


def _await_seed(seeds: Any, modules: tuple[str, ...]) -> None:
    """Initializer of a worker started early (:meth:`WorkerPool.start_early`): import
    ``modules``, then take the initializer the driver sends and call it."""
    import importlib

    for name in modules:
        importlib.import_module(name)
    initializer, initargs = seeds.get()
    if initializer is not None:
        initializer(*initargs)


def _unique(indices: Iterable[int]) -> list[int]:
    return list(dict.fromkeys(int(i) for i in indices))


def execute(
    run_fn: RunFn,
    spec: dict,
    indices: Iterable[int],
    *,
    workers: int | None = 1,
    scheduler: Any = None,
    on_result: Callable[[dict], Any] | None = None,
    max_retries: int = 2,
    initializer: Callable[..., Any] | None = None,
    initargs: tuple = (),
    start_method: str = "spawn",
    pool: WorkerPool | None = None,
) -> None:
    """Run ``run_fn(spec, i)`` for each index, reporting records as they finish.

    Parameters
    ----------
    run_fn : callable
        Pure, deterministic top-level function ``(spec, index) -> dict`` returning a flat
        record with ``"index"`` and ``"status"``; it must be importable by the workers.
    spec : dict
        JSON-able campaign specification.
    indices : iterable of int
        Runs to do (duplicates are run once), typically those not yet in the store.
    workers : int or None, optional
        Local worker processes; 1 runs in the calling process (no pool), None uses
        :func:`default_workers`. Ignored with ``scheduler``.
    scheduler : str or distributed.Client or distributed cluster, optional
        Dask scheduler address (``"tcp://host:8786"``), client or cluster; when given the
        runs go to that cluster instead of local processes.
    on_result : callable, optional
        Called in the calling process with each finished record (in completion order).
    max_retries : int, optional
        Retries of a run whose worker died (local pool: while running alone; Dask: task
        ``retries``); after them the run is reported with status ``"error"``.
    initializer : callable, optional
        Called once in each worker process before its first run (e.g. to compile); in the
        calling process when ``workers == 1``; on each Dask worker through a worker plugin.
    initargs : tuple, optional
        Arguments of ``initializer``.
    start_method : str, optional
        Multiprocessing start method of the local pool (``"spawn"`` or ``"forkserver"``;
        ``"fork"`` is unsafe with numba's threads).
    pool : WorkerPool, optional
        Local worker processes kept across several calls (a campaign and its step check):
        its ``workers``, ``initializer``, ``initargs`` and ``start_method`` replace these
        arguments, and its processes stay up when this call returns.

    Raises
    ------
    KeyboardInterrupt
        Re-raised after cancelling the pending runs and stopping the workers.
    RuntimeError
        Worker processes cannot start or cannot import ``run_fn``.
    """
    todo = _unique(indices)
    if max_retries < 0:
        raise ValueError("max_retries must be >= 0")
    report = on_result if on_result is not None else (lambda record: None)
    if scheduler is not None:
        _execute_dask(run_fn, spec, todo, scheduler, report, max_retries, initializer, initargs)
        return
    if pool is not None:
        workers, initializer, initargs = pool.workers, pool.initializer, pool.initargs
        start_method = pool.start_method
    if workers is None:
        workers = default_workers()
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not todo:
        return
    if workers == 1:
        if initializer is not None:
            initializer(*initargs)
        for i in todo:
            report(_guarded_run(run_fn, spec, i))
        return
    _PoolRunner(
        run_fn,
        spec,
        workers if pool is not None else min(workers, len(todo)),
        report,
        max_retries,
        initializer,
        initargs,
        start_method,
        pool,
    ).run(todo)


class WorkerPool:
    """Local worker processes kept up across several :func:`execute` calls (a context
    manager): a campaign and then its step check pay the workers' start (imports, numba's
    cache, the nominal flight: about 1.5 s each, #67) once.

    Parameters
    ----------
    workers : int
        Number of worker processes (>= 1; 1 runs in the calling process, no pool).
    initializer : callable, optional
        Called once in each worker process before its first run.
    initargs : tuple, optional
        Arguments of ``initializer``.
    start_method : str, optional
        Multiprocessing start method (``"spawn"`` or ``"forkserver"``).
    """

    def __init__(self, workers: int, initializer: Callable[..., Any] | None = None,
                 initargs: tuple = (), start_method: str = "spawn") -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = int(workers)
        self.initializer = initializer
        self.initargs = tuple(initargs)
        self.start_method = start_method
        self.executor: ProcessPoolExecutor | None = None
        #: Started by :meth:`start_early` and not yet given its initializer (:meth:`seed`).
        self.waiting = False
        self._seeds: Any = None

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start_early(self, modules: Iterable[str] = ()) -> WorkerPool:
        """Start the worker processes now, before their initializer is known (returns at
        once): each imports ``modules`` and then waits for :meth:`seed`. A command starts
        them first thing, so that their start (interpreter, imports: about 1.5 s each)
        runs beside its own (imports, preparing the vehicle) on the cores that would
        otherwise wait (docs/decisions.md #100). A worker that dies is replaced by one
        started with the seeded initializer, as in any pool.

        Parameters
        ----------
        modules : iterable of str
            Modules each worker imports while it waits (e.g. the run function's).

        Returns
        -------
        WorkerPool
            This pool, started.
        """
        if self.executor is not None:
            raise RuntimeError("the worker pool is started already")
        context = multiprocessing.get_context(self.start_method)
        self._seeds = context.SimpleQueue()
        self.executor = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=context, initializer=_init_worker,
            initargs=(os.getpid(), _await_seed, (self._seeds, tuple(modules))))
        self.waiting = True
        # one probe per worker: spawn starts a process per pending task, so every worker
        # starts now (nothing waits for these; a worker that cannot start breaks the pool,
        # which the first runs then start again)
        for _ in range(self.workers):
            self.executor.submit(_probe, _probe)
        return self

    def seed(self, initializer: Callable[..., Any] | None, initargs: tuple = ()) -> None:
        """Give the workers started by :meth:`start_early` their initializer: each calls
        ``initializer(*initargs)`` once before its first run (a worker started later,
        after a crash, gets it as any pool's worker does).

        Parameters
        ----------
        initializer : callable or None
            The worker initializer (picklable, top level).
        initargs : tuple, optional
            Its arguments (pickled once per worker).
        """
        self.initializer, self.initargs = initializer, tuple(initargs)
        if self.waiting:
            self.waiting = False
            for _ in range(self.workers):
                self._seeds.put((initializer, self.initargs))

    def close(self) -> None:
        """Stop the worker processes (after the runs in flight, if any; workers still
        waiting for :meth:`seed` are stopped at once)."""
        if self.executor is not None:
            if self.waiting:
                self.waiting = False
                _PoolRunner._stop(self.executor)
            else:
                self.executor.shutdown(wait=True)
            self.executor = None


class _PoolRunner:
    """Local process-pool execution with restart after a worker death."""

    def __init__(
        self,
        run_fn: RunFn,
        spec: dict,
        workers: int,
        report: Callable[[dict], Any],
        max_retries: int,
        initializer: Callable[..., Any] | None,
        initargs: tuple,
        start_method: str,
        kept: WorkerPool | None = None,
    ) -> None:
        self.kept = kept  # processes to leave running at the end (and to start from)
        self.run_fn = run_fn
        self.spec = spec
        self.workers = workers
        self.report = report
        self.max_retries = max_retries
        self.initializer = initializer
        self.initargs = tuple(initargs)
        self.context = multiprocessing.get_context(start_method)
        self.pool: ProcessPoolExecutor | None = kept.executor if kept is not None else None
        self.in_flight: dict[Future, int] = {}
        self.failures: dict[int, int] = {}

    def _start_pool(self) -> ProcessPoolExecutor:
        """A started pool whose workers imported the run function. A worker killed while the
        pool starts (a restart after a crash meets the same OOM killer, an operator's kill)
        breaks only that start: it is tried again, up to :data:`POOL_START_ATTEMPTS` times;
        a run function that cannot be imported fails at once."""
        for attempt in range(1, POOL_START_ATTEMPTS + 1):
            pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=self.context,
                initializer=_init_worker,
                initargs=(os.getpid(), self.initializer, self.initargs),
            )
            try:
                # one probe per worker: the pool spawns a process per pending task (spawn
                # and forkserver start them on demand), so every worker starts now, in
                # parallel, instead of the second one when the first runs are queued
                probes = [pool.submit(_probe, self.run_fn) for _ in range(self.workers)]
                for probe in probes:
                    probe.result()
                return pool
            except BaseException as exc:
                self._stop(pool)
                if isinstance(exc, KeyboardInterrupt):
                    raise
                if isinstance(exc, BrokenProcessPool) and attempt < POOL_START_ATTEMPTS:
                    time.sleep(min(2.0, 0.1 * 2 ** (attempt - 1)))
                    continue
                raise WorkerStartError(
                    f"campaign worker processes could not start or import the run function "
                    f"{getattr(self.run_fn, '__module__', '?')}."
                    f"{getattr(self.run_fn, '__qualname__', self.run_fn)!s} ({attempt} "
                    f"attempts): {_describe(exc)}; the runs finished before are kept (a "
                    "campaign: --resume continues)"
                ) from exc
        raise AssertionError("unreachable")

    @staticmethod
    def _stop(pool: ProcessPoolExecutor) -> None:
        """Cancel what is pending and stop the worker processes without waiting for runs."""
        terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
        if terminate is not None:
            try:
                terminate()
            except Exception:  # best effort: the pool may be broken already
                pass
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)

    def _submit(self, index: int) -> None:
        assert self.pool is not None
        fut = self.pool.submit(_guarded_run, self.run_fn, self.spec, index)
        self.in_flight[fut] = index

    def _charge(self, index: int, exc: BaseException, suspects: deque[int]) -> None:
        """A run that broke the pool while running alone: retry it or give up."""
        n = self.failures.get(index, 0) + 1
        self.failures[index] = n
        if n > self.max_retries:
            self.report(
                error_record(index, f"worker process died {n} times running it ({_describe(exc)})")
            )
        else:
            suspects.appendleft(index)

    def _fill(self, queue: deque[int], suspects: deque[int], limit: int) -> BaseException | None:
        """Submit runs: one suspect alone, else up to ``limit`` in flight.

        Returns the ``BrokenProcessPool`` raised by a submit to a pool that just broke (the
        index goes back where it came from, uncharged since it never ran), else None.
        """
        while True:
            if suspects:
                if self.in_flight:
                    return None
                source = suspects
            elif queue and len(self.in_flight) < limit:
                source = queue
            else:
                return None
            index = source.popleft()
            try:
                self._submit(index)
            except BrokenProcessPool as exc:
                source.appendleft(index)
                return exc

    def _collect(self, futures: Iterable[Future], broken: list[int]) -> BaseException | None:
        """Report finished runs; list the runs lost to a broken pool; re-raise other errors."""
        cause: BaseException | None = None
        for fut in sorted(futures, key=self.in_flight.__getitem__):
            index = self.in_flight.pop(fut)
            exc = fut.exception()
            if exc is None:
                self.report(fut.result())
            elif isinstance(exc, BrokenProcessPool):
                broken.append(index)
                cause = exc
            elif isinstance(exc, KeyboardInterrupt):
                raise KeyboardInterrupt
            else:
                raise exc
        return cause

    def run(self, todo: list[int]) -> None:
        queue = deque(todo)
        suspects: deque[int] = deque()  # runs in flight when a pool broke: retried alone
        limit = IN_FLIGHT_PER_WORKER * self.workers
        idle_breaks = 0
        try:
            while queue or suspects or self.in_flight:
                if self.pool is None:
                    self.pool = self._start_pool()
                broken: list[int] = []
                cause = self._fill(queue, suspects, limit)
                if cause is None:
                    done, _ = wait(list(self.in_flight), return_when=FIRST_COMPLETED)
                    cause = self._collect(done, broken)
                if cause is None:
                    continue
                # The pool is broken: every other run in flight fails (or finished just before).
                wait(list(self.in_flight))
                self._collect(list(self.in_flight), broken)
                self.pool.shutdown(wait=True)
                self.pool = None
                if len(broken) == 1:
                    self._charge(broken[0], cause, suspects)
                elif broken:
                    suspects.extend(sorted(broken))
                else:
                    idle_breaks += 1
                    if idle_breaks > 3:
                        raise WorkerStartError(
                            f"campaign worker processes keep dying while idle: {_describe(cause)}"
                        )
        except BaseException:
            self.in_flight.clear()
            if self.pool is not None:
                self._stop(self.pool)
                self.pool = None
            if self.kept is not None:
                self.kept.executor = None
            raise
        if self.kept is not None:
            self.kept.executor = self.pool  # kept running for the next call
            return
        if self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None


def _dask_initializer_plugin(initializer: Callable[..., Any], initargs: tuple) -> Any:
    from distributed.diagnostics.plugin import WorkerPlugin

    class FlexlvInitializer(WorkerPlugin):
        """Calls the campaign initializer once on each (re)started worker."""

        def __init__(self) -> None:
            self.initializer = initializer
            self.initargs = initargs

        def setup(self, worker: Any) -> None:
            self.initializer(*self.initargs)

    return FlexlvInitializer()


def _execute_dask(
    run_fn: RunFn,
    spec: dict,
    todo: list[int],
    scheduler: Any,
    report: Callable[[dict], Any],
    max_retries: int,
    initializer: Callable[..., Any] | None,
    initargs: tuple,
) -> None:
    import distributed
    from distributed import KilledWorker

    if isinstance(scheduler, distributed.Client):
        client, owned = scheduler, False
    else:
        client, owned = distributed.Client(scheduler, set_as_default=False), True
    pending: dict[Any, int] = {}
    try:
        if initializer is not None:
            name = f"flexlv-init-{getattr(initializer, '__module__', '')}."
            name += str(getattr(initializer, "__qualname__", id(initializer)))
            client.register_plugin(
                _dask_initializer_plugin(initializer, tuple(initargs)), name=name
            )
        if not todo:
            return
        try:
            client.submit(_probe, run_fn, pure=False).result()
        except Exception as exc:
            raise RuntimeError(
                f"Dask workers cannot run {getattr(run_fn, '__module__', '?')}."
                f"{getattr(run_fn, '__qualname__', run_fn)!s} (is its module installed on "
                f"the workers?): {_describe(exc)}"
            ) from exc

        queue = deque(todo)
        checked = 0.0
        limit = IN_FLIGHT_PER_WORKER

        def refresh_limit() -> int:
            nonlocal checked
            checked = time.monotonic()
            threads = sum(client.nthreads().values())
            return IN_FLIGHT_PER_WORKER * max(1, threads)

        def submit(index: int) -> Any:
            fut = client.submit(
                _guarded_run,
                run_fn,
                spec,
                index,
                pure=False,
                retries=max_retries,
                key=f"flexlv-run-{index}-{os.urandom(6).hex()}",
            )
            pending[fut] = index
            return fut

        limit = refresh_limit()
        first = [submit(queue.popleft()) for _ in range(min(limit, len(queue)))]
        completed = distributed.as_completed(first, loop=client.loop, with_results=False)
        for fut in completed:
            index = pending.pop(fut)
            # a future yielded while its worker died is rescheduled (retries): wait for its
            # final state before judging it (it may still finish)
            exc = None if fut.status == "finished" else fut.exception()
            if fut.status == "finished":
                record = fut.result()
                fut.release()
                report(record)
            else:
                fut.release()
                if isinstance(exc, KilledWorker):
                    report(error_record(index, f"worker died running it ({_describe(exc)})"))
                else:
                    raise (
                        exc
                        if exc is not None
                        else RuntimeError(
                            f"Dask task of run {index} ended with status {fut.status!r}"
                        )
                    )
            if queue and time.monotonic() - checked > 1.0:
                limit = refresh_limit()
            while queue and len(pending) < limit:
                completed.add(submit(queue.popleft()))
    except BaseException:
        if pending:
            try:
                client.cancel(list(pending), force=True)
            except Exception:  # best effort while unwinding
                pass
        raise
    finally:
        pending.clear()
        if owned:
            client.close()
