"""Clipped samples: a light's ``saturation`` (docs/formats.md section 2) turned into a per-pixel mask."""

from __future__ import annotations

import numpy as np

__all__ = ["saturation_level", "clipped_samples"]

_INTEGER_MAX = {"uint8": 255.0, "uint16": 65535.0, "uint32": 4294967295.0, "int8": 127.0, "int16": 32767.0}
# a sample within this fraction of the saturation level counts as clipped (the level's own rounding)
_SLACK = 1e-6


def saturation_level(saturation: float, fmt: str) -> float:
    """A light's ``saturation`` in the scale :func:`vidcomp.io.images.read_image` ``raw=True`` returns.

    For an integer file a saturation above 1 is a code value (65535 for a full 16-bit
    sample) and is divided by the format's largest code; otherwise it is the stored value
    itself (normalised for integer files, as stored for float files).
    """
    if saturation > 1 and fmt in _INTEGER_MAX:
        return saturation / _INTEGER_MAX[fmt]
    return float(saturation)


def clipped_samples(raw, saturation: float, fmt: str) -> np.ndarray:
    """(H, W) bool: pixels of the stored image ``raw`` (H, W, C) at or above the saturation in any channel."""
    level = saturation_level(saturation, fmt)
    return np.any(raw >= level * (1 - _SLACK), axis=2)
