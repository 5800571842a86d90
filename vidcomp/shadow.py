"""The shadow stage: the radiance scale factor P(x) = I_obj(x) / I_bg(x) (paper section 3.3).

``I_obj`` and ``I_bg`` are the object and background datasets relit under the
same lights.  With several lights P is the ratio of the superposed images (a
ratio of sums, never a sum of ratios).  P < 1 darkens the real scene (the
object's shadows), P > 1 brightens it (light the object reflects onto it).

Where the background is dark its relit value is noise-dominated and a plain
ratio explodes; vidcomp uses the regularised ratio

    P = (I_obj * I_bg + k^2) / (I_bg^2 + k^2),      k = 3 * sigma

with ``sigma`` the noise floor of the relit background.  It equals
``I_obj / I_bg`` where the background is well above the noise, tends to 1 where
both images are black (nothing can be said there: the frame is kept, as
Blender Cycles' shadow catcher does), is exactly 1 where the object changes
nothing (``I_obj == I_bg``), and is then clamped to ``[0, P_MAX]``.
"""

from __future__ import annotations

import cv2
import numba as nb
import numpy as np

from ._jit import COMPOSITING
from .dataset.stack import decode_stack

__all__ = ["shadow_ratio", "regularised_ratio", "ratio_constant", "estimate_noise", "P_MAX", "NOISE_SIGMAS",
           "active_region"]

# A real surface can brighten a scene point by interreflection several times
# over only where the scene point is already dark relative to the object's
# radiance, exactly where the ratio is least reliable; 4 keeps a white object
# beside a grey wall while stopping noise blow-ups.
P_MAX = 4.0
# The regulariser is this many noise standard deviations.
NOISE_SIGMAS = 3.0


def estimate_noise(images) -> float:
    """Noise standard deviation of images, from the median absolute Laplacian.

    Parameters
    ----------
    images : (M, H, W, C) float, linear

    Returns
    -------
    sigma : float, linear units
        ``1.4826 * median(|lap|) / sqrt(20)`` over all images and channels:
        the 4-neighbour Laplacian of white noise has standard deviation
        ``sqrt(20) * sigma``, and the median ignores edges and texture.
    """
    a = np.asarray(images, dtype=np.float32)
    lap = (4 * a[:, 1:-1, 1:-1] - a[:, :-2, 1:-1] - a[:, 2:, 1:-1] - a[:, 1:-1, :-2] - a[:, 1:-1, 2:])
    return float(1.4826 * np.median(np.abs(lap)) / np.sqrt(20.0))


def ratio_constant(noise: float) -> np.float32:
    """The regulariser ``k^2 = (NOISE_SIGMAS * noise)^2`` of the ratio (every backend's), float32."""
    return np.float32((NOISE_SIGMAS * max(float(noise), 1e-12)) ** 2)


def shadow_ratio(i_obj, i_bg, noise: float, *, out=None):
    """Regularised ``P = I_obj / I_bg`` (see the module notes).

    Parameters
    ----------
    i_obj, i_bg : (H, W, C) float32, linear
        The object and background datasets relit under the same lights.
    noise : float
        Noise standard deviation of ``i_bg`` (linear); k = NOISE_SIGMAS * noise.

    Returns
    -------
    P : (H, W, C) float32, in [0, P_MAX], finite
    """
    a = np.asarray(i_obj, np.float32)
    b = np.asarray(i_bg, np.float32)
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape), np.float32)
    return _ratio(a, b, ratio_constant(noise), np.float32(P_MAX), out=out)


@COMPOSITING(cache=False, inline="always")
def regularised_ratio(o, b, k2, pmax):
    """``(o b + k^2) / (b^2 + k^2)`` clamped to ``[0, pmax]``, in float32: the ratio at one value.

    The one definition of the ratio for the numpy path (:func:`shadow_ratio`) and the fused
    composite (:func:`vidcomp.composite.composite_fused`); the torch backend writes it on tensors.
    """
    p = (o * b + k2) / (b * b + k2)
    return min(max(p, np.float32(0.0)), pmax)


@nb.vectorize(["float32(float32, float32, float32, float32)"], cache=True)
def _ratio(o, b, k2, pmax):
    return regularised_ratio(o, b, k2, pmax)


def active_region(obj_images, bg_images, noise: float, *, mask=None, dilate: int = 2, blur: float = 1.5,
                  relative: float = 0.05, min_lights: int = 2, pairs=None):
    """Pixels where the object changes the scene (shadows, interreflections) for some dataset lights.

    Per dataset light, the difference ``I_obj - I_bg`` is smoothed (Gaussian,
    ``blur`` pixels: the noise drops by ``2 sqrt(pi) blur``, a shadow does not)
    and counts where it exceeds both ``NOISE_SIGMAS`` times the smoothed noise
    and ``relative`` times the background (render and sensor noise grow with
    the signal).  A pixel is active when that holds for at least
    ``min_lights`` lights (one light's firefly is not a shadow); the region
    excludes the object and is dilated by ``dilate`` pixels.

    Parameters
    ----------
    obj_images, bg_images : (N, H, W, C) arrays (any stack dtype: decoded per image)
    noise : float, linear;  mask : (H, W) bool or None
    pairs : (N,) int or None, the background image of each object image (default: the same index)

    Returns
    -------
    (H, W) bool
    """
    n, h, w = obj_images.shape[:3]
    votes = np.zeros((h, w), np.int32)
    thr = NOISE_SIGMAS * noise / (2.0 * np.sqrt(np.pi) * blur)
    for i in range(n):
        a = decode_stack(obj_images[i])
        b = decode_stack(bg_images[i if pairs is None else pairs[i]])
        d = cv2.GaussianBlur(a - b, (0, 0), blur)
        bb = cv2.GaussianBlur(b, (0, 0), blur)
        d = d.reshape(h, w, -1)
        bb = bb.reshape(h, w, -1)
        votes += np.any(np.abs(d) > np.maximum(thr, relative * bb), axis=2)
    changed = votes >= min(min_lights, n)
    if mask is not None:
        changed &= ~mask
    if dilate > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate + 1, 2 * dilate + 1))
        changed = cv2.dilate(changed.astype(np.uint8), kernel) > 0
    return changed
