"""Depth from two light surfaces (vidcomp.shape, ``vidcomp depth``) against exact and rendered depth."""

import dataclasses
import json
import shutil

import numpy as np
import pytest
from conftest import SAMPLE, write_dataset_dir
from tolerances import (BOUNCE_FORM_FACTOR, DEPTH_ANALYTIC_COVERAGE, DEPTH_ANALYTIC_MEDIAN_MM, DEPTH_ANALYTIC_P95_MM,
                        DEPTH_SAMPLE_COVERAGE, DEPTH_SAMPLE_MEDIAN_MM, DEPTH_SAMPLE_P95_MM,
                        DEPTH_SAMPLE_RELIT_RATIO)

from vidcomp import read_image
from vidcomp.cli import main
from vidcomp.colour import srgb8_levels
from vidcomp.dataset import load_dataset
from vidcomp.lights import load_lights
from vidcomp.relight import relight
from vidcomp.shape import fill_depth, recover_depth, relighting_depth
from vidcomp.synthetic import AnalyticScene, make_dataset, quarter_sphere_directions

INNER_RADIUS = 0.35


def _pair(brdf, *, width=160, height=120):
    """Outer (9 degrees, 0.6 m) and inner (15 degrees, 0.35 m) datasets of the analytic scene, no depth;
    both in the same light unit (the scene's: a unit light at 0.6 m)."""
    scene = AnalyticScene(width=width, height=height, f=220.0 * width / 160, brdf=brdf)
    outer = make_dataset(scene, quarter_sphere_directions(9.0), with_depth=False)
    inner = make_dataset(scene, quarter_sphere_directions(15.0), with_depth=False, radius=INNER_RADIUS)
    depth, _, on = scene.geometry()
    return scene, outer, inner, depth, on


