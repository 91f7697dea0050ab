"""What the benchmark scripts share: medians of repeated calls, and peak memory.

The scripts run as ``.venv/bin/python benchmarks/NAME.py``, so they import this module
by its bare name.
"""
from __future__ import annotations

import resource
import statistics
import sys
import time
from typing import Callable, TypeVar

T = TypeVar("T")


def median_time(fn: Callable[[], T], repeats: int) -> tuple[float, T]:
    """Median wall time of ``repeats`` calls of ``fn``, in milliseconds, and the last
    call's result. Each result is dropped before the next call, so that two never
    coexist and a peak of memory is one call's."""
    times, out = [], None
    for _ in range(repeats):
        out = None
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, out


def peak_rss_mb() -> float:
    """This process's peak resident memory so far, in MB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10  # bytes there, KiB here
