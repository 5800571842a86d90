"""The depth method's per-pixel flags, and counting them.

Each pixel's flags are the OR over lights of what happened there.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._compile import jit

__all__ = ["OUTSIDE", "NO_DEPTH", "CLAMPED", "MISSED", "flag_counts"]

OUTSIDE = 1   # the light's direction (or the ray) leaves the sampled region: projected onto its edge
NO_DEPTH = 2  # pixel without geometry: fixed-distance weights used
CLAMPED = 4   # light closer to the surface point than the minimum distance
MISSED = 8    # the ray from the surface point does not meet the light surface (point outside it)


@jit(parallel=True)
def _flag_rows(flags, mask, masked, counts):
    h, w = flags.shape
    for y in nb.prange(h):
        acc = np.uint8(0)
        for x in range(w):
            acc |= flags[y, x]
        if acc == 0:  # most rows: nothing to count
            continue
        for j in range(2 if masked else 1):  # all pixels, then those in the mask
            c0 = c1 = c2 = c3 = 0  # one pass, four counters: it vectorises
            for x in range(w):
                f = np.int64(flags[y, x]) & (-np.int64(mask[y, x]) if j else np.int64(255))  # mask 0/1
                c0 += f & 1
                c1 += (f >> 1) & 1
                c2 += (f >> 2) & 1
                c3 += (f >> 3) & 1
            counts[y, 4 * j], counts[y, 4 * j + 1], counts[y, 4 * j + 2], counts[y, 4 * j + 3] = c0, c1, c2, c3


def flag_counts(flags, mask=None):
    """Pixels with each flag bit set, and of those inside ``mask``, in one compiled pass.

    Parameters
    ----------
    flags : (H, W) uint8, OR of the flag bits;  mask : (H, W) bool or None

    Returns
    -------
    all, in_mask : (4,) int64 each, for the bits 1, 2, 4, 8 (``in_mask`` all 0 without a mask)
    """
    counts = np.zeros((flags.shape[0], 8), np.int64)
    m = np.zeros((1, 1), np.uint8) if mask is None else mask.view(np.uint8)
    _flag_rows(flags, m, mask is not None, counts)
    total = counts.sum(axis=0)
    return total[:4], total[4:]

