"""What the benchmark scripts share: medians of repeated calls, peak memory, and the
ellipse on the rocket photograph that the settling and handle benchmarks deform.

The scripts run as ``.venv/bin/python -m benchmarks.NAME`` from the repository root and
import this module as ``benchmarks.timing``.
"""
from __future__ import annotations

import resource
import statistics
import sys
import time
from pathlib import Path
from typing import Callable, TypeVar

import numpy as np
from PIL import Image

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


def rocket_ellipse() -> tuple[np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """The rocket photograph at 1024x768 (RGBA), an ellipse contour on it and four
    handles: left, right, top and bottom."""
    root = Path(__file__).resolve().parent.parent
    image = np.asarray(Image.open(root / "assets" / "rocket.jpg").convert("RGBA")
                       .resize((1024, 768)))
    theta = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    contour = np.stack([512 + 380 * np.cos(theta), 384 + 300 * np.sin(theta)], 1)
    return image, contour, [(200.0, 384.0), (824.0, 384.0), (512.0, 150.0), (512.0, 600.0)]
