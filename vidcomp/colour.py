"""Transfer functions (IEC 61966-2-1, sRGB) and the two colour states vidcomp knows.

===========  ======================  ======================
function     domain                  range
===========  ======================  ======================
eotf_sRGB    encoded value [0, 1]    linear value [0, 1]
eotf_inverse linear value [0, inf)   encoded value [0, inf)
===========  ======================  ======================

Values outside [0, 1] are extended: negatives clamp to 0, the linear part
above 1 continues the power law, so HDR values survive a round trip.

References
----------
IEC 61966-2-1:1999, Multimedia systems and equipment - Colour measurement and
management - Part 2-1: Default RGB colour space - sRGB.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError

__all__ = ["TRANSFER_FUNCTIONS", "eotf_sRGB", "eotf_inverse_sRGB", "to_linear", "from_linear",
           "validate_transfer", "SRGB8", "srgb8_levels", "gray_level_difference"]

TRANSFER_FUNCTIONS = ("linear", "srgb")


def validate_transfer(name: str, where: str = "color") -> str:
    """Return ``name`` lower-cased if it is a known transfer function."""
    n = str(name).lower()
    if n not in TRANSFER_FUNCTIONS:
        raise InputError(where, f"unknown transfer function {name!r}; valid: {', '.join(TRANSFER_FUNCTIONS)}")
    return n


def eotf_sRGB(v):
    """sRGB encoded -> linear.  ``v`` : array, float; returns float32."""
    v = np.maximum(np.asarray(v, dtype=np.float32), 0.0)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)


def eotf_inverse_sRGB(L):
    """Linear -> sRGB encoded.  ``L`` : array, float; returns float32."""
    L = np.maximum(np.asarray(L, dtype=np.float32), 0.0)
    return np.where(L <= 0.0031308, L * 12.92, 1.055 * L ** (1 / 2.4) - 0.055).astype(np.float32)


# an 8-bit sRGB code's linear value (decode table; float32)
SRGB8 = eotf_sRGB(np.arange(256) / 255.0)


def to_linear(v, transfer: str):
    """Decode values stored with ``transfer`` into linear light."""
    return eotf_sRGB(v) if transfer == "srgb" else np.asarray(v, dtype=np.float32)


def from_linear(L, transfer: str):
    """Encode linear light with ``transfer``."""
    return eotf_inverse_sRGB(L) if transfer == "srgb" else np.asarray(L, dtype=np.float32)


def srgb8_levels(linear, mask):
    """8-bit sRGB levels, unrounded, of a linear image's pixels in ``mask``: (n, C) float32 in [0, 255].

    ``linear`` : (H, W, C) float, linear;  ``mask`` : (H, W) bool.  Values above 1 count as 1.
    """
    return np.clip(eotf_inverse_sRGB(np.minimum(linear[mask], 1.0)), 0, 1) * np.float32(255.0)


def gray_level_difference(a, b, mask) -> float:
    """Mean absolute difference of two linear images in 8-bit sRGB levels over ``mask`` (0 for an empty mask).

    The error measure of the relighting methods (``auto``'s tolerance, the tests, the benchmarks).
    """
    d = np.abs(srgb8_levels(a, mask) - srgb8_levels(b, mask))
    return float(d.mean()) if d.size else 0.0
