"""Counting the depth method's per-pixel flags."""

import numpy as np
import pytest


@pytest.mark.parametrize("shape", [(37, 53), (1, 1), (64, 8)])
def test_flag_counts_match_numpy(shape):
    from vidcomp.relight.kernels import flag_counts
    rng = np.random.default_rng(shape[0])
    flags = (rng.integers(0, 16, shape) * (rng.random(shape) < 0.3)).astype(np.uint8)
    flags[shape[0] // 2] = 0  # an empty row among full ones
    mask = rng.random(shape) < 0.5
    bits = (1, 2, 4, 8)
    counts, none = flag_counts(flags)
    assert counts.tolist() == [np.count_nonzero(flags & b) for b in bits] and not none.any()
    counts_m, inside = flag_counts(flags, mask)
    assert np.array_equal(counts_m, counts)
    assert inside.tolist() == [np.count_nonzero((flags & b).astype(bool) & mask) for b in bits]
    assert flag_counts(flags, np.asfortranarray(mask))[1].tolist() == inside.tolist()  # any layout