def _in_range(scene, depth):
    """Pixels whose true point lies inside the searched range (the inner sphere, shrunk 2 %)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    pts = np.stack([(u - scene.K[0, 2]) / scene.f, (v - scene.K[1, 2]) / scene.f, np.ones_like(u, float)], -1)
    pts = pts * depth[..., None]
    return np.linalg.norm(pts - scene.center, axis=-1) < INNER_RADIUS * 0.98


@pytest.mark.parametrize("brdf", ["lambert", "phong"])
def test_analytic_sphere_before_a_wall(brdf):
    scene, outer, inner, truth, on = _pair(brdf)
    res = recover_depth(outer, inner)
    err = np.abs(res.depth - truth) * 1000
    found = np.isfinite(res.depth)
    assert found[on].mean() >= DEPTH_ANALYTIC_COVERAGE
    assert np.median(err[on & found]) <= DEPTH_ANALYTIC_MEDIAN_MM
    assert np.percentile(err[on & found], 95) <= DEPTH_ANALYTIC_P95_MM
    # the wall: where its point is inside the searched range it is found as well as the sphere; where it
    # is not, a pixel is left empty, but for a few just past the range's end, found short and unsure
    # (measured: none of 19,200 pixels; 9, at confidence 0.49 at most, without the facets' spread weights)
    wall = ~on & found & _in_range(scene, truth)
    assert wall.any() and np.percentile(err[wall], 95) <= DEPTH_ANALYTIC_P95_MM
    guessed = found & ~_in_range(scene, truth)
    assert guessed.sum() <= 10 and np.all(res.confidence[guessed] < 0.6)
    assert np.all((res.confidence >= 0) & (res.confidence <= 1))
    assert np.all(res.samples[found] >= 8)


def test_the_coarse_search_alone_gives_a_depth():
    """levels=0: no refinement round, the coarse best and a parabola through its neighbours (both searches:
    2 x 48 evaluations).  The analytic sphere at 80x60 is found as with the refinement (measured 0.905 of
    it, median 2.1 mm at 14.6 mm coarse steps)."""
    scene, outer, inner, truth, on = _pair("lambert", width=80, height=60)
    res = recover_depth(outer, inner, levels=0)
    assert res.evaluations == 2 * 48
    found = np.isfinite(res.depth)
    assert found[on].mean() >= DEPTH_ANALYTIC_COVERAGE
    assert np.median(np.abs(res.depth - truth)[on & found]) * 1000 <= DEPTH_ANALYTIC_MEDIAN_MM


def test_clipped_samples_are_never_compared():
    """A block whose inner samples are all clipped has nothing to compare: it is left empty, the rest found."""
    _, outer, inner, truth, on = _pair("lambert", width=96, height=72)
    clipped = np.zeros((len(inner.positions),) + truth.shape, bool)
    clipped[:, 30:40, 40:50] = True
    res = recover_depth(outer, dataclasses.replace(inner, clipped=clipped))
    assert np.isnan(res.depth[30:40, 40:50]).all()
    assert np.isfinite(res.depth[on & ~clipped[0]]).mean() >= DEPTH_ANALYTIC_COVERAGE


def test_fill_depth_interpolates_inside_the_region_only():
    depth = np.full((20, 20), np.nan, np.float32)
    depth[:, :10] = 1.0
    depth[:, 10:] = 2.0
    depth[8:12, 8:12] = np.nan
    region = np.zeros((20, 20), bool)
    region[5:15, 5:15] = True
    out = fill_depth(depth, region)
    assert np.isfinite(out[region]).all()
    assert np.all((out[8:12, 8:12] >= 1.0) & (out[8:12, 8:12] <= 2.0))
    assert out[9, 8] < out[9, 11]  # nearer the 1 m side, nearer 1 m
    np.testing.assert_array_equal(out[~region], np.where(np.isfinite(depth[~region]), depth[~region], np.nan))


@pytest.fixture(scope="module")
def sample_depth():
    outer = load_dataset(SAMPLE / "dataset")
    inner = load_dataset(SAMPLE / "inner")
    res = recover_depth(dataclasses.replace(outer, depth=None), inner)
    return outer, res


def test_sample_against_the_renderers_depth(sample_depth):
    outer, res = sample_depth
    m = outer.mask
    found = np.isfinite(res.depth) & m
    err = np.abs(res.depth - outer.depth)[found] * 1000
    assert found.sum() / m.sum() >= DEPTH_SAMPLE_COVERAGE
    assert np.median(err) <= DEPTH_SAMPLE_MEDIAN_MM
    assert np.percentile(err, 95) <= DEPTH_SAMPLE_P95_MM


@pytest.mark.parametrize("case", ["near_0", "near_1", "near_2"])
def test_sample_near_lights_relit_with_the_recovered_depth(sample_depth, case):
    outer, res = sample_depth
    m = outer.mask
    lights = load_lights(SAMPLE / "truth" / f"{case}.json")
    truth = srgb8_levels(read_image(SAMPLE / "truth" / f"{case}.exr"), m)

    def error(ds, method="depth"):
        return float(np.abs(srgb8_levels(relight(ds, lights, method=method), m) - truth).mean())

    with_true = error(outer)
    recovered = error(dataclasses.replace(outer, depth=relighting_depth(res, m)))
    assert recovered <= DEPTH_SAMPLE_RELIT_RATIO * with_true
    assert recovered < error(outer, "barycentric")  # the reason to recover depth at all


def _write_pair(tmp_path, **inner_changes):
    _, outer, inner, _, _ = _pair("lambert", width=48, height=36)
    inner = dataclasses.replace(inner, **inner_changes)
    write_dataset_dir(tmp_path / "outer", outer)
    write_dataset_dir(tmp_path / "inner", inner)
    return tmp_path / "outer", tmp_path / "inner"


def test_cli_writes_depth_confidence_and_into_the_dataset(tmp_path):
    outer, inner = _write_pair(tmp_path)
    out, conf = tmp_path / "depth.exr", tmp_path / "conf.exr"
    assert main(["-q", "depth", str(outer), str(inner), "-o", str(out), "--confidence", str(conf),
                 "--write-into", str(outer)]) == 0
    depth = read_image(out)[..., 0]
    c = read_image(conf)[..., 0]
    assert depth.shape == (36, 48) and np.isnan(depth).any() and np.isfinite(depth).any()
    assert np.all((c >= 0) & (c <= 1))
    doc = json.loads((outer / "dataset.json").read_text())
    assert doc["depth"] == "depth.exr"
    stored = load_dataset(outer, images=False).depth
    np.testing.assert_array_equal(np.isfinite(stored), np.isfinite(depth))
    # --range replaces the searched stretch: a range the object is not in finds nothing
    assert main(["-q", "depth", str(outer), str(inner), "-o", str(out), "--range", "0.1,0.3"]) == 0
    assert np.isnan(read_image(out)).all()


def _refused(capsys, args, *needles):
    assert main(["-q", "depth", *map(str, args)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    for needle in needles:
        assert needle in err
    return err


def test_cli_refuses_pairs_it_cannot_use(tmp_path, capsys):
    outer, inner = _write_pair(tmp_path)
    out = tmp_path / "d.exr"
    _refused(capsys, [inner, outer, "-o", out], str(outer / "dataset.json"), "inside the outer")
    other = tmp_path / "other"
    shutil.copytree(inner, other)
    doc = json.loads((other / "dataset.json").read_text())
    doc["intrinsics"]["fx"] *= 1.1
    (other / "dataset.json").write_text(json.dumps(doc))
    _refused(capsys, [outer, other, "-o", out], str(other / "dataset.json"), "intrinsics")
    doc["intrinsics"]["fx"] /= 1.1
    doc["lights"] = doc["lights"][:5]
    (other / "dataset.json").write_text(json.dumps(doc))
    _refused(capsys, [outer, other, "-o", out], str(other / "dataset.json"), "5 lights")
    _refused(capsys, [outer, inner, "-o", tmp_path / "d.png"], "d.png")
    _refused(capsys, [outer, inner, "-o", out, "--range", "2,1"], "--range")
    (tmp_path / "file").write_text("")
    _refused(capsys, [outer, inner, "-o", tmp_path / "file" / "d.exr"], "cannot create output directory")
    assert not out.exists()


def test_cli_refuses_different_sizes(tmp_path, capsys):
    outer, _ = _write_pair(tmp_path)
    _, _, small, _, _ = _pair("lambert", width=40, height=30)
    write_dataset_dir(tmp_path / "small", small)
    _refused(capsys, [outer, tmp_path / "small", "-o", tmp_path / "d.exr"], "40x30", "one camera")


def test_cli_fill_gives_every_mask_pixel_a_depth(tmp_path):
    """--fill: found depths as they are, an empty pixel's best fit where it has one, the rest interpolated."""
    outer, inner = _write_pair(tmp_path)
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    strict = ["--min-confidence", "0.9"]  # many empty pixels, most with a best fit
    assert main(["-q", "depth", str(outer), str(inner), "-o", str(a), *strict]) == 0
    assert main(["-q", "depth", str(outer), str(inner), "-o", str(b), *strict, "--fill"]) == 0
    found, filled = read_image(a)[..., 0], read_image(b)[..., 0]
    mask = load_dataset(outer, images=False).mask
    assert np.isfinite(filled[mask]).all()
    kept = np.isfinite(found)
    np.testing.assert_array_equal(filled[kept], found[kept])
    res = recover_depth(load_dataset(outer), load_dataset(inner), min_confidence=0.9)
    fitted = mask & ~kept & np.isfinite(res.fit)
    assert fitted.sum() > 50
    np.testing.assert_allclose(filled[fitted], res.fit[fitted], rtol=1e-6)


