"""Independent jobs of one process in forked worker processes.

A diagnosis fits a dozen candidates one after another, each from the same state (the
model context, the simulator with its mesh corrections, the kernels numba has loaded);
the fits do not depend on each other. Forked children inherit that state as it is, so
nothing is sent to them but a job's index and only the job's (picklable) result comes
back: on 2 cores the round takes half the time, with the same fits as one after another.

Where fork is not available (not POSIX), inside a daemonic worker (which may not have
children), with one worker, or for one job, the jobs run here in order. A job whose
result does not come back (it raised, or could not be pickled) is run again here, so that
its exception — a plugin's mistake, say — surfaces as it would have without workers.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import signal
from typing import Callable, Sequence

#: the job function and its items while a pool of forked children works on them (read by
#: the children: fork hands them this module's state)
_JOBS: tuple[Callable, Sequence] | None = None


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                  # not Linux
        return os.cpu_count() or 1


def forked_map(job: Callable, items: Sequence, workers: int | None = None) -> list:
    """``[job(item) for item in items]``, the items spread over ``workers`` forked
    processes (default: :func:`default_workers`); results in the items' order."""
    global _JOBS
    workers = default_workers() if workers is None else workers
    if workers <= 1 or len(items) <= 1 or "fork" not in mp.get_all_start_methods() or \
            mp.current_process().daemon:
        return [job(item) for item in items]
    _JOBS = (job, items)
    try:
        with mp.get_context("fork").Pool(min(workers, len(items)),
                                         initializer=_ignore_interrupt) as pool:
            returned = pool.map(_run, range(len(items)), chunksize=1)
    finally:
        _JOBS = None
    return [pickle.loads(blob) if blob is not None else job(item)
            for blob, item in zip(returned, items)]


def _ignore_interrupt() -> None:
    """Ctrl-C is the parent's to handle: it ends the pool (its ``with`` terminates it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(index: int) -> bytes | None:
    """A job's result pickled here, once (None: it raised or cannot be pickled, and is
    redone at home)."""
    job, items = _JOBS
    try:
        return pickle.dumps(job(items[index]))
    except Exception:
        return None
