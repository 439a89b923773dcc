"""What the benchmarks share: a one-line machine description and a per-call timer."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch


def machine() -> str:
    """One line naming the CPU, cores, torch threads and library versions."""
    model = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            model = next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        import numba

        numba_version = numba.__version__
    except ImportError:
        numba_version = "absent"
    return (f"{model}, nproc={os.cpu_count()}, torch {torch.__version__} "
            f"(threads={torch.get_num_threads()}), numpy {np.__version__}, numba {numba_version}")


def per_call(fn: Callable[[], object], min_time: float, repeats: int = 5) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` blocks of about ``min_time / repeats``
    seconds each (after one warm-up call)."""
    fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    n = max(1, int(min_time / repeats / once))
    blocks = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        blocks.append((time.perf_counter() - t0) / n)
    return statistics.median(blocks)


def fmt_time(seconds: float) -> str:
    """Seconds as a short human string (s, ms or µs, 3 significant digits)."""
    if seconds >= 1.0:
        return f"{seconds:.3g} s"
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.3g} ms"
    return f"{seconds * 1e6:.3g} µs"
