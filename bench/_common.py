"""Shared benchmark helpers: timing with medians and spread, machine description."""

import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def timeit(fn, *, repeat=7, warmup=1):
    """(median, half range) of ``repeat`` timed calls of ``fn``, seconds."""
    ts = interleaved([fn], repeat=repeat, warmup=warmup)[0]
    return float(np.median(ts)), float(ts.max() - ts.min()) / 2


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
    return [np.array(t) for t in ts]


def machine():
    import numba
    import numpy
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"numba {numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads), numpy {numpy.__version__}, "
            f"python {platform.python_version()}")
