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

__all__ = ["light_set", "expand_lights", "output_channels", "emission_factor", "fixed_distance_scale",
           "accumulate_coefficients", "refuse_point_lights", "MIN_DISTANCE_FRACTION"]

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
            refuse_point_lights([light], "lights")
        elif isinstance(light, EnvironmentLight):
            continue  # pre-integrated separately (environment.py)
        elif isinstance(light, (PointLight, DirectionalLight)):
            out.append(light)
        else:
            raise TypeError(f"not a light: {light!r}")
    return out


def refuse_point_lights(lights, where) -> None:
    """A distant-light dataset's lights have no distance: an InputError (naming ``where``) for a point light."""
    for light in lights:
        if isinstance(light, PointLight):
            raise InputError(where, f"holds a point light (at {light.position.tolist()}), which needs light "
                                    "distances; the dataset's lights are distant (directions only): give "
                                    "directional lights")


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


def fixed_distance_scale(r, kind, dist, normal, q, rd) -> np.ndarray:
    """Fixed-distance factors of the images at distances ``r`` from the centre, for one light.

    Each image's own inverse square about the centre: ``|C - L_i|^2 / |C - L|^2`` for a point light
    (``kind`` 0, at ``dist``, times its emission towards ``q``); ``r^2 / rd^2`` for a directional light,
    ``rd`` the interpolated radius of the images used.
    """
    if kind == 0:
        return r ** 2 / dist ** 2 * emission_factor(normal, q / max(np.linalg.norm(q), 1e-300))
    return r ** 2 / rd ** 2


def accumulate_coefficients(pairs_per_light, inten):
    """Per light ``k``, pairs ``(image, weight)``, times the light's intensity ``inten[k]`` (C,), summed per
    image: ``(idx (K,) int64, coef (K, C) float32)``, the superposition's coefficients."""
    coef = {}
    for k, pairs in enumerate(pairs_per_light):
        for i, s in pairs:
            if s != 0.0:
                coef[i] = coef.get(i, 0.0) + s * inten[k].astype(np.float64)
    idx = np.array(sorted(coef), dtype=np.int64)
    return idx, np.array([coef[i] for i in idx], dtype=np.float32).reshape(len(idx), inten.shape[1])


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
    fb_w = np.zeros((n, 3))
    for k in range(n):
        r = np.linalg.norm(tri.rel[idx[k]], axis=1)
        rd[k] = float(w[k] @ r)
        fb_w[k] = w[k] * fixed_distance_scale(r, kinds[k], dist[k], nrm[k], q[k], rd[k])
    return LightSet(kinds, vec, nrm, rd, inten, q, dist, np.ascontiguousarray(idx), fb_w, outside.astype(bool),
                    float(dmin))
