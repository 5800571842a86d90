"""Environment lighting: a whole fisheye radiance map as the incident field, pre-integrated per dataset light.

Every probe pixel inside the image circle is a distant light: radiance x its
solid angle, from its direction (through the lens model, rotated by ``R``
into the scene frame).  Relighting is linear, so the map reduces once to one
coefficient per dataset light (that light's share of the map: the
barycentric weights of every pixel's direction, summed), and relighting
under the map is a superposition of dataset images like any other light.
The probe is first reduced to blocks of about half the dataset's angular
light spacing (radiance x solid angle summed per block), which changes no
coefficient beyond the interpolation's own resolution.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..errors import InputError
from ..io.images import read_image
from ..probe.lens import load_lens

__all__ = ["environment_coefficients"]


def _probe_radiance(light):
    lens = load_lens(light.calib)
    img = read_image(light.image)  # float files linear, 8-bit sRGB (docs/formats.md 4)
    if (img.shape[1], img.shape[0]) != tuple(lens.size):
        raise InputError(light.image, f"probe is {img.shape[1]}x{img.shape[0]}, the calibration "
                                      f"{light.calib} is for {lens.size[0]}x{lens.size[1]}")
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    return lens, img[..., :3].astype(np.float64)


def environment_coefficients(tri, light, cout, cache):
    """(idx (K,), coef (K, cout), outside_fraction) for one environment light.

    ``tri`` is the dataset's LightTriangulation; ``cache`` a dict that keeps each
    map's reduction (keyed by the files and their times).  The fraction is the
    share of the map's energy whose direction lies outside the sampled region
    (projected onto its edge, as for any light).
    """
    key = (os.fspath(light.image), os.stat(light.image).st_mtime_ns, os.fspath(light.calib),
           os.stat(light.calib).st_mtime_ns)
    if key not in cache:
        lens, rad = _probe_radiance(light)
        h, w = rad.shape[:2]
        (cu, cv), cr = lens.image_circle()
        omega = lens.solid_angle_map()
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        inside = ((u - cu) ** 2 + (v - cv) ** 2 <= cr ** 2) & np.isfinite(omega)
        energy = np.where(inside[..., None], rad * np.nan_to_num(omega)[..., None], 0.0)
        # blocks of about half the light spacing: sum the energy, keep its energy-weighted direction
        px_deg = math.degrees(float(np.nanmedian(np.sqrt(omega[inside])))) or 1.0
        b = max(1, int(math.degrees(tri.spacing) / 2 / px_deg))
        hb, wb = h // b * b, w // b * b
        dirs = lens.to_scene(lens.unproject(np.stack([u, v], -1)))
        dirs = np.where(inside[..., None], np.nan_to_num(dirs), 0.0)
        e = energy[:hb, :wb].reshape(hb // b, b, wb // b, b, 3).sum((1, 3))
        lum = energy[:hb, :wb].sum(2)
        dsum = (dirs[:hb, :wb] * lum[..., None]).reshape(hb // b, b, wb // b, b, 3).sum((1, 3))
        e, dsum = e.reshape(-1, 3), dsum.reshape(-1, 3)
        keep = (np.linalg.norm(dsum, axis=1) > 0) & (e.sum(1) > 0)
        e, d = e[keep], dsum[keep] / np.linalg.norm(dsum[keep], axis=1, keepdims=True)
        idx, wts, flags = tri.locate(d)
        r = np.linalg.norm(tri.rel, axis=1)
        rd = np.sum(wts * r[idx], axis=1)
        scale = wts * r[idx] ** 2 / rd[:, None] ** 2   # directional: each corner's own inverse square
        coef = np.zeros((len(tri.rel), 3))
        for k in range(3):
            np.add.at(coef, idx[:, k], scale[:, k:k + 1] * e)
        outside = float(e[flags.astype(bool)].sum() / max(e.sum(), 1e-300))
        cache[key] = (coef, outside)
    coef, outside = cache[key]
    inten = np.broadcast_to(light.intensity, (3,)) if light.intensity.size in (1, 3) else light.intensity[:3]
    c = coef * inten
    if cout == 1:
        c = c.mean(axis=1, keepdims=True)
    used = np.nonzero(np.any(c != 0, axis=1))[0]
    return used, c[used].astype(np.float32), outside