def test_a_highlight_does_not_make_the_diffuse_samples_dark():
    """A glossy pixel: a diffuse falloff under 20 lights and one highlight 50 times brighter.  Its reference
    level is its 4th-brightest sample, so the diffuse samples are compared (a level set by the highlight
    would leave only the highlight) and the highlight weighs less than the light around it."""
    from vidcomp.shape import DARK_FRACTION, _observations, _weight_of
    diffuse = np.linspace(1.0, 0.3, 20)
    lum = np.append(diffuse, 50.0).astype(np.float32)[:, None, None]
    _, share, logfloor = _observations(lum)
    assert np.all(share[:20, 0, 0] > 0)
    assert np.isclose(np.exp(logfloor[0, 0]), DARK_FRACTION * diffuse[2], rtol=1e-5)
    assert np.isclose(share[20, 0, 0], 50.0 / diffuse[2], rtol=1e-5)  # the fit's regressors take the share
    w = np.array([_weight_of(float(q)) for q in share[:, 0, 0]])
    assert 0 < w[20] < w[:20].min()  # ... its weight is the inverse


class _Images:
    """What the one-bounce light reads of a dataset: its intrinsics, its lights (a count) and its images."""

    def __init__(self, K, images):
        self.K, self._images, self.positions = K, images, np.zeros((len(images), 3))

    def image(self, k):
        return self._images[k]


