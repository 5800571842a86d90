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


def interleaved(fns, *, repeat=9, warmup=1):
    """Time several callables in turns (a, b, c, a, b, c, ...): per callable, an array of ``repeat`` times.

    A ratio of two of them taken rep by rep, then its median, compares times
    measured moments apart; medians taken apart would compare different states
    of a noisy machine (its copy bandwidth moves by up to 1.5x within minutes).
    """
    for _ in range(warmup):
        for fn in fns:
            fn()
    ts = [[] for _ in fns]
    for _ in range(repeat):
        for fn, t_fn in zip(fns, ts):
            t = time.perf_counter()
            fn()
            t_fn.append(time.perf_counter() - t)
    import numpy as np
    return [np.array(t) for t in ts]


def machine():
    import numba
    import numpy
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"numba {numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads), numpy {numpy.__version__}, "
            f"python {platform.python_version()}")
