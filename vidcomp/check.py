"""Small checks the input boundary shares (dataset.json, lighting files): values from JSON, judged once."""

from __future__ import annotations

import math

__all__ = ["finite_number", "MAX_METRES", "MAX_PIXELS_ALONG"]

# The largest distance from the camera any length in a scene may have, metres: far beyond any capture rig,
# and small enough that squares and products of lengths stay finite in float64 and float32.
MAX_METRES = 1e6
# The largest pixel coordinate or focal length in pixels (a million-pixel-wide image).
MAX_PIXELS_ALONG = 1e6


def finite_number(x, limit: float = float("inf")) -> bool:
    """``x`` is an int or a float (not a bool) whose value is a finite float64, ``|x| <= limit``.

    JSON integers have no size limit: one beyond float64's range (``10**400``)
    is not a finite number, rather than an OverflowError.
    """
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(x) and abs(x) <= limit
    except OverflowError:
        return False