def test_one_bounce_light_matches_the_form_factor_integral():
    """A V-groove seen head on (faces z = 1.2 - 0.8 |x|, facing each other), the right face showing a
    luminance ramp.  The light it sends a point of the left face is the integral of L cos cos / r^2 over
    its visible part, here summed over 2.4 million samples of the exact plane.  The depth map's 4x4 pixel
    patches (their mean position, a normal from the blurred depth, the projected area) give it within
    BOUNCE_FORM_FACTOR (measured 1.1-1.2 % low at the four points).  A face does not light itself: with the
    light on the left face only, its own points get none but from the few patches across the fold."""
    from vidcomp.shape import _bounce
    w, h, f, slope, apex = 160, 120, 200.0, 0.8, 1.2
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rx, ry = (u - K[0, 2]) / f, (v - K[1, 2]) / f
    z = apex / (1 + slope * np.abs(rx))
    x, y = rx * z, ry * z

    def ramp(x, y):
        return np.where(x > 0, 1.0 + 2.0 * x + y, 0.0)

    right = np.repeat(ramp(x, y)[..., None], 3, axis=2).astype(np.float32)
    left = np.repeat((x < 0)[..., None], 3, axis=2).astype(np.float32)
    ds = _Images(K, [right, left])
    bounced, again = _bounce(z.astype(np.float32), ds, ds)
    np.testing.assert_array_equal(bounced, again)  # both datasets alike

    xs, ys = np.linspace(0, 0.6, 1201)[1:], np.linspace(-0.5, 0.5, 2001)
    xb, yb = np.meshgrid(xs, ys)
    zb = apex - slope * xb
    ub, vb = f * xb / zb + K[0, 2], f * yb / zb + K[1, 2]
    seen = (ub >= -0.5) & (ub < w - 0.5) & (vb >= -0.5) & (vb < h - 0.5)
    da = (xs[1] - xs[0]) * (ys[1] - ys[0]) * np.hypot(slope, 1)
    n_left, n_right = (np.array([s_ * slope, 0, -1.0]) / np.hypot(slope, 1) for s_ in (1, -1))
    for py, px in [(60, 30), (60, 50), (30, 40), (90, 20)]:
        d = np.stack([xb, yb, zb], -1) - np.array([x[py, px], y[py, px], z[py, px]])
        r2 = (d ** 2).sum(-1)
        cos_p = np.maximum(d @ n_left, 0) / np.sqrt(r2)
        cos_q = np.maximum(-(d @ n_right), 0) / np.sqrt(r2)
        exact = (ramp(xb, yb) * cos_p * cos_q / r2 * da * seen).sum()
        assert abs(bounced[0, py, px] / exact - 1) <= BOUNCE_FORM_FACTOR, (py, px, bounced[0, py, px], exact)
        assert bounced[1, py, px] <= 0.02 * bounced[0, py, px]


