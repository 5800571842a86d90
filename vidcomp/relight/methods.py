"""The relighting methods, by name, and :func:`relight` which applies them.

=============  ==========================================================
``nearest``    the one dataset image whose light is closest in direction
               (from the object's centre), scaled by the inverse square
``barycentric`` the three dataset images around the light's direction from
               the object's centre, interpolated; fixed-distance assumption
``depth``      per pixel: the ray from the surface point P through the light
               meets the triangulated light surface at L_s; the three corner
               images are interpolated there and scaled by
               ``|P - L_s|^2 / |P - L|^2`` (paper section 2)
``auto``       the cheapest of these whose image differs from ``depth`` (or,
               without a depth map, from ``barycentric``) by at most the
               tolerance, measured on a sub-sampled grid inside the mask
=============  ==========================================================
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from ..colour import eotf_inverse_sRGB
from ..errors import InputError
from ..lights import AreaLight, DirectionalLight, EnvironmentLight, PointLight
from .kernels import CLAMPED, MISSED, NO_DEPTH, OUTSIDE, depth_relight, flag_counts, superpose, superpose_sub

__all__ = ["relight", "RelightInfo", "METHODS", "validate_method", "MIN_DISTANCE_FRACTION",
           "AUTO_TOLERANCE", "AUTO_STEP", "expand_lights"]

log = logging.getLogger("vidcomp")

METHODS = ("nearest", "barycentric", "depth", "auto")
# Lights nearer to a surface point than this fraction of the light-sphere radius
# count as that far: the inverse-square factor is then capped at ~1e4 x the
# dataset's own, and a light closer than that to a surface is outside what a
# dataset sampled at the sphere can represent.
MIN_DISTANCE_FRACTION = 0.01
# auto: default tolerance, mean absolute difference in 8-bit sRGB gray levels
# inside the mask, below what a viewer sees in a still (about 1 level).
AUTO_TOLERANCE = 1.0
# auto: evaluate the candidates on every AUTO_STEP-th pixel (1/16 of the cost).
AUTO_STEP = 4
# auto: a candidate's sub-sampled mean plus this many standard errors must be within the tolerance.
AUTO_MARGIN = 3.0


def validate_method(name: str) -> str:
    """Return ``name`` if it is a relighting method, else raise listing the valid ones."""
    if name not in METHODS:
        raise InputError("--method", f"unknown method {name!r}; valid: {', '.join(METHODS)}")
    return name


@dataclass
class RelightInfo:
    """What :func:`relight` did.

    method : str                      the method used (auto resolved)
    flags : (H, W) uint8 or None      per-pixel OR over lights of OUTSIDE (1),
                                      NO_DEPTH (2), CLAMPED (4), MISSED (8); depth method only
    light_outside : (L,) bool         per light (after area expansion): its direction
                                      from the centre lies outside the sampled region
    auto_errors : dict                method -> measured difference (gray levels), auto only
    notes : list of str
    """
    method: str
    flags: np.ndarray | None = None
    light_outside: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    auto_errors: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


def expand_lights(dataset, lights):
    """Point and directional lights only: area lights become their samples."""
    out = []
    for light in lights:
        if isinstance(light, AreaLight):
            out.extend(light.samples(dataset.center, dataset.triangulation.spacing))
        elif isinstance(light, EnvironmentLight):
            continue  # pre-integrated separately (environment.py)
        elif isinstance(light, (PointLight, DirectionalLight)):
            out.append(light)
        else:
            raise TypeError(f"not a light: {light!r}")
    return out


def _light_arrays(dataset, lights, cout):
    """Per-light arrays for the kernels, with fixed-distance (centre) weights."""
    tri = dataset.triangulation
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
            scale = r ** 2 / dist[k] ** 2
            if nrm[k].any():
                scale = scale * 4.0 * max(0.0, -float(nrm[k] @ q[k]) / max(np.linalg.norm(q[k]), 1e-300))
        else:
            scale = r ** 2 / rd[k] ** 2
        fb_w[k] = w[k] * scale
    return {"kinds": kinds, "vec": vec, "nrm": nrm, "rd": rd, "inten": inten, "q": q, "dist": dist,
            "fb_idx": np.ascontiguousarray(idx), "fb_w": fb_w, "outside": outside.astype(bool)}


def _fixed(dataset, la, method):
    """Coefficients per dataset image for nearest / barycentric: (idx (K,), coef (K, C))."""
    tri = dataset.triangulation
    n, cout = la["inten"].shape
    coef = {}
    for k in range(n):
        if method == "nearest":
            qn = la["q"][k] / np.linalg.norm(la["q"][k])
            i = int(np.argmax(tri.dirs @ qn))
            if la["kinds"][k] == 0:
                s = float(np.linalg.norm(tri.rel[i])) ** 2 / la["dist"][k] ** 2
                if la["nrm"][k].any():
                    s *= 4.0 * max(0.0, -float(la["nrm"][k] @ qn))
            else:
                s = 1.0
            pairs = [(i, s)]
        else:
            pairs = zip(la["fb_idx"][k].tolist(), la["fb_w"][k].tolist())
        for i, s in pairs:
            if s != 0.0:
                coef[i] = coef.get(i, 0.0) + s * la["inten"][k].astype(np.float64)
    idx = np.array(sorted(coef), dtype=np.int64)
    return idx, np.array([coef[i] for i in idx], dtype=np.float32).reshape(len(idx), cout)


def _output_channels(dataset, lights):
    return 3 if dataset.channels == 3 or any(np.asarray(l.intensity).size == 3 for l in lights) else 1


def _run(dataset, la, method, *, step=1):
    if method == "depth":
        out, flags = depth_relight(dataset.images, dataset.points, dataset.triangulation, la, step=step,
                                   dmin=MIN_DISTANCE_FRACTION * dataset.triangulation.radius,
                                   planar=dataset.points_planar)
        return out, flags
    return _superposition(dataset, *_fixed(dataset, la, method), step=step), None


def _superposition(dataset, idx, coef, *, step=1):
    """``sum_j coef[j] * image[idx[j]]`` from the dataset's images, or from its PCA when it has one."""
    stack = dataset.images
    compressed = getattr(dataset, "compressed", None)
    if compressed is not None:  # superpose k + 1 principal images instead of the dataset's own
        stack, coef = compressed.superposition(idx, coef)
        idx = np.arange(len(stack))
    if step > 1:  # auto's sub-sampled evaluation: read only the pixels it compares
        return superpose_sub(stack, idx, coef, step)
    return superpose(stack, idx, coef)


