"""Helpers shared by the benchmarks: repeated timing and the process's peak memory."""

from __future__ import annotations

import resource
import statistics
import time


def median_time(fn, repeats: int = 5):
    """Run ``fn`` ``repeats`` times; return (median seconds, all times, last value)."""
    times, value = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, value


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MB, Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
