"""Depth from two illumination datasets of one object: the light moved over an outer and an inner surface.

Seen from a surface point P, an inner light L_k lies on a ray from P that
goes on to meet the outer light surface.  A light anywhere on that ray
lights P from the same direction, so whatever the BRDF, its image at P
differs only by the inverse square of its distance.  The relighting
engine's depth method (:mod:`vidcomp.relight.kernels`: the ray from P
through the light, the flat triangulated light surface, the barycentric
weights and the ``|P - L_s|^2 / |P - L|^2`` factors) predicts the outer
dataset's image under L_k at P; at P's true depth the prediction equals
the inner dataset's image k, shadows included, and away from it the
directions and distances no longer match.  Each pixel's depth is the z on
its ray where the two agree best.

The comparison
    A sample is one inner light at one pixel, compared when its luminance
    is at least ``DARK_FRACTION`` of the pixel's reference level, its
    ``PEAK_RANK``-th brightest sample (dimmer light is mostly from other
    surfaces, which does not scale with P's distance; a glossy highlight,
    bright under a few lights only, does not set the level) and not
    clipped.  Its mismatch is ``r = log(pred) - log(obs)`` (pred floored
    at that level, so light where the outer dataset predicts shadow counts
    fully), its cost ``min(r^2, TRUNCATION^2)`` (a highlight the outer
    triangles interpolate badly, or one the pixel's footprint averages
    differently under a nearer light, costs no more than a small
    mismatch), weighted by its share of the reference level (the inverse
    of that share above it: a highlight counts less), and by
    ``1 / (1 + (c / SPREAD)^2)``, c the spread of the three outer images
    it is interpolated from (their weighted standard deviation over their
    mean): a facet across the edge of a shadow or a highlight interpolates
    a step as a ramp, and how many samples fall in such facets changes
    with the candidate depth.  Rays that leave the outer surface's sampled
    region are not compared.
The gain and the light from other surfaces
    Light from other surfaces does not follow the inverse square (a
    nearer light lights the surroundings relatively less), so the
    prediction comes out too bright, and by more where a sample's own
    direct light is dim.  Each pixel's log mismatches are therefore fitted
    by ``theta0 + theta1 (1 / w_k - 1) + theta2 s_k / (s0 w_k)`` (w_k the
    sample's share of the pixel's reference level, s_k its inverse-square
    factor, s0 that factor at the centre: an amount of such light in the
    outer images scaled by s_k, less what the inner light gives, relative
    to the sample), each theta shrunk towards 0 by a prior that is also
    its cost (``GAIN_PRIOR``, ``INDIRECT_PRIOR``), and by ``theta3 rb_k``,
    the excess the prediction makes of the light the surroundings (the
    pixels outside the mask) show, relit alike (``SURROUNDINGS_PRIOR``).
    Those terms need ``INDIRECT_SAMPLES`` samples: with fewer they could
    explain away a wrong depth.  There the gain is fitted with one term
    whose pattern over the lights the data give: the light one bounce off
    the visible surfaces (``_bounce``: each patch of the image, as if
    diffuse, sends P the light it shows the camera, by the form factor
    from a first search's surface), of which P reflects an amount
    ``theta4 >= 0``.  The depth rests on how the mismatch varies from
    light to light beyond that.
The search
    The depth signal is weak (the log ratio moves by about 1 % per
    centimetre), so the costs are summed over a ``WINDOW`` x ``WINDOW``
    square of pixels on the same surface (the same side of the outer
    dataset's mask, depths within ``DISCONTINUITY``).  ``COARSE`` depths
    evenly over the part of each ray inside the inner light sphere (the
    object is inside it), then ``LEVELS`` rounds of the depths a quarter
    spacing apart within one spacing of a median-smoothed surface through
    the best so far (so that a window's candidates lie on one local
    surface), the spacing quartered each round, and a parabola through the
    finest round's best three.  The search runs twice: first without the
    one-bounce term and with ``SURFACE_LEVELS`` rounds, for the surface
    that term is computed on, then with it.
What is left empty
    A pixel is NaN when the data cannot constrain it: fewer than
    ``MIN_SAMPLES`` samples, a best depth at an end of the searched range
    (the surface is not there), or a confidence below ``min_confidence``.
    The confidence is ``1 - E(z*) / E_alt``, E_alt the least mismatch at
    least ``SEPARATION`` coarse steps from z*: near 1 for one sharp minimum,
    0 where another depth explains the data as well.  A pixel with at
    least half the threshold is kept where ``AGREE_COUNT`` confident pixels
    of its window on the same surface agree with its depth (``AGREE``).

Accuracy, time and scaling are measured in bench/depth.py (docs/depth.md).

References
----------
Magda, Kriegman, Zickler, Belhumeur, "Beyond Lambert: reconstructing
surfaces with arbitrary BRDFs", ICCV 2001.  Koudelka, Magda, Belhumeur,
Kriegman, "Image-based modeling and rendering of surfaces with arbitrary
BRDFs", CVPR 2001, section 2 (the same data, relit).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import cv2
import numba as nb
import numpy as np

from ._jit import make_jit
from .dataset.format import Dataset, backproject
from .errors import InputError
from .lights import PointLight
from .relight.kernels import depth_relight
from .relight.lightset import light_set

__all__ = ["DepthResult", "recover_depth", "check_pair", "fill_depth", "relighting_depth", "COARSE", "LEVELS", "REFINE", "MIN_CONFIDENCE"]

jit = make_jit("shape.py")

COARSE = 48            # depths of the coarse search along each ray
LEVELS = 3             # refinement rounds, each a quarter of the previous spacing
REFINE = 8             # depths per refinement round besides its centre: offsets -1, -0.75, ..., 1 spacing
TRUNCATION = 0.15      # largest cost of one sample, as a log ratio (a factor 1.16); chosen with
DARK_FRACTION = 0.2    # ... this (bench/depth.md): an inner sample below this fraction of the pixel's
                       # reference level (PEAK_RANK) is not compared
DARK_FLOOR = 1e-4      # ... nor one below this fraction of the inner images' 99.5th percentile
GAIN_PRIOR = 0.25      # each pixel's prediction may be scaled by a gain g; log g costs this x its weight
INDIRECT_PRIOR = 1.0   # ... and carry light from other surfaces (_indirect_cost), its terms costing this,
INDIRECT_SAMPLES = 24  # ... fitted where a pixel has at least this many samples (else the gain alone)
SURROUNDINGS_PRIOR = 0.001  # ... and the light the surroundings (OUTER's mask outside) reach P with costs this
BOUNCE_PRIOR = 0.001   # ... with fewer, the light one bounce off the visible surfaces (_bounce) costs this,
BOUNCE_PATCHES = 1200  # ... those surfaces taken as about this many patches (square blocks of pixels),
BOUNCE_NEAR = 0.01     # ... less those nearer P than this (metres: P's own surface),
SURFACE_LEVELS = 1     # ... on the surface of a first search with this many refinement rounds
SPREAD = 0.2           # a sample whose outer facet's corners spread by c (std / mean) weighs 1 / (1 + (c / this)^2)
GAIN_CLIP = 0.3        # ... all estimated from log mismatches clipped to this
PEAK_RANK = 4          # a pixel's reference level is its this-th brightest sample (a glossy highlight is a few)
MIN_SAMPLES = 8        # fewer comparable samples than this: the pixel is left empty
MIN_SHARE = 0.6        # a depth is judged only where this share of the pixel's samples reach the outer region
AGREE_RADIUS = 3       # a pixel below the confidence threshold (but at least half of it) is kept when at
AGREE_COUNT = 6        # ... least this many confident pixels of its (2 r + 1)^2 window on the same side of
AGREE = 0.01           # ... the mask have a median depth within this (metres) of its own
SEPARATION = 3         # coarse steps between the best depth and the alternatives the confidence weighs
MIN_CONFIDENCE = 0.4   # default: pixels below this confidence are left empty
WINDOW = 5             # pixels (a side) whose mismatches are summed: noise averages, depth is smooth
DISCONTINUITY = 0.02   # metres: window pixels farther in depth than this are another surface
SUPPORT_TAU = 0.05     # a window pixel whose inner images' cosine with the centre's is c weighs exp(-(1 - c) / this)
DENOISE_RADIUS = 1     # both datasets' luminances are averaged over this square radius (those weights) first
MIN_LIGHTS = 8         # lights each dataset needs
RANGE_MARGIN = 0.02    # the searched range stops this fraction of the inner radius inside the inner sphere


@dataclass
class DepthResult:
    """What :func:`recover_depth` found.

    depth : (H, W) float32, metres      z-depth (docs/formats.md 1), NaN where the data do not constrain it
    fit : (H, W) float32, metres        the best-fitting depth at any confidence (NaN where nothing was
                                        measured, or the best is at a range end): for relighting, not
                                        measurement (:func:`relighting_depth`)
    confidence : (H, W) float32         1 - E(z*) / E_alt in [0, 1]; 0 where nothing was measured
    residual : (H, W) float32           RMS log mismatch at the chosen depth (NaN where nothing was measured)
    samples : (H, W) int16              samples compared at the chosen depth
    seconds : float                     time taken
    evaluations : int                   depth maps evaluated, both searches (each: one relight per inner light)
    """
    depth: np.ndarray
    fit: np.ndarray
    confidence: np.ndarray
    residual: np.ndarray
    samples: np.ndarray
    seconds: float
    evaluations: int


def check_pair(outer: Dataset, inner: Dataset) -> None:
    """Refuse a pair the method cannot use: an InputError naming the dataset and the reason."""
    for ds, name in ((outer, "outer"), (inner, "inner")):
        where = ds.root / "dataset.json"
        if ds.distant:
            raise InputError(where, f"the {name} dataset's lights are distant (directions only): depth from "
                                    "two light surfaces needs light positions")
        if ds.K is None:
            raise InputError(where, f"the {name} dataset has no intrinsics: depth needs the camera's K")
        if len(ds.positions) < MIN_LIGHTS:
            raise InputError(where, f"the {name} dataset has {len(ds.positions)} lights; depth from two light "
                                    f"surfaces needs at least {MIN_LIGHTS}")
    where = inner.root / "dataset.json"
    if (outer.width, outer.height) != (inner.width, inner.height):
        raise InputError(where, f"is {inner.width}x{inner.height}, the outer dataset ({outer.root}) "
                                f"{outer.width}x{outer.height}: both must come from one camera")
    if not np.allclose(outer.K, inner.K, rtol=1e-6, atol=1e-6 * max(outer.width, outer.height)):
        raise InputError(where, f"its intrinsics differ from the outer dataset's ({outer.root}): both must "
                                "come from one camera")
    far = np.linalg.norm(inner.positions - outer.center, axis=1)
    worst = int(np.argmax(far))
    if far[worst] >= outer.radius * (1 - 1e-6):
        raise InputError(where, f"light {worst} lies {far[worst]:.4g} m from the outer light surface's centre, "
                                f"not inside the outer surface (radius {outer.radius:.4g} m): the inner "
                                "surface must lie inside the outer one")
    if inner.radius >= outer.radius:
        raise InputError(where, f"its light surface (radius {inner.radius:.4g} m) is not inside the outer "
                                f"one (radius {outer.radius:.4g} m)")


def recover_depth(outer: Dataset, inner: Dataset, *, z_range=None, min_confidence: float = MIN_CONFIDENCE,
                  coarse: int = COARSE, levels: int = LEVELS, window: int = WINDOW, progress=None) -> DepthResult:
    """Per-pixel depth at which ``outer`` relit under ``inner``'s lights reproduces ``inner``'s images.

    Parameters
    ----------
    outer, inner : Dataset
        One object, one camera; the inner light surface inside the outer one
        (:func:`check_pair`).  Both in one intensity unit (one light source).
    z_range : (zmin, zmax) metres, optional
        Depths searched; by default each ray's stretch inside the inner light sphere.
    min_confidence : float
        Pixels less sure than this are left empty.
    coarse, levels : int
        The coarse search's depths and the refinement rounds (the first search, for the one-bounce term's
        surface, runs ``min(levels, SURFACE_LEVELS)`` rounds).
    window : int, odd
        Side of the square of pixels whose mismatches are summed (on one surface: the same side of the
        outer dataset's mask, depths within ``DISCONTINUITY``); 1 judges each pixel alone.
    progress : callable ``(done, total)``, optional
        Called after each depth map evaluated.

    Returns
    -------
    DepthResult
    """
    t0 = time.perf_counter()
    check_pair(outer, inner)
    first_levels = min(levels, SURFACE_LEVELS)
    total = 2 * coarse + (levels + first_levels) * (REFINE + 1)
    done = [0]

    def tick():
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    # a first search, with the gain alone where a pixel has few samples; then, from its surface, the light
    # the visible surfaces send to each pixel (_bounce), and the search again with it
    prep = _prepare(outer, inner, window)
    first = _search(outer, inner, prep, prep.stack, None, z_range, coarse, first_levels, window, tick)
    surface = fill_depth(first.fit, np.ones(first.fit.shape, np.bool_))
    outer_bounce, inner_bounce = _bounce(surface, outer, inner)
    stack = _with_bounce(prep, outer, outer_bounce)
    del outer_bounce
    prep.stack = None  # the search keeps the stack with the one-bounce channel only
    found = _search(outer, inner, prep, stack, inner_bounce, z_range, coarse, levels, window, tick)
    return _decide(found, min_confidence, time.perf_counter() - t0, done[0])


@dataclass
class _Prepared:
    """What both searches compare, made once (:func:`_prepare`)."""
    labels: np.ndarray    # (H, W) int8: the side of OUTER's mask
    region: object        # (H, W) bool, the surroundings (outside the mask), or None
    around: np.ndarray    # (N_i,) the surroundings' mean luminance under each inner light
    support: np.ndarray   # (H, W, window^2) the window's weights (_support)
    near: np.ndarray      # (H, W, (2 DENOISE_RADIUS + 1)^2) the averaging's weights
    logobs: np.ndarray    # (N_i, H, W) the inner samples (_observations)
    share: np.ndarray
    logfloor: np.ndarray
    stack: object         # the outer stack without the one-bounce channel (_outer_stack), or None once used
    scale: float          # ... and its channel 3's scale


def _prepare(outer, inner, window) -> _Prepared:
    """The inner samples, the windows' and the averaging's weights, and the outer stack, for both searches."""
    h, w = outer.height, outer.width
    lum = _luminances(inner)
    labels = (outer.mask.astype(np.int8) if outer.mask is not None else np.zeros((h, w), np.int8))
    inside = labels > 0
    region = ~inside if outer.mask is not None and not inside.all() else None  # the surroundings
    around = np.array([_mean_in(li, region) for li in lum])  # their light under each inner light
    support = np.empty((h, w, window * window), np.float32)
    near = np.empty((h, w, (2 * DENOISE_RADIUS + 1) ** 2), np.float32)  # the averaging's weights
    known = np.nan_to_num(lum, nan=0.0)
    _support(known, labels, window // 2, SUPPORT_TAU, support)
    _support(known, labels, DENOISE_RADIUS, SUPPORT_TAU, near)
    del known
    _denoised(lum, near, DENOISE_RADIUS)
    logobs, share, logfloor = _observations(lum)
    del lum
    stack, scale = _outer_stack(outer, region, near, DENOISE_RADIUS)
    return _Prepared(labels, region, around, support, near, logobs, share, logfloor, stack, scale)


def _with_bounce(prep: _Prepared, outer: Dataset, bounce) -> np.ndarray:
    """The prepared outer stack with ``bounce`` (N, H, W) as its channel 4, stored as the stack is; made again
    from the dataset where the stack is float16 and the bounce does not fit it (:func:`_outer_stack`)."""
    base = prep.stack
    if base.dtype == np.uint16 and not _fits_half(bounce[..., None]):
        return _outer_stack(outer, prep.region, prep.near, DENOISE_RADIUS, bounce)[0]
    stack = np.empty(base.shape[:3] + (5,), base.dtype)
    stack[..., :4] = base
    stack[..., 4] = bounce.astype(np.float16).view(np.uint16) if base.dtype == np.uint16 else bounce
    return stack


@dataclass
class _Search:
    """What one search leaves for the decision (:func:`_decide`), per pixel."""
    zf: np.ndarray          # the refined depth
    eb: np.ndarray          # its cost
    nb: np.ndarray          # its comparable samples
    confidence: np.ndarray
    measured: np.ndarray    # a finite cost at the coarse best
    labels: np.ndarray      # the side of OUTER's mask
    fit: np.ndarray         # zf where fitted (measured, not at a range end, enough samples), else NaN


def _search(outer, inner, prep: _Prepared, stack, bounced, z_range, coarse, levels, window, tick):
    """The coarse-to-fine search (:func:`recover_depth`) of the outer ``stack`` (:func:`_outer_stack`, with
    the one-bounce channel or without) against the prepared inner samples; ``bounced`` (N_i, H, W) is the
    one-bounce light under each inner light (:func:`_bounce`), or None (then the gain alone where a pixel has
    too few samples for the light from other surfaces)."""
    h, w = outer.height, outer.width
    geo = outer.triangulation.geometry
    lights = [light_set(outer.triangulation, [PointLight(p, np.ones(1))], stack.shape[-1]) for p in inner.positions]
    if bounced is None:
        bounced = np.zeros((len(lights), 1, 1), np.float32)
    labels, around, support, logobs, share, logfloor, scale = (prep.labels, prep.around, prep.support, prep.logobs,
                                                               prep.share, prep.logfloor, prep.scale)
    inside = labels > 0

    z0, z1 = _search_range(outer.K, inner.center, inner.radius, h, w, z_range)
    span = z1 - z0
    radius = window // 2

    inner_pos = np.ascontiguousarray(inner.positions, np.float64)
    outer_c = np.ascontiguousarray(outer.center, np.float64)
    s0 = (outer.radius / inner.radius) ** 2  # the inverse-square factor at the centre
    priors = np.array([GAIN_PRIOR, INDIRECT_PRIOR, INDIRECT_PRIOR, SURROUNDINGS_PRIOR, BOUNCE_PRIOR])
    res_r = np.empty((len(lights), h, w), np.float32)  # per inner light: log mismatch, its share, its
    res_s = np.empty((len(lights), h, w), np.float32)  # surroundings term and its one-bounce term
    res_b = np.empty((len(lights), h, w), np.float32)  # (_indirect_cost)
    res_e = np.zeros((len(lights), h, w), np.float32)
    res_m = np.ones((len(lights), h, w), np.float32)

    def evaluate(z):
        pts = backproject(z.astype(np.float32), outer.K)
        planar = np.ascontiguousarray(pts.transpose(2, 0, 1))
        acc = np.zeros((h, w), np.float32)
        wsum = np.zeros((h, w), np.float32)
        cnt = np.zeros((h, w), np.int16)
        for k, ls in enumerate(lights):
            pred, flags = depth_relight(stack, pts, geo, ls, planar=planar)
            _residuals(pred, logobs[k], share[k], logfloor, flags, around[k], bounced[k], inside, SPREAD, scale,
                       res_r[k], res_s[k], res_b[k], res_e[k], res_m[k], wsum, cnt)
        # the light from other surfaces, fitted per pixel (_indirect_cost); then each sample's truncated
        # squared mismatch after it
        _indirect_cost(res_r, res_s, res_b, res_e, res_m, pts, inner_pos, outer_c, float(outer.radius), s0, priors,
                       INDIRECT_SAMPLES, GAIN_CLIP, TRUNCATION * TRUNCATION, acc)
        tick()
        # the cost: the weighted mismatch over the window's pixels on the same surface
        a, ws = _aggregate(acc, wsum, z, support, radius, DISCONTINUITY)
        return np.where(cnt >= need, a / np.maximum(ws, 1e-30), np.inf).astype(np.float32), cnt

    # coarse: evenly over each ray's range; a depth is judged only where at least MIN_SHARE of the
    # pixel's comparable samples reach the outer surface's sampled region
    need = np.maximum(MIN_SAMPLES, np.ceil(MIN_SHARE * (share > 0).sum(axis=0))).astype(np.int16)
    coarse_mean = np.empty((coarse, h, w), np.float32)
    coarse_cnt = np.empty((coarse, h, w), np.int16)
    frac = (np.arange(coarse) + 0.5) / coarse
    for j in range(coarse):
        coarse_mean[j], coarse_cnt[j] = evaluate(z0 + frac[j] * span)
    best = np.argmin(coarse_mean, axis=0)
    e_best = np.take_along_axis(coarse_mean, best[None], 0)[0]
    n_best = np.take_along_axis(coarse_cnt, best[None], 0)[0]
    # the confidence: the best against the best alternative SEPARATION steps away or more
    steps = np.arange(coarse)[:, None, None]
    alt = np.where(np.abs(steps - best[None]) >= SEPARATION, coarse_mean, np.inf).min(axis=0)
    measured = np.isfinite(e_best)
    with np.errstate(invalid="ignore", divide="ignore"):
        confidence = np.where(measured & np.isfinite(alt) & (alt > 0), 1.0 - e_best / alt, 0.0)
    confidence = np.clip(np.nan_to_num(confidence, nan=0.0), 0.0, 1.0).astype(np.float32)
    at_end = (best == 0) | (best == coarse - 1)

    # fine: each round evaluates the depths a quarter spacing apart within one spacing of a smoothed
    # surface through the best so far (so a window's candidates lie on one local surface), picks each
    # pixel's best offset by its window's cost, and quarters the spacing
    zb = z0 + frac[best] * span
    nb_ = n_best.copy()
    spacing = span / coarse
    grid = np.linspace(-1.0, 1.0, REFINE + 1)
    for level in range(levels):
        base = _smoothed(zb, measured, labels, radius)
        errs = np.empty((REFINE + 1, h, w), np.float32)
        cnts = np.empty((REFINE + 1, h, w), np.int16)
        for i, off in enumerate(grid):
            z = np.where(measured, base + off * spacing, np.nan)
            errs[i], cnts[i] = evaluate(z)
        pick = np.argmin(errs, axis=0)
        e_best = np.take_along_axis(errs, pick[None], 0)[0]
        nb_ = np.take_along_axis(cnts, pick[None], 0)[0]
        zb = base + grid[pick] * spacing
        if level < levels - 1:
            spacing /= 4
    # a parabola through the finest round's best and its neighbours: a sub-step correction (at most half)
    if levels > 0:
        step, last = spacing * (grid[1] - grid[0]), REFINE
    else:  # the coarse search alone
        step, last, pick, errs = span / coarse, coarse - 1, best, coarse_mean
    inner_pick = np.clip(pick, 1, max(last - 1, 1))
    em = np.take_along_axis(errs, np.minimum(inner_pick - 1, last)[None], 0)[0]
    ep = np.take_along_axis(errs, np.minimum(inner_pick + 1, last)[None], 0)[0]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        curv = em + ep - 2 * e_best
        shift = np.where(np.isfinite(curv) & (curv > 0) & (pick == inner_pick), 0.5 * (em - ep) / curv, 0.0)
    zf = zb + np.clip(np.nan_to_num(shift), -0.5, 0.5) * step
    fitted = measured & ~at_end & (nb_ >= MIN_SAMPLES)
    return _Search(zf, e_best, nb_, confidence, measured, labels, np.where(fitted, zf, np.nan).astype(np.float32))


def _decide(found: _Search, min_confidence, seconds, evaluations) -> DepthResult:
    """The depth map from a search: its confident pixels, and the less sure ones their neighbours corroborate."""
    zf, eb, nb_, confidence, measured, labels = (found.zf, found.eb, found.nb, found.confidence, found.measured,
                                                 found.labels)
    h, w = zf.shape
    fitted = np.isfinite(found.fit)
    sure = fitted & (confidence >= min_confidence)
    # a less sure pixel (at least half the threshold) whose confident neighbours on its surface agree
    # with its own depth is kept: its minimum is corroborated, not borrowed
    maybe = fitted & ~sure & (confidence >= 0.5 * min_confidence)
    agreed = np.zeros((h, w), np.bool_)
    _corroborated(zf.astype(np.float64), sure, maybe, labels, AGREE_RADIUS, AGREE, AGREE_COUNT, agreed)
    depth = np.where(sure | agreed, zf, np.nan).astype(np.float32)
    residual = np.where(measured, np.sqrt(np.maximum(eb, 0.0)), np.nan).astype(np.float32)
    return DepthResult(depth, found.fit, confidence, residual, np.where(measured, nb_, 0).astype(np.int16),
                       seconds, evaluations)


def _luminances(ds: Dataset) -> np.ndarray:
    """Each image's luminance (N, H, W) float32, NaN where clipped or not finite (never compared)."""
    lum = np.empty((len(ds.positions), ds.height, ds.width), np.float32)
    for k in range(len(lum)):
        lum[k] = ds.image(k).mean(axis=2)
    lum[~np.isfinite(lum)] = np.nan
    if ds.clipped is not None:
        lum[ds.clipped] = np.nan
    return lum


def _denoised(lum, support, radius):
    """``lum`` (N, H, W) float32, in place: each image averaged over the ``2 radius + 1`` square around each
    pixel, weighted by the ``support`` (:func:`_support` of that radius: 0 across the mask's edge and between
    unlike pixels); NaN pixels stay NaN and are left out of their neighbours' averages.

    Monte-Carlo and sensor noise is independent from pixel to pixel and the depth signal is about 1 % per
    centimetre: averaged before the comparison, the noise no longer sets a floor under every depth's cost.
    """
    if radius <= 0:
        return
    ones = np.ones(lum.shape[1:], np.float32)
    for k in range(len(lum)):
        total, weights = _aggregate(lum[k], ones, lum[k], support, radius, np.inf)  # NaN pixels: left out
        lum[k] = np.where(weights > 0, total / np.maximum(weights, 1e-30), lum[k])


def _observations(lum):
    """Per inner light, what its images are compared by, from their luminances (N, H, W), NaN: never compared.

    Returns the log of each sample's luminance floored at the pixel's dark level (N, H, W) float32; each
    sample's share of the pixel's reference level (its PEAK_RANK-th brightest sample) (N, H, W) float32,
    0 for a dark or clipped sample (never compared); and the log of the dark level (H, W) float32.  A
    sample's weight is its share, or the inverse of its share above the level (:func:`_weight_of`).
    Bright samples weigh more: their light is mostly direct, which the inverse-square model holds for,
    where light from other surfaces (interreflections) does not scale with P's distance.  A highlight
    above the level (a glossy lobe lights a pixel under a few lights only) weighs less: the outer
    triangles interpolate it worst.
    """
    lum = np.nan_to_num(lum, nan=0.0)
    rank = min(PEAK_RANK, len(lum))
    peak = np.partition(lum, len(lum) - rank, axis=0)[len(lum) - rank]
    level = float(np.percentile(lum, 99.5))
    floor = np.maximum(DARK_FRACTION * peak, DARK_FLOOR * max(level, 1e-30)).astype(np.float32)
    share = np.where((lum > floor) & (peak > 0), lum / np.where(peak > 0, peak, 1.0), 0.0).astype(np.float32)
    logfloor = np.log(floor).astype(np.float32)
    logobs = np.log(np.maximum(lum, floor)).astype(np.float32)
    return logobs, share, logfloor


def _outer_stack(outer: Dataset, region, support, radius, bounce=None):
    """The outer dataset as the search relights it, and the scale of its channel 3.

    (N, H, W, 4 or 5): per outer light (0) its luminance (NaN where clipped), averaged as the inner images
    are (:func:`_denoised`); (1) as a constant image, the mean luminance of its pixels in ``region`` (the
    surroundings, outside OUTER's mask: the table and the wall whose light reaches the object; 0 without
    one); (2) ones and (3) the squared luminance over the scale's square, so that a relight gives the facet
    corners' weighted spread (:func:`_residuals`); and (4), given ``bounce`` (N, H, W), that image (the light
    the visible surfaces send each pixel: :func:`_bounce`).  Float16 bits where the dataset's images are and
    the values fit, else float32.
    """
    n = len(outer.positions)
    lum = _luminances(outer)
    stack = np.empty((n, outer.height, outer.width, 4 if bounce is None else 5), np.float32)
    for j in range(n):
        stack[j, :, :, 1] = _mean_in(lum[j], region)
        if bounce is not None:
            stack[j, :, :, 4] = bounce[j]
    _denoised(lum, support, radius)
    stack[..., 0] = lum
    # the squares at most 200^2 = 40000: float16 keeps the dark pixels' squares out of its subnormal range
    top = float(np.nanmax(lum)) if np.isfinite(lum).any() else 0.0
    scale = top / 200.0 if top > 0 else 1.0
    stack[..., 2] = 1.0
    stack[..., 3] = (lum / scale) ** 2
    del lum
    if getattr(outer.images, "dtype", None) == np.uint16 and _fits_half(stack):
        stack = stack.astype(np.float16).view(np.uint16)
    return np.ascontiguousarray(stack), scale


def _bounce(depth, outer: Dataset, inner: Dataset):
    """Per light of each dataset and per pixel, the light one bounce off the visible surfaces sends to the
    pixel's surface point: ``sum_Q L_Q cos(theta_P) cos(theta_Q) A_Q / |P - Q|^2`` (a disk's form factor near:
    :func:`_form_factors`), over patches Q of about
    ``BOUNCE_PATCHES`` square blocks of pixels, L_Q a patch's mean luminance (as if diffuse: the light it
    sends P is the light it shows the camera), A_Q its area, normals from ``depth`` (H, W) (a first search,
    filled), and no occlusion between P and Q.  A patch nearer P than ``BOUNCE_NEAR`` is left out (P's own
    surface).  Returns (outer (N_o, H, W), inner (N_i, H, W)) float32.

    Light from other surfaces is what keeps the method from its direct-light accuracy (docs/depth.md).  Where
    a pixel has too few samples to fit it freely (``INDIRECT_SAMPLES``), this predicts its pattern over the
    lights, and the pixel fits only its amount.
    """
    K = outer.K
    h, w = depth.shape
    if min(h, w) < 2:  # no surface to take normals of
        return (np.zeros((len(outer.positions), h, w), np.float32), np.zeros((len(inner.positions), h, w), np.float32))
    p = backproject(cv2.GaussianBlur(depth.astype(np.float32), (0, 0), 1.0), K).astype(np.float64)
    normal = np.cross(np.gradient(p, axis=1), np.gradient(p, axis=0))
    normal /= np.maximum(np.linalg.norm(normal, axis=2, keepdims=True), 1e-12)
    normal[(normal * p).sum(axis=2) > 0] *= -1  # towards the camera
    b = max(1, int(round(math.sqrt(h * w / BOUNCE_PATCHES))))
    hb, wb = h // b, w // b

    def blocks(a):
        return a[:hb * b, :wb * b].reshape(hb, b, wb, b, *a.shape[2:]).mean(axis=(1, 3))

    q = blocks(p).reshape(-1, 3)
    nq = blocks(normal).reshape(-1, 3)
    nq /= np.maximum(np.linalg.norm(nq, axis=1, keepdims=True), 1e-12)
    view = -q / np.linalg.norm(q, axis=1, keepdims=True)
    # a pixel's solid angle is cos^3(a) / (fx fy) (a: its ray's angle off the axis), at distance z / cos(a)
    area = ((q[:, 2] / K[0, 0]) * (q[:, 2] / K[1, 1]) * b * b * -view[:, 2]
            / np.maximum((nq * view).sum(axis=1), 0.2))

    def patch_light(ds):
        out = np.empty((len(ds.positions), hb * wb), np.float32)
        for k in range(len(out)):
            out[k] = blocks(np.nan_to_num(ds.image(k).mean(axis=2), nan=0.0, posinf=0.0)).reshape(-1)
        return out

    lo, li = patch_light(outer), patch_light(inner)
    pf = np.ascontiguousarray(p.reshape(-1, 3), np.float32)
    nf = np.ascontiguousarray(normal.reshape(-1, 3), np.float32)
    q, nq, area = (np.ascontiguousarray(a, np.float32) for a in (q, nq, area))
    eo = np.empty((len(lo), h * w), np.float32)
    ei = np.empty((len(li), h * w), np.float32)
    rows = 4096
    wt = np.empty((rows, len(q)), np.float32)
    for a0 in range(0, h * w, rows):
        a1 = min(a0 + rows, h * w)
        _form_factors(pf[a0:a1], nf[a0:a1], q, nq, area, BOUNCE_NEAR, wt[:a1 - a0])
        eo[:, a0:a1] = lo @ wt[:a1 - a0].T
        ei[:, a0:a1] = li @ wt[:a1 - a0].T
    return eo.reshape(-1, h, w), ei.reshape(-1, h, w)


@jit(parallel=True)
def _form_factors(p, n, q, nq, area, near, out):
    """``out[i, j] = cos(theta_i) cos(theta_j) area_j / (|p_i - q_j|^2 + area_j / pi)`` (0 facing away,
    nearer than ``near`` or not finite): how much of patch j's luminance reaches point i (normal ``n[i]``).
    The ``area_j / pi`` makes it a facing disk's exact form factor (x pi) near, where a point's would exceed
    a hemisphere's."""
    for i in nb.prange(len(p)):
        px, py, pz = p[i, 0], p[i, 1], p[i, 2]
        nx, ny, nz = n[i, 0], n[i, 1], n[i, 2]
        for j in range(len(q)):
            dx, dy, dz = q[j, 0] - px, q[j, 1] - py, q[j, 2] - pz
            r2 = dx * dx + dy * dy + dz * dz
            v = 0.0
            if r2 > near * near:
                cp = dx * nx + dy * ny + dz * nz
                cq = -(dx * nq[j, 0] + dy * nq[j, 1] + dz * nq[j, 2])
                if cp > 0.0 and cq > 0.0:
                    v = cp * cq * area[j] / (r2 * (r2 + area[j] / math.pi))  # a disk's, near
                    if not math.isfinite(v):
                        v = 0.0
            out[i, j] = v


def _fits_half(stack) -> bool:
    """Whether every finite value of ``stack`` (..., C) fits float16, checked a channel at a time (no copy of
    the whole stack)."""
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN channel
        for c in range(stack.shape[-1]):
            top = np.nanmax(np.abs(stack[..., c]))
            if np.isfinite(top) and top > 65504.0:
                return False
    return True


def _mean_in(lum, region) -> float:
    """The mean of ``lum``'s finite pixels in ``region`` (0 without one)."""
    if region is None:
        return 0.0
    v = lum[region]
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else 0.0


def relighting_depth(result: "DepthResult", region) -> np.ndarray:
    """A depth for every pixel of ``region``, for relighting (``vidcomp depth --fill``): the found depth,
    else the best fit at any confidence where one was measured, else :func:`fill_depth` from the rest.

    A best fit below the confidence threshold is not a measurement, but it is the depth at which the
    outer images best reproduce the inner ones, and relights better than a neighbour's depth: on four
    rendered scenes, near lights relit with it came within 0.89-1.05x of the error with the renderer's
    depth, against 1.00-1.17x with only the found depths interpolated (docs/depth.md).
    """
    depth = np.where(region & ~np.isfinite(result.depth), result.fit, result.depth)
    return fill_depth(depth, region)


def fill_depth(depth, region) -> np.ndarray:
    """``depth`` with its empty pixels inside ``region`` filled from the found depths of the region.

    For relighting, not measurement: the depth method relights a pixel without depth with the
    fixed-distance weights, which under a near light is far worse than a depth interpolated from
    its neighbours.  Normalised convolution over the region's found pixels (a Gaussian of 1, 2, 4,
    ... pixels, the narrowest that reaches a pixel fills it); pixels outside ``region`` stay as they are.

    depth : (H, W) float32, NaN where empty;  region : (H, W) bool
    """
    out = np.array(depth, np.float32)
    known = np.isfinite(out) & region
    value = np.where(known, out, 0.0).astype(np.float32)
    weight = known.astype(np.float32)
    todo = region & ~np.isfinite(out)
    sigma = 1.0
    while todo.any() and known.any() and sigma <= 2 * max(out.shape):
        v = cv2.GaussianBlur(value, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
        wt = cv2.GaussianBlur(weight, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
        reach = todo & (wt > 1e-3)
        out[reach] = v[reach] / wt[reach]
        todo &= ~reach
        sigma *= 2
    return out


def _search_range(K, center, radius, h, w, z_range):
    """Per pixel, the depths searched: (z0, z1) (H, W) float64; NaN where the ray misses the inner sphere.

    ``z_range`` (zmin, zmax) replaces the default, each ray's stretch inside the inner light sphere
    (shrunk by ``RANGE_MARGIN``), for every pixel.
    """
    if z_range is not None:
        return np.full((h, w), float(z_range[0])), np.full((h, w), float(z_range[1]))
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ray = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    r = radius * (1 - RANGE_MARGIN)  # |z ray - c|^2 = r^2, a quadratic in z
    a = np.sum(ray * ray, axis=-1)
    b = -2.0 * ray @ np.asarray(center, np.float64)
    c = float(np.dot(center, center)) - r * r
    disc = b * b - 4 * a * c
    root = np.sqrt(np.where(disc > 0, disc, np.nan))
    z0 = np.maximum((-b - root) / (2 * a), 1e-6)
    z1 = (-b + root) / (2 * a)
    empty = ~(z1 > z0)
    return np.where(empty, np.nan, z0), np.where(empty, np.nan, z1)


def _smoothed(z, measured, labels, radius):
    """``z`` median-filtered over its window's pixels of the same surface (NaN where not ``measured``)."""
    out = np.empty_like(z, dtype=np.float64)
    _median(np.where(measured, z, np.nan).astype(np.float64), labels, radius, DISCONTINUITY, out)
    return out


@jit
def _median(z, labels, radius, gap, out):
    """Per pixel the median of ``z`` over the window's finite pixels of its label within ``gap`` of it."""
    h, w = z.shape
    buf = np.empty((2 * radius + 1) ** 2)
    for y in range(h):
        for x in range(w):
            c = z[y, x]
            if c != c:
                out[y, x] = c
                continue
            n = 0
            for yy in range(max(0, y - radius), min(h, y + radius + 1)):
                for xx in range(max(0, x - radius), min(w, x + radius + 1)):
                    v = z[yy, xx]
                    if v == v and labels[yy, xx] == labels[y, x] and abs(v - c) <= gap:
                        buf[n] = v
                        n += 1
            out[y, x] = np.median(buf[:n])


@jit
def _corroborated(z, sure, maybe, labels, radius, tol, need, out):
    """``out`` True where a ``maybe`` pixel's ``z`` is within ``tol`` of the median of the ``sure`` pixels of
    its window with its label, and there are at least ``need`` of them."""
    h, w = z.shape
    buf = np.empty((2 * radius + 1) ** 2)
    for y in range(h):
        for x in range(w):
            if not maybe[y, x]:
                continue
            n = 0
            for yy in range(max(0, y - radius), min(h, y + radius + 1)):
                for xx in range(max(0, x - radius), min(w, x + radius + 1)):
                    if sure[yy, xx] and labels[yy, xx] == labels[y, x]:
                        buf[n] = z[yy, xx]
                        n += 1
            if n >= need and abs(np.median(buf[:n]) - z[y, x]) <= tol:
                out[y, x] = True


@jit
def _support(lum, labels, radius, tau, out):
    """Per pixel and window offset, how alike the two pixels' inner images are: ``exp(-(1 - cos) / tau)``,
    cos the cosine between their vectors of inner luminances (0 across labels).  out (H, W, (2r+1)^2)."""
    n, h, w = lum.shape
    side = 2 * radius + 1
    norm = np.zeros((h, w))
    for y in range(h):
        for x in range(w):
            s = 0.0
            for k in range(n):
                s += lum[k, y, x] * lum[k, y, x]
            norm[y, x] = math.sqrt(s)
    for y in range(h):
        for x in range(w):
            for dy in range(-radius, radius + 1):
                for dx in range(-radius, radius + 1):
                    yy, xx = y + dy, x + dx
                    j = (dy + radius) * side + dx + radius
                    out[y, x, j] = 0.0
                    if yy < 0 or yy >= h or xx < 0 or xx >= w or labels[yy, xx] != labels[y, x]:
                        continue
                    d = norm[y, x] * norm[yy, xx]
                    if d <= 0.0:
                        continue
                    s = 0.0
                    for k in range(n):
                        s += lum[k, y, x] * lum[k, yy, xx]
                    out[y, x, j] = math.exp(-(1.0 - s / d) / tau)


@jit
def _aggregate(acc, cnt, z, support, radius, gap):
    """Window sums of ``acc`` and ``cnt``, each pixel weighted by its ``support`` (:func:`_support`), over
    the pixels whose ``z`` is within ``gap``."""
    h, w = acc.shape
    side = 2 * radius + 1
    sa = np.zeros((h, w), np.float32)
    sn = np.zeros((h, w), np.float32)
    for y in range(h):
        for x in range(w):
            c = z[y, x]
            if c != c:
                continue
            a = 0.0
            n = 0.0
            for yy in range(max(0, y - radius), min(h, y + radius + 1)):
                for xx in range(max(0, x - radius), min(w, x + radius + 1)):
                    v = z[yy, xx]
                    if abs(v - c) <= gap:  # NaN: False
                        s = support[y, x, (yy - y + radius) * side + xx - x + radius]
                        a += s * acc[yy, xx]
                        n += s * cnt[yy, xx]
            sa[y, x] = a
            sn[y, x] = n
    return sa, sn


@jit
def _residuals(pred, logobs, share, logfloor, flags, around, bounced, inside, spread, scale, r, wt, rb, re, mt,
               wsum, cnt):
    """One inner light's log mismatch ``r``, share ``wt`` (0: not compared; :func:`_observations`),
    surroundings term ``rb``, one-bounce term ``re`` and spread weight ``mt`` per pixel; adds the sample's
    weight (:func:`_weight_of` x ``mt``) to ``wsum`` and counts the sample.

    pred (H, W, 4 or 5) float32: the outer dataset's prediction (its channels: :func:`_outer_stack`;
    luminance NaN from a clipped sample); logobs (H, W) float32;
    share (H, W) float32 (0: not compared); logfloor (H, W) float32; flags (H, W) uint8 (nonzero: the
    ray left the sampled region, was clamped or had no depth: not compared); around: the surroundings'
    luminance under this inner light; inside (H, W) bool: OUTER's mask.  ``rb`` is the predicted excess
    of light from the surroundings, ``(pred_1 - around) / pred_0``, on the object (0 elsewhere: a pixel
    of the surroundings is part of their mean).  ``re`` is ``(pred_4 - bounced) / pred_0``, the
    predicted excess of the light one bounce off the visible surfaces (:func:`_bounce`; ``bounced``
    (H, W) that light under this inner light), where ``pred`` has the channel (else 0).  ``mt`` is the
    sample's weight for its facet's spread, ``1 / (1 + (c / spread)^2)``: c the corners' weighted standard
    deviation over their mean, from the ones (2) and squared luminance (3, over ``scale^2``) channels.
    """
    h, w, _ = pred.shape
    for y in range(h):
        for x in range(w):
            r[y, x] = 0.0
            wt[y, x] = 0.0
            rb[y, x] = 0.0
            re[y, x] = 0.0
            mt[y, x] = 1.0
            q = share[y, x]
            if flags[y, x] != 0 or q == 0.0:
                continue
            s = pred[y, x, 0]
            if s != s:
                continue  # a clipped corner: not compared
            m = 1.0
            one = pred[y, x, 2]
            if one > 0.0 and s > 0.0 and spread > 0.0:
                mean = s / one
                var = pred[y, x, 3] * scale * scale / one - mean * mean
                m = 1.0 / (1.0 + max(var, 0.0) / (mean * mean * spread * spread))
            fl = logfloor[y, x]
            lp = math.log(s) if s > 0.0 else fl
            if lp < fl:
                lp = fl
            r[y, x] = lp - logobs[y, x]
            wt[y, x] = q
            mt[y, x] = m
            den = max(s, math.exp(fl))
            if inside[y, x]:
                rb[y, x] = (pred[y, x, 1] - around) / den
            if pred.shape[2] > 4:
                re[y, x] = (pred[y, x, 4] - bounced[y, x]) / den
            wsum[y, x] += _weight_of(q) * m
            cnt[y, x] += 1


@jit
def _weight_of(share):
    """A sample's weight from its share of the pixel's reference level: the share, or its inverse above 1."""
    return share if share <= 1.0 else 1.0 / share


@jit(parallel=True)
def _indirect_cost(r, wt, rb, re, mt, pts, inner_pos, center, radius, s0, priors, min_samples, clip, cap, acc):
    """Per pixel: fit the light from other surfaces to the samples' mismatches, and add the cost after it.

    The prediction scales all of the outer image's light by ``s_k = |P - L_s|^2 / |P - L_k|^2``, the light
    from other surfaces too, which under the inner light is some other amount.  Per pixel, the log mismatch
    of a sample whose share of the pixel's reference level is ``w_k`` is fitted by
        r_k ~ theta0 + theta1 (1 / w_k - 1) + theta2 s_k / (s0 w_k) + theta3 rb_k
    theta0 is the gain (a uniform excess); theta1 and theta2 an amount of such light in the outer images
    scaled by s_k less what the inner light gives, relative to the sample; rb_k (:func:`_residuals`) the
    excess the prediction makes of the light the surroundings themselves show (the outer dataset's, relit
    alike, less the inner's), relative to the sample, theta3 the share of it that reaches P.  The thetas
    come from weighted least squares on the mismatches clipped to ``clip``, each shrunk towards 0 by
    ``priors[i]`` x the samples' weight (:func:`_weight_of` of the share, x the spread weight ``mt``), which
    is also its cost; each sample then costs ``min((r_k - x_k . theta)^2, cap)`` x its weight.  s_k takes
    L_s on the outer light sphere (``center``, ``radius``); ``s0`` is its value at the centre.

    Below ``min_samples`` samples the terms could explain away a wrong depth.  There the gain is fitted with
    ``re_k`` (:func:`_residuals`), the excess the prediction makes of the light one bounce off the visible
    surfaces, whose pattern over the lights the scene's own images give (:func:`_bounce`): ``r_k ~ theta0 +
    theta4 re_k``, theta4 >= 0 (it is an amount of light; the gain alone where it would be less, or where
    ``re`` is 0).

    r, wt, rb, re, mt (N, H, W) float32: log mismatches, shares (0: not compared), surroundings and one-bounce
    terms, spread weights; pts (H, W, 3) float32; inner_pos (N, 3) float64; priors (5,) float64; acc (H, W)
    float32, added to.
    """
    n, h, w = r.shape
    p = 4
    theta = np.zeros((h, w, p + 1))
    fall = np.empty((n, h, w), np.float32)  # each sample's s_k / (s0 w_k), kept for its cost
    for y in nb.prange(h):
        a = np.empty((p, p))
        b = np.empty(p)
        f = np.empty(p)
        for x in range(w):
            a[:, :] = 0.0
            b[:] = 0.0
            ee = 0.0  # the one-bounce term's sums: with itself, with the gain, with the mismatch
            e0 = 0.0
            eb = 0.0
            ns = 0
            for k in range(n):
                sh = wt[k, y, x]
                if sh <= 0.0:
                    continue
                q = _weight_of(sh) * mt[k, y, x]
                fall[k, y, x] = _falloff(pts[y, x], inner_pos[k], center, radius) / (s0 * sh)
                f[0], f[1], f[2], f[3] = 1.0, 1.0 / sh - 1.0, fall[k, y, x], rb[k, y, x]
                v = min(max(r[k, y, x], -clip), clip)
                ns += 1
                for i in range(p):
                    b[i] += q * f[i] * v
                    for j in range(i + 1):
                        a[i, j] += q * f[i] * f[j]
                e = re[k, y, x]
                ee += q * e * e
                e0 += q * e
                eb += q * e * v
            sw = a[0, 0]
            if sw <= 0.0:
                continue
            if ns >= min_samples:
                for i in range(p):
                    a[i, i] += priors[i] * sw
                    for j in range(i):
                        a[j, i] = a[i, j]
                _solve_spd(a, b, theta[y, x])
            else:  # too few samples for free terms: the gain, and the one bounce's amount (at least 0)
                g = sw * (1.0 + priors[0])
                theta[y, x, 0] = b[0] / g
                if ee > 0.0:
                    c = ee + priors[4] * sw
                    det = g * c - e0 * e0
                    amount = (g * eb - e0 * b[0]) / det if det > 0.0 else 0.0
                    if amount > 0.0:
                        theta[y, x, 0] = (c * b[0] - e0 * eb) / det
                        theta[y, x, 4] = amount
            cost = 0.0
            for i in range(p + 1):
                cost += priors[i] * theta[y, x, i] * theta[y, x, i]
            acc[y, x] += sw * cost
    for y in nb.prange(h):  # each sample's truncated cost after the fit
        for k in range(n):
            for x in range(w):
                sh = wt[k, y, x]
                if sh > 0.0:
                    t = theta[y, x]
                    d = (r[k, y, x] - t[0] - t[1] * (1.0 / sh - 1.0) - t[2] * fall[k, y, x] - t[3] * rb[k, y, x]
                         - t[4] * re[k, y, x])
                    acc[y, x] += _weight_of(sh) * mt[k, y, x] * min(d * d, cap)


@jit
def _solve_spd(a, b, out):
    """``out`` = the solution of ``a x = b``, a symmetric positive definite (Cholesky; ``a`` and ``b`` are
    overwritten)."""
    p = len(b)
    for j in range(p):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        d = math.sqrt(max(d, 1e-300))
        a[j, j] = d
        for i in range(j + 1, p):
            v = a[i, j]
            for k in range(j):
                v -= a[i, k] * a[j, k]
            a[i, j] = v / d
    for i in range(p):  # L y = b
        v = b[i]
        for k in range(i):
            v -= a[i, k] * b[k]
        b[i] = v / a[i, i]
    for i in range(p - 1, -1, -1):  # L^T x = y
        v = b[i]
        for k in range(i + 1, p):
            v -= a[k, i] * out[k]
        out[i] = v / a[i, i]


@jit
def _falloff(p, light, center, radius):
    """``|P - L_s|^2 / |P - L|^2``: L_s where the ray from P through ``light`` meets the sphere (``center``,
    ``radius``) that P is inside."""
    px, py, pz = p[0], p[1], p[2]
    dx, dy, dz = light[0] - px, light[1] - py, light[2] - pz
    dk = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dk <= 0.0:
        return 1.0
    ux, uy, uz = dx / dk, dy / dk, dz / dk
    rx, ry, rz = px - center[0], py - center[1], pz - center[2]
    b = rx * ux + ry * uy + rz * uz
    c = rx * rx + ry * ry + rz * rz - radius * radius
    t = -b + math.sqrt(max(b * b - c, 0.0))
    return (t / dk) * (t / dk)
