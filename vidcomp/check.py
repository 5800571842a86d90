"""Small checks the input boundary shares (dataset.json, lighting files): values from JSON, judged once."""

from __future__ import annotations

import math

__all__ = ["finite_number"]


def finite_number(x) -> bool:
    """``x`` is an int or a float (not a bool) whose value is a finite float64.

    JSON integers have no size limit: one beyond float64's range (``10**400``)
    is not a finite number, rather than an OverflowError.
    """
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:
        return False
