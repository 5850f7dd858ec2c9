"""Where the cases run: here (serial), in local processes, or on a Dask cluster.

Every executor takes the cases' :class:`~fourdp.study.studyfile.CaseTask` objects and a
``handle(event)`` callback, runs each task with :func:`fourdp.study.case.run_case`, and
calls ``handle`` in the calling thread, in order for each case, for every event the
cases emit. The runner's ``handle`` is the only writer of the journal, so workers never
touch the record: they need no shared file system and cannot corrupt it.

``serial``
    In this process, one case after another.
``processes`` (default)
    A ``concurrent.futures.ProcessPoolExecutor`` with one worker per core. Workers are
    forked from a ``forkserver`` that has imported fourdp once (no re-import per case, no
    fork of this possibly multi-threaded process); each keeps its plugin manager and its
    numba-compiled kernels (loaded from the on-disk cache once) for every case it runs.
    Events come back through a ``multiprocessing`` queue.
``dask``
    ``distributed``: an existing scheduler (``scheduler = "tcp://HOST:PORT"`` or
    ``--scheduler``), else a ``LocalCluster`` of ``workers`` single-threaded worker
    processes. Events come back through a ``distributed.Queue``. Workers need fourdp (and
    any plugin directories) installed at the same paths.

Ctrl-C: the executor stops its workers (pending tasks cancelled, running ones terminated)
and re-raises ``KeyboardInterrupt``; what the journal holds is consistent, so the study
resumes from there.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import queue as queue_module
import signal
import time
import uuid
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Callable

from .case import run_case
from .studyfile import CaseTask

FINAL_EVENTS = ("done", "failed")


class WorkerLost(Exception):
    """A worker process died (killed, out of memory, crashed): the run stops, resumable."""


class Executor:
    name = ""

    def execute(self, tasks: list[CaseTask], handle: Callable[[dict], None]) -> None:
        raise NotImplementedError

    def describe(self) -> str:
        return self.name

    @contextlib.contextmanager
    def mapper(self):
        """``map(fn, items) -> list`` on this executor's workers while the block runs —
        how a population optimiser evaluates a generation (``fn`` and items picklable)."""
        yield lambda fn, items: [fn(x) for x in items]


class SerialExecutor(Executor):
    name = "serial"

    def execute(self, tasks, handle):
        for task in tasks:
            run_case(task, handle)


# -- local processes ----------------------------------------------------------------------

_QUEUE = None


def _init_worker(events) -> None:
    global _QUEUE
    _QUEUE = events
    signal.signal(signal.SIGINT, signal.SIG_IGN)       # the parent handles Ctrl-C


def _init_map_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_in_worker(task: CaseTask) -> str:
    run_case(task, _QUEUE.put)
    return task.key


class ProcessExecutor(Executor):
    name = "processes"

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1

    def describe(self) -> str:
        return f"processes ({self.workers} workers)"

    @contextlib.contextmanager
    def mapper(self):
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["fourdp.study.case"])
        pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_map_worker)
        try:
            yield lambda fn, items: list(pool.map(fn, items))
        except BaseException:
            _terminate(pool)
            raise
        pool.shutdown(wait=True)

    def execute(self, tasks, handle):
        if not tasks:
            return
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["fourdp.study.case"])
        events = ctx.Queue()
        pool = ProcessPoolExecutor(min(self.workers, len(tasks)), mp_context=ctx,
                                   initializer=_init_worker, initargs=(events,))
        clean = False
        try:
            futures = {pool.submit(_run_in_worker, t): t.key for t in tasks}
            _event_loop(futures, handle, lambda: _get(events),
                        lambda f: f.done() and f.exception() is not None,
                        lambda f: f.exception())
            clean = True
        finally:
            if clean:
                pool.shutdown(wait=True)
            else:
                _terminate(pool)
            events.close()
            events.cancel_join_thread()


def _get(events, timeout: float = 0.2):
    try:
        return [events.get(timeout=timeout)]
    except queue_module.Empty:
        return []


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop now: cancel what has not started, end the workers that run cases."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        p.join(timeout=5)


def _event_loop(futures: dict, handle, fetch, failed, error_of, grace: float = 10.0):
    """Pass events on until every task has sent its final event. A task whose future
    failed without one (its worker died) ends the loop with :class:`WorkerLost`."""
    pending = set(futures.values())
    quiet_since = None
    while pending:
        batch = fetch()
        for event in batch:
            handle(event)
            if event.get("t") in FINAL_EVENTS:
                pending.discard(event.get("case"))
        if batch:
            quiet_since = None
            continue
        for fut, key in futures.items():
            if key in pending and failed(fut):
                exc = error_of(fut)
                if isinstance(exc, BrokenProcessPool):
                    raise WorkerLost(f"a worker process died ({exc})")
                raise WorkerLost(f"case {key}: the worker failed ({type(exc).__name__}: {exc})")
        if all(f.done() for f in futures):
            # every task returned; its last events may still be on the way
            quiet_since = quiet_since or time.monotonic()
            if time.monotonic() - quiet_since > grace:
                raise WorkerLost("workers finished without reporting cases "
                                 + ", ".join(sorted(pending)))


# -- Dask ---------------------------------------------------------------------------------

def dask_setup(worker) -> None:
    """Dask preload hook of the LocalCluster's worker processes: Ctrl-C is the client's
    to handle (it cancels the tasks and closes the cluster)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_on_dask(task: CaseTask, queue_name: str) -> str:
    from distributed import Queue
    q = Queue(queue_name)
    run_case(task, q.put)
    return task.key