def _levels(a, mask):
    """8-bit sRGB levels (unrounded, clipped to 0..255) of a linear image's pixels in ``mask``: (n, C)."""
    return np.clip(eotf_inverse_sRGB(np.minimum(a[mask], 1.0)), 0, 1) * np.float32(255.0)


def _gray_levels(a, b, mask):
    """Mean absolute difference of two linear images in 8-bit sRGB levels, over ``mask``."""
    d = np.abs(_levels(a, mask) - _levels(b, mask))
    return float(d.mean()) if d.size else 0.0


def relight(dataset, lights, *, method: str = "auto", tolerance: float = AUTO_TOLERANCE,
            return_info: bool = False):
    """Image of the dataset's object under novel lights.

    Parameters
    ----------
    dataset : Dataset
        From :func:`vidcomp.load_dataset`.
    lights : list of PointLight, DirectionalLight, AreaLight
        Superposed; intensities relative to one dataset light.
    method : {'auto', 'nearest', 'barycentric', 'depth'}
    tolerance : float
        For ``auto``: the largest mean absolute difference from the reference
        (``depth``, or ``barycentric`` without a depth map), in 8-bit sRGB gray
        levels inside the object mask, that a cheaper method may have.
    return_info : bool
        Also return a :class:`RelightInfo`.

    Returns
    -------
    image : (H, W, C) float32, linear
        C is 3 when the dataset or any intensity is RGB, else the dataset's.
        Never NaN or inf; non-negative for non-negative datasets.
    info : RelightInfo, when ``return_info``

    Notes
    -----
    Lights whose direction lies outside the sampled region use the nearest
    point of the region (a warning says so; ``info.light_outside`` and the
    OUTSIDE flag mark them).  Pixels without depth use the fixed-distance
    weights (NO_DEPTH flag).  A light within ``MIN_DISTANCE_FRACTION`` of the
    light-sphere radius of a surface point counts as that far (CLAMPED).

    References
    ----------
    Koudelka, Magda, Belhumeur, Kriegman, "Image-based modeling and rendering
    of surfaces with arbitrary BRDFs", CVPR 2001, section 2.
    """
    validate_method(method)
    pts = expand_lights(dataset, lights)
    envs = [l for l in lights if isinstance(l, EnvironmentLight)]
    cout = 3 if envs else _output_channels(dataset, pts)
    h, w = dataset.height, dataset.width
    env_img = None
    env_notes = []
    if envs:
        from .environment import environment_coefficients
        env_img = np.zeros((h, w, cout), np.float32)
        for env in envs:
            idx, coef, outside = environment_coefficients(dataset, env, cout)
            env_img += _superposition(dataset, idx, coef)
            if outside > 0.01:
                env_notes.append(f"{100 * outside:.0f}% of the environment's energy ({env.image}) comes from "
                                 f"outside the sampled region: projected onto its edge")
    if not pts:
        out = env_img if env_img is not None else np.zeros((h, w, cout), np.float32)
        info = RelightInfo("barycentric" if envs and method == "auto" else
                           ("nearest" if method == "auto" else method), notes=env_notes)
        return (out, info) if return_info else out
    la = _light_arrays(dataset, pts, cout)
    info = RelightInfo(method, light_outside=la["outside"])
    if la["outside"].any():
        msg = (f"{int(la['outside'].sum())} of {len(pts)} lights lie outside the sampled region: "
               f"projected onto its nearest edge")
        log.warning(msg)
        info.notes.append(msg)
    if method == "depth" and dataset.points is None:
        raise InputError(dataset.root / "dataset.json", "method 'depth' needs a depth map; the dataset has none")
    if method == "auto":
        method = _choose(dataset, la, tolerance, info)
        info.method = method
    out, flags = _run(dataset, la, method)
    if env_img is not None:
        out += env_img
        info.notes.extend(env_notes)
    info.flags = flags
    if flags is not None:
        counts, in_mask = flag_counts(flags, dataset.mask)  # bits 1, 2, 4, 8
        for bit, what in ((NO_DEPTH, "have no depth (fixed-distance weights used)"),
                          (CLAMPED, f"are nearer a light than {MIN_DISTANCE_FRACTION:g} x radius (clamped)"),
                          (MISSED, "lie outside the light surface (fixed-distance weights used)"),
                          (OUTSIDE, "see a light outside the sampled region (projected)")):
            b = bit.bit_length() - 1
            count = int(counts[b])
            if count and not (bit == NO_DEPTH and dataset.mask is not None and in_mask[b] == 0):
                info.notes.append(f"{count} pixels {what}")
    return (out, info) if return_info else out