def test_a_facet_across_a_shadow_edge_weighs_less():
    """A sample interpolated from three outer images that agree keeps its weight; one whose facet has a
    shadowed corner (corners 1, 1, 0 at equal weights: std / mean = 0.71) weighs 1 / (1 + 0.5 / 0.2^2)."""
    from vidcomp.shape import SPREAD, _residuals
    f = np.float32
    corners = {"agree": [1.0, 1.0, 1.0], "shadow edge": [1.0, 1.0, 0.0]}
    got = {}
    for name, c in corners.items():
        c = np.array(c) * 0.8
        pred = np.zeros((1, 1, 5), f)
        pred[0, 0, :4] = c.mean(), 0.0, 1.0, (c ** 2).mean() / 0.8 ** 2  # luminance, -, ones, squares / scale^2
        out = [np.zeros((1, 1), f) for _ in range(5)]
        wsum, cnt = np.zeros((1, 1), f), np.zeros((1, 1), np.int16)
        _residuals(pred, np.log(np.full((1, 1), c.mean(), f)), np.ones((1, 1), f), np.full((1, 1), -10, f),
                   np.zeros((1, 1), np.uint8), 0.0, np.zeros((1, 1), f), np.ones((1, 1), np.bool_), SPREAD, 0.8,
                   *out, wsum, cnt)
        got[name] = (float(out[4][0, 0]), float(wsum[0, 0]), int(cnt[0, 0]))
    assert got["agree"] == (1.0, 1.0, 1)
    expect = 1 / (1 + 0.5 / SPREAD ** 2)
    assert np.isclose(got["shadow edge"][0], expect, rtol=1e-5) and np.isclose(got["shadow edge"][1], expect, rtol=1e-5)


class _HalfImages(_Images):
    """... and a float16 store's dtype and size, as a uint16 (float16 bits) dataset has."""

    def __init__(self, K, images):
        super().__init__(K, images)
        self.images = np.zeros(1, np.uint16)
        self.height, self.width = images[0].shape[:2]
        self.clipped = None


def test_facet_spread_channels_keep_dark_pixels_in_float16():
    """The squared-luminance channel of a float16 stack: a pixel 1000 x darker than the brightest keeps its
    square to float16's precision (scaled into its normal range, not its subnormal one), so its facets'
    spread is measured as well as a bright pixel's."""
    from vidcomp.shape import _outer_stack
    lum = np.full((2, 4, 4), 1e-3, np.float32)
    lum[:, 0, 0] = 1.0  # the brightest pixel sets the scale
    images = [np.repeat(v[..., None], 3, axis=2) for v in lum]
    stack, scale = _outer_stack(_HalfImages(np.eye(3), images), None, None, 0)
    assert stack.dtype == np.uint16  # float16 bits
    half = stack.view(np.float16).astype(np.float64)
    np.testing.assert_allclose(half[..., 3] * scale ** 2, lum.astype(np.float64) ** 2, rtol=2e-3)
    np.testing.assert_array_equal(half[..., 2], 1.0)


def test_depth_says_why_pixels_are_empty(tmp_path, caplog):
    """The log counts the empty pixels by reason: too few samples, a best fit at a range end, a low
    confidence; the counts add up to the empty pixels.  A range that stops in front of the sphere
    (0.85-0.96 m) leaves most of it at the range's end."""
    import logging
    import re

    from vidcomp.pipeline import depth_map
    outer, inner = _write_pair(tmp_path)
    for z_range, expect_ends in ((None, False), ((0.75, 0.85), True)):
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="vidcomp"):
            res = depth_map(outer, inner, tmp_path / "d.exr", z_range=z_range)
        said = [r.getMessage() for r in caplog.records if "no measured depth" in r.getMessage()]
        assert len(said) == 1, said
        n, few, ends, low = map(int, re.search(r"(\d+) pixels of the .* no measured depth: (\d+) too few .*, "
                                               r"(\d+) a best fit .*, (\d+) a confidence", said[0]).groups())
        mask = load_dataset(outer, images=False).mask
        assert n == int((np.isnan(res.depth) & mask).sum()) == few + ends + low
        if expect_ends:
            assert n == int(mask.sum()) and ends > n / 2
