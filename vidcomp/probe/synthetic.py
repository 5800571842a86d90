"""Synthetic fisheye probe frames with known truth (for tests and benchmarks).

Each light is a radially symmetric Gaussian lobe of angular width ``spread``
around its direction whose radiance integrates to its intensity over the
sphere (so the detector's integrated intensity has a known answer), on a dim
sky-like environment, with sensor noise, a black border outside the image
circle, and optional clipping (8-bit sRGB encoding).
"""

from __future__ import annotations

import math

import numpy as np

from .lens import Lens

__all__ = ["fisheye_lens", "render_probe"]


def fisheye_lens(size=640, fov_deg=190.0, model="fisheye", xi=1.2) -> Lens:
    """An equidistant-ish Kannala-Brandt lens (or a Mei lens) filling a square frame with its circle."""
    half = math.radians(fov_deg / 2)
    if model == "fisheye":
        D = np.array([-0.02, 0.004, -0.0008, 0.0001])
        t2 = half * half
        td = half * (1 + t2 * (D[0] + t2 * (D[1] + t2 * (D[2] + t2 * D[3]))))
        f = (size / 2 - 4) / td
        K = np.array([[f, 0.0, size / 2 - 0.5 + 1.3], [0.0, f * 1.002, size / 2 - 0.5 - 0.8], [0, 0, 1]])
        return Lens("fisheye", K, D, (size, size))
    D = np.array([-0.05, 0.01, 0.0005, -0.0003])
    lens = Lens("omnidir", np.eye(3), D, (size, size), xi=xi)
    x = math.sin(half) / (math.cos(half) + xi)
    r2 = x * x
    xd = x * (1 + D[0] * r2 + D[1] * r2 * r2)
    f = (size / 2 - 4) / xd
    lens.K = np.array([[f, 0.0, size / 2 - 0.5 + 1.3], [0.0, f * 1.002, size / 2 - 0.5 - 0.8], [0, 0, 1]])
    return lens


def render_probe(lens: Lens, lights, *, spread_deg=0.8, ambient=0.01, noise=0.002, rng=None, exposure=1.0):
    """A linear probe frame.

    Parameters
    ----------
    lights : list of (direction (3,) probe frame, intensity float or (3,))
    spread_deg : float, the lobe's angular standard deviation

    Returns
    -------
    frame : (H, W, 3) float32, linear (0 outside the image circle)
    """
    rng = np.random.default_rng(0) if rng is None else rng
    w, h = lens.size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    d = lens.unproject(np.stack([u, v], -1))
    (cu, cv), cr = lens.image_circle()
    inside = ((u - cu) ** 2 + (v - cv) ** 2 <= (cr - 1) ** 2) & np.all(np.isfinite(d), -1)
    d = np.where(inside[..., None], d, [0, 0, 1.0])
    s = math.radians(spread_deg)
    frame = np.zeros((h, w, 3))
    frame += ambient * (0.6 + 0.4 * np.clip(-d[..., 1:2], 0, 1)) * np.array([0.8, 0.9, 1.0])
    for direction, inten in lights:
        ld = np.asarray(direction, float)
        ld = ld / np.linalg.norm(ld)
        ang = np.arccos(np.clip(d @ ld, -1, 1))
        lobe = np.exp(-0.5 * (ang / s) ** 2) / (2 * math.pi * s * s)
        frame += lobe[..., None] * np.broadcast_to(np.asarray(inten, float), (3,))
    frame = frame * exposure + rng.normal(0, noise, frame.shape)
    frame = np.where(inside[..., None], np.maximum(frame, 0), 0)
    return frame.astype(np.float32)
