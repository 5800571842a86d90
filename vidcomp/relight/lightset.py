"""Novel lights as the relighting methods take them: point and directional lights as arrays.

Area lights become their samples (point lights); environment lights are
handled apart (:mod:`vidcomp.relight.environment`).  Every light also gets
its fixed-distance weights: the triangle its direction from the object's
centre falls in, and each corner's inverse square about the centre.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..lights import AreaLight, DirectionalLight, EnvironmentLight, PointLight
from .kernels import LightSet

__all__ = ["light_set", "expand_lights", "output_channels", "emission_factor", "MIN_DISTANCE_FRACTION"]

# Lights nearer to a surface point than this fraction of the light-sphere radius
# count as that far: the inverse-square factor is then capped at ~1e4 x the
# dataset's own, and a light closer than that to a surface is outside what a
# dataset sampled at the sphere can represent.
MIN_DISTANCE_FRACTION = 0.01


def expand_lights(tri, lights, *, distant: bool = False):
    """Point and directional lights only: area lights become their samples, environment lights are left out.

    ``tri`` is the dataset's :class:`LightTriangulation` (its spacing sets the area lights' sampling).
    ``distant``: the dataset's lights are directions (docs/formats.md 2), which hold no distance: an area
    light becomes a bundle of directional lights, its samples seen from the object (the origin), each
    with its share of the intensity; a point light is refused (:class:`InputError`).
    """
    out = []
    for light in lights:
        if isinstance(light, AreaLight):
            samples = light.samples(tri.center, tri.spacing)
            if distant:
                samples = [DirectionalLight(s.position - tri.center, s.intensity) for s in samples]
            out.extend(samples)
        elif isinstance(light, PointLight) and distant:
            raise InputError("lights", f"a point light (at {light.position.tolist()}) needs light distances; "
                                       "this dataset's lights are distant (directions only): give a "
                                       "directional light")
        elif isinstance(light, EnvironmentLight):
            continue  # pre-integrated separately (environment.py)
        elif isinstance(light, (PointLight, DirectionalLight)):
            out.append(light)
        else:
            raise TypeError(f"not a light: {light!r}")
    return out


def output_channels(dataset_channels: int, lights) -> int:
    """3 when the dataset or any light's intensity is RGB, else 1."""
    return 3 if dataset_channels == 3 or any(np.asarray(l.intensity).size == 3 for l in lights) else 1


def emission_factor(normal, direction) -> float:
    """A Lambertian emitter's factor towards unit ``direction`` (from it, away): ``4 max(0, -normal . direction)``.

    1 for an isotropic light (``normal`` all zero).  4 = 4 pi / pi: the
    emitter radiates the total power of an isotropic light of the same
    intensity (:class:`vidcomp.lights.PointLight`).  The kernels' form is
    :func:`vidcomp.relight.kernels._pixel.emission`.
    """
    if not np.any(normal):
        return 1.0
    return 4.0 * max(0.0, -float(np.dot(normal, direction)))


def light_set(tri, lights, cout: int) -> LightSet:
    """Per-light arrays for the kernels, with fixed-distance (centre) weights.

    Parameters
    ----------
    tri : LightTriangulation;  lights : list of PointLight and DirectionalLight (:func:`expand_lights`)
    cout : int, output channels

    Returns
    -------
    LightSet
    """
    n = len(lights)
    kinds = np.zeros(n, np.int64)
    vec = np.zeros((n, 3))
    nrm = np.zeros((n, 3))
    rd = np.zeros(n)
    inten = np.zeros((n, cout), np.float32)
    q = np.zeros((n, 3))
    dmin = MIN_DISTANCE_FRACTION * tri.radius
    dist = np.ones(n)
    for k, light in enumerate(lights):
        inten[k] = np.broadcast_to(light.intensity, (cout,)) if light.intensity.size in (1, cout) else light.intensity[:cout]
        if isinstance(light, PointLight):
            vec[k] = light.position - tri.center
            d = np.linalg.norm(vec[k])
            dist[k] = max(d, dmin)
            q[k] = vec[k] if d > 1e-12 * tri.radius else (0.0, 0.0, -1.0)
            if light.emission_normal is not None:
                nrm[k] = light.emission_normal
        else:
            kinds[k] = 1
            vec[k] = light.direction
            q[k] = light.direction
    idx, w, outside = tri.locate(q)
    # fixed-distance weights: each corner's own inverse square about the centre,
    # |C - L_i|^2 / |C - L|^2 (directional: / rd^2, rd the interpolated radius)
    fb_w = np.zeros((n, 3))
    for k in range(n):
        r = np.linalg.norm(tri.rel[idx[k]], axis=1)
        rd[k] = float(w[k] @ r)
        if kinds[k] == 0:
            scale = r ** 2 / dist[k] ** 2 * emission_factor(nrm[k], q[k] / max(np.linalg.norm(q[k]), 1e-300))
        else:
            scale = r ** 2 / rd[k] ** 2
        fb_w[k] = w[k] * scale
    return LightSet(kinds, vec, nrm, rd, inten, q, dist, np.ascontiguousarray(idx), fb_w, outside.astype(bool),
                    float(dmin))