class DaskExecutor(Executor):
    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 processes: bool = True):
        self.workers = workers
        self.scheduler = scheduler
        self.processes = processes

    def describe(self) -> str:
        if self.scheduler:
            return f"dask ({self.scheduler})"
        return f"dask (LocalCluster, {self.workers or os.cpu_count()} workers)"

    def _connect(self):
        """(client, cluster or None): the given scheduler, else a LocalCluster."""
        from distributed import Client, LocalCluster
        if self.scheduler:
            return Client(self.scheduler, timeout="20s"), None
        extra = {"preload": ["fourdp.study.executors"]} if self.processes else {}
        cluster = LocalCluster(n_workers=self.workers or os.cpu_count() or 1,
                               threads_per_worker=1, processes=self.processes,
                               dashboard_address=None, silence_logs=logging.ERROR, **extra)
        return Client(cluster), cluster

    @contextlib.contextmanager
    def mapper(self):
        client, cluster = self._connect()
        try:
            yield lambda fn, items: client.gather(client.map(fn, list(items), pure=False))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    def execute(self, tasks, handle):
        if not tasks:
            return
        from distributed import Queue
        client, cluster = self._connect()
        futures = {}
        try:
            q = Queue(f"fourdp-study-{uuid.uuid4().hex}", client=client)
            for t in tasks:
                futures[client.submit(_run_on_dask, t, q.name, pure=False,
                                      key=f"fourdp-case-{t.key}-{uuid.uuid4().hex[:8]}")] = t.key

            def fetch():
                items = q.get(batch=True)
                if not items:
                    time.sleep(0.1)
                return items
            _event_loop(futures, handle, fetch, lambda f: f.status in ("error", "cancelled"),
                        lambda f: f.exception() if f.status == "error" else
                        RuntimeError("cancelled"))
        finally:
            if futures:
                client.cancel(list(futures))
            client.close()
            if cluster is not None:
                cluster.close()


def make_executor(name: str, workers: int | None = None,
                  scheduler: str | None = None) -> Executor:
    if scheduler and name != "dask":
        name = "dask"
    if name == "serial":
        return SerialExecutor()
    if name == "processes":
        return ProcessExecutor(workers)
    if name == "dask":
        return DaskExecutor(workers, scheduler)
    raise ValueError(f"unknown executor {name!r}")
