"""The kernels' compile helpers (``_compile``): the atomic counter the row bands are handed out by."""

import numpy as np


def test_band_counter_hands_out_each_value_once():
    """The bands' counter under contention: every thread adds in a tight loop, and no value is taken twice
    or skipped (a plain load, add and store would lose updates between two threads)."""
    import numba

    from vidcomp.relight.kernels._compile import fetch_add as _fetch_add
    from vidcomp.relight.kernels._rows import band_rows as _band_rows

    @numba.njit(parallel=True)
    def take(counter, got, per_thread):
        for t in numba.prange(got.shape[0]):
            for i in range(per_thread):
                got[t, i] = _fetch_add(counter)

    n = max(2, numba.get_num_threads())
    got = np.empty((n, 20000), np.int64)
    counter = np.zeros(1, np.int64)
    take(counter, got, got.shape[1])
    assert counter[0] == got.size and np.array_equal(np.sort(got.ravel()), np.arange(got.size))
    assert all(1 <= _band_rows(rows) <= max(1, min(32, rows)) for rows in range(1, 400))