def _choose(dataset, la, tolerance, info):
    """auto: cheapest method within ``tolerance`` of the reference on a sub-sampled grid."""
    has_depth = dataset.points is not None
    reference = "depth" if has_depth else "barycentric"
    ref, _ = _run(dataset, la, reference, step=AUTO_STEP)
    if dataset.mask is not None:
        mask = dataset.mask[::AUTO_STEP, ::AUTO_STEP]
    elif has_depth:
        mask = np.isfinite(dataset.depth[::AUTO_STEP, ::AUTO_STEP])
    else:
        mask = np.ones(ref.shape[:2], bool)
    ref_levels = _levels(ref, mask)
    chosen = reference
    for cand in ("nearest", "barycentric"):
        if cand == reference:
            break
        img, _ = _run(dataset, la, cand, step=AUTO_STEP)
        d = np.abs(_levels(img, mask) - ref_levels).mean(axis=1)
        err = float(d.mean()) if d.size else 0.0
        info.auto_errors[cand] = err
        # the sub-sampled mean estimates the full picture's: accept only when it is below
        # the tolerance by AUTO_MARGIN standard errors (bench/auto_tolerance.md: without
        # the margin 3 of 112 choices overshot, by up to 3%)
        bound = err + AUTO_MARGIN * (float(d.std()) / math.sqrt(d.size) if d.size > 1 else 0.0)
        if bound <= tolerance:
            chosen = cand
            break
    msg = (f"auto chose '{chosen}' (tolerance {tolerance:g} gray levels; measured against {reference}: "
           + ", ".join(f"{k} {v:.2f}" for k, v in info.auto_errors.items()) + ")")
    log.debug(msg)  # the caller reports info.notes (the CLI prints them)
    info.notes.append(msg)
    return chosen
