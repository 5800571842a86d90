"""Compositing (paper section 3.3): the relit object and its effect on the scene, into a frame.

In linear light, per pixel:

* object pixels take the relit object (``alpha``: the mask, feathered at its edge);
* active-region pixels take the frame scaled by P (shadows, interreflections);
* every other pixel is the input frame, unchanged bit for bit.

``out = alpha * obj + (1 - alpha) * frame * P`` inside the union of the two
regions; the encoded input values everywhere else.
"""

from __future__ import annotations

import numpy as np

from .colour import eotf_inverse_sRGB, eotf_sRGB

__all__ = ["feather", "composite_frame", "encode_u8", "decode_u8"]

FEATHER_SIGMA = 0.8  # pixels: the mask edge becomes a ~2-pixel ramp, below any visible seam


def feather(mask, sigma: float = FEATHER_SIGMA):
    """Soft object matte: 1 inside the mask, a Gaussian ramp across its edge.  (H, W) float32."""
    import cv2
    m = mask.astype(np.float32)
    if sigma <= 0:
        return m
    soft = cv2.GaussianBlur(m, (0, 0), sigma)
    core = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    return np.where(core, 1.0, soft).astype(np.float32)


def decode_u8(frame_u8, transfer: str):
    """8-bit encoded frame -> linear float32."""
    v = frame_u8.astype(np.float32) / 255.0
    return eotf_sRGB(v) if transfer == "srgb" else v


def encode_u8(linear, transfer: str):
    """Linear float -> 8-bit encoded (rounded, clipped)."""
    v = eotf_inverse_sRGB(linear) if transfer == "srgb" else np.asarray(linear, np.float32)
    return np.clip(np.rint(v * 255.0), 0, 255).astype(np.uint8)


def composite_frame(frame_u8, obj, P, alpha, region, *, transfer: str = "srgb"):
    """Composite one frame.

    Parameters
    ----------
    frame_u8 : (H, W, 3) uint8, encoded with ``transfer``
    obj : (H, W, 3) float32, linear      the relit object
    P : (H, W, 3) float32                the shadow ratio
    alpha : (H, W) float32 in [0, 1]     feathered object matte
    region : (H, W) bool                 pixels that may change: alpha > 0 or active region
    transfer : {'srgb', 'linear'}        how the frame's values are encoded

    Returns
    -------
    out : (H, W, 3) uint8; equal to ``frame_u8`` outside ``region``
    """
    out = frame_u8.copy()
    ys, xs = np.nonzero(region)
    f = decode_u8(frame_u8[ys, xs], transfer)
    a = alpha[ys, xs, None]
    c = a * obj[ys, xs] + (1.0 - a) * f * P[ys, xs]
    out[ys, xs] = encode_u8(c, transfer)
    return out
