"""Shared benchmark helpers: timing with medians and spread, machine description."""

import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def timeit(fn, *, repeat=7, warmup=1):
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), (max(ts) - min(ts)) / 2


def machine():
    import numba
    import numpy
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"numba {numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads), numpy {numpy.__version__}, "
            f"python {platform.python_version()}")
