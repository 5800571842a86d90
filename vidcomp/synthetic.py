"""Analytic scenes with exact ground truth, for tests and benchmarks.

A sphere (Lambertian or Phong) in front of a Lambertian wall, seen by a
pinhole camera at the origin; lights on a sphere around the object.  Every
pixel's radiance under any point or directional light is computed in closed
form, cast shadows of the sphere on the wall included, so relighting can be
checked against truth rather than against itself.

Units: metres; radiance in dataset-light units (a unit point light at the
light-surface radius gives irradiance 1 at the centre).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .dataset.format import Dataset, backproject
from .lights import PointLight

__all__ = ["AnalyticScene", "quarter_sphere_directions", "angles_to_dirs", "make_dataset"]


def quarter_sphere_directions(step_deg: float, *, hole: tuple | None = None) -> np.ndarray:
    """Unit directions on a grid over the upper front quarter sphere.

    Azimuth ``a`` in (-90, 90) degrees about the camera's -z axis, elevation
    ``e`` in (0, 90) degrees upwards (-y), at cell centres ``step_deg`` apart.
    ``hole = (a0, a1, e0, e1)`` degrees leaves a block unsampled.

    Returns (N, 3) float64: ``(cos e sin a, -sin e, -cos e cos a)``.
    """
    a = np.arange(-90 + step_deg / 2, 90, step_deg)
    e = np.arange(step_deg / 2, 90, step_deg)
    aa, ee = np.meshgrid(a, e)
    aa, ee = aa.ravel(), ee.ravel()
    if hole is not None:
        a0, a1, e0, e1 = hole
        keep = ~((aa > a0) & (aa < a1) & (ee > e0) & (ee < e1))
        aa, ee = aa[keep], ee[keep]
    return angles_to_dirs(aa, ee)


def angles_to_dirs(az_deg, el_deg):
    a, e = np.radians(az_deg), np.radians(el_deg)
    return np.stack([np.cos(e) * np.sin(a), -np.sin(e), -np.cos(e) * np.cos(a)], axis=-1)


@dataclass
class AnalyticScene:
    """Sphere of ``sphere_radius`` at ``sphere_center`` before a wall at ``z = wall_z``."""
    width: int = 160
    height: int = 120
    f: float = 220.0
    sphere_center: tuple = (0.0, 0.0, 1.0)
    sphere_radius: float = 0.15
    wall_z: float | None = 1.25
    light_radius: float = 0.6
    brdf: str = "lambert"        # or "phong"
    albedo: float = 0.7
    wall_albedo: float = 0.5
    ks: float = 0.5
    shininess: float = 20.0

    @property
    def K(self):
        return np.array([[self.f, 0, (self.width - 1) / 2], [0, self.f, (self.height - 1) / 2], [0, 0, 1.0]])

    @property
    def center(self):
        return np.asarray(self.sphere_center, float)

    def geometry(self):
        """depth (H, W) float32 (NaN: no geometry), normals (H, W, 3), on_sphere (H, W) bool."""
        h, w = self.height, self.width
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        rays = np.stack([(u - self.K[0, 2]) / self.f, (v - self.K[1, 2]) / self.f, np.ones_like(u)], -1)
        c, r = self.center, self.sphere_radius
        # |t d - c|^2 = r^2
        a = np.sum(rays * rays, -1)
        b = -2 * rays @ c
        cc = c @ c - r * r
        disc = b * b - 4 * a * cc
        t_s = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
        on = np.isfinite(t_s)
        t_w = np.full_like(t_s, np.inf) if self.wall_z is None else self.wall_z / rays[..., 2]
        t = np.where(on, t_s, t_w)
        pts = rays * t[..., None]
        n = np.where(on[..., None], (pts - c) / r, np.array([0, 0, -1.0]))
        depth = np.where(np.isfinite(t), pts[..., 2], np.nan).astype(np.float32)
        return depth, n, on

    def radiance(self, light) -> np.ndarray:
        """(H, W, 1) float32 radiance under one point or directional light."""
        depth, n, on = self.geometry()
        pts = backproject(np.nan_to_num(depth, nan=0.0), self.K).astype(np.float64)
        valid = np.isfinite(depth)
        if isinstance(light, PointLight):
            to_l = light.position - pts
            d2 = np.sum(to_l * to_l, -1)
            l = to_l / np.sqrt(d2)[..., None]
            irr = float(np.mean(light.intensity)) * self.light_radius ** 2 / d2
            dist = np.sqrt(d2)
        else:
            l = np.broadcast_to(light.direction, pts.shape)
            irr = float(np.mean(light.intensity)) * np.ones(pts.shape[:2])
            dist = np.full(pts.shape[:2], np.inf)
        cos = np.maximum(np.sum(n * l, -1), 0.0)
        viewdir = -pts / np.maximum(np.linalg.norm(pts, axis=-1, keepdims=True), 1e-12)
        albedo = np.where(on, self.albedo, self.wall_albedo)
        val = albedo * cos
        if self.brdf == "phong":
            refl = 2 * np.sum(n * l, -1)[..., None] * n - l
            spec = self.ks * np.maximum(np.sum(refl * viewdir, -1), 0.0) ** self.shininess
            val = val + np.where(on & (cos > 0), spec, 0.0)
        # cast shadow of the sphere on the wall: does the segment to the light meet the sphere?
        oc = pts - self.center
        b = np.sum(oc * l, -1)
        cc = np.sum(oc * oc, -1) - self.sphere_radius ** 2
        disc = b * b - cc
        t_hit = -b - np.sqrt(np.maximum(disc, 0))
        shadow = (~on) & (disc > 0) & (t_hit > 1e-9) & (t_hit < dist)
        val = np.where(shadow | ~valid, 0.0, val * irr)
        return val[..., None].astype(np.float32)

    def render(self, lights) -> np.ndarray:
        """Truth under several superposed lights: (H, W, 1) float32, linear."""
        out = np.zeros((self.height, self.width, 1), np.float32)
        for light in lights:
            out += self.radiance(light)
        return out


def make_dataset(scene: AnalyticScene, dirs, *, with_depth: bool = True, radius: float | None = None) -> Dataset:
    """An in-memory illumination dataset of ``scene`` with lights at ``dirs`` on its light sphere, or on a
    sphere of ``radius`` about the same centre (the light unit stays the scene's: a second surface's
    dataset of the same light source, as ``vidcomp depth`` takes)."""
    dirs = np.asarray(dirs, float)
    radius = scene.light_radius if radius is None else float(radius)
    positions = scene.center + radius * dirs
    images = np.stack([scene.radiance(PointLight(p, np.ones(1))) for p in positions])
    depth, _, on = scene.geometry()
    return Dataset(Path("<analytic>"), scene.width, scene.height, scene.K, scene.center, radius,
                   False, positions, images, depth if with_depth else None, on, None, [])
