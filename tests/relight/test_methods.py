"""Relighting against analytic truth (Phong sphere before a Lambertian wall)."""

import numpy as np
import pytest
from conftest import gray_levels
from tolerances import (ANALYTIC_BETWEEN_5DEG, ANALYTIC_NEAR_5DEG_SPHERE, CONVERGENCE_FACTOR, EXACT_REL)

from vidcomp import AreaLight, DirectionalLight, InputError, PointLight, relight
from vidcomp.relight.kernels import CLAMPED, NO_DEPTH, OUTSIDE
from vidcomp.synthetic import AnalyticScene, angles_to_dirs, make_dataset, quarter_sphere_directions

METHODS = ("nearest", "barycentric", "depth")


def _between(scene, step, frac=1.0, n=3):
    """Light positions half a step off the grid in both angles."""
    az = np.array([-37.5, 12.5, 42.5])[:n] + step / 2
    el = np.array([22.5, 41.0, 62.5])[:n] + step / 2
    return [PointLight(scene.center + frac * scene.light_radius * d, 1.0) for d in angles_to_dirs(az, el)]


@pytest.mark.parametrize("method", METHODS)
def test_light_at_dataset_position_reproduces_image(phong10, method):
    for i in (0, 17, len(phong10.positions) - 1):
        img = relight(phong10, [PointLight(phong10.positions[i], 1.0)], method=method)
        ref = phong10.images[i]
        assert np.allclose(img, ref, rtol=EXACT_REL, atol=EXACT_REL * ref.max())


def test_barycentric_beats_nearest_between_samples(phong_scene, phong5):
    for light in _between(phong_scene, 5.0):
        truth = phong_scene.render([light])
        e = {m: gray_levels(relight(phong5, [light], method=m), truth, phong5.mask) for m in METHODS}
        assert e["barycentric"] < e["nearest"]
        assert e["barycentric"] < ANALYTIC_BETWEEN_5DEG
        assert e["depth"] < ANALYTIC_BETWEEN_5DEG


def test_depth_beats_barycentric_near(phong_scene, phong5):
    sphere = phong5.mask
    for d in angles_to_dirs(np.array([12.5, -22.5, 32.5]), np.array([47.5, 52.5, 67.5])):
        light = PointLight(phong5.center + phong5.radius / 3 * d, 1.0)
        truth = phong_scene.render([light])
        _, info = relight(phong5, [light], method="depth", return_info=True)
        # pixels whose ray leaves the sampled quarter sphere are projected (flagged): not representable
        valid = sphere & (info.flags & OUTSIDE == 0)
        assert valid.sum() > 0.2 * sphere.sum()
        e = {m: gray_levels(relight(phong5, [light], method=m), truth, valid) for m in METHODS}
        assert e["depth"] < ANALYTIC_NEAR_5DEG_SPHERE
        assert e["depth"] * 5 < e["barycentric"]


def test_depth_converges_with_sampling(phong_scene, phong10, phong5):
    light = PointLight(phong5.center + phong5.radius / 3 * angles_to_dirs(12.3, 47.2), 1.0)
    truth = phong_scene.render([light])
    img10, info = relight(phong10, [light], method="depth", return_info=True)
    valid = phong10.mask & (info.flags & OUTSIDE == 0)
    e10 = gray_levels(img10, truth, valid)
    e5 = gray_levels(relight(phong5, [light], method="depth"), truth, valid)
    assert e5 * CONVERGENCE_FACTOR < e10


def test_directional_is_point_at_infinity(phong_scene, phong5):
    d = angles_to_dirs(12.0, 37.0)
    far = 1e4
    light_p = PointLight(phong5.center + far * d, (far / phong5.radius) ** 2)
    for m in METHODS:
        a, info = relight(phong5, [DirectionalLight(d, 1.0)], method=m, return_info=True)
        b = relight(phong5, [light_p], method=m)
        # at 1e4 m the rays from points 0.15 m apart differ by 1.5e-5 rad: a shadow edge
        # interpolated over a 5-degree triangle moves by up to ~1e-3 of the image's range.
        # Rays leaving the sampled region are projected onto the boundary edge their walk
        # leaves by, which can switch at a corner of the region: those pixels are excluded.
        ok = np.ones(a.shape[:2], bool) if info.flags is None else (info.flags & OUTSIDE) == 0
        assert np.allclose(a[ok], b[ok], rtol=1e-3, atol=1e-3 * a.max())
    truth = phong_scene.render([DirectionalLight(d, 1.0)])
    assert gray_levels(relight(phong5, [DirectionalLight(d, 1.0)], method="depth"), truth,
                       phong5.mask) < ANALYTIC_BETWEEN_5DEG


@pytest.mark.parametrize("method", METHODS)
def test_linear_and_superposition(phong10, phong_scene, method):
    a, b = _between(phong_scene, 10.0, n=2)
    ia = relight(phong10, [a], method=method)
    ib = relight(phong10, [b], method=method)
    ab = relight(phong10, [a, b], method=method)
    assert np.allclose(ab, ia + ib, rtol=1e-5, atol=1e-7)
    twice = relight(phong10, [PointLight(a.position, 2.0)], method=method)
    assert np.allclose(twice, 2 * ia, rtol=1e-5, atol=1e-7)
    rgb = relight(phong10, [PointLight(a.position, [1.0, 0.5, 0.0])], method=method)
    assert rgb.shape[2] == 3
    assert np.allclose(rgb[..., 1:2], 0.5 * ia, rtol=1e-5, atol=1e-7) and np.all(rgb[..., 2] == 0)


def test_area_light_converges_to_its_integral(phong_scene, phong5):
    area = AreaLight(phong5.center + np.array([0.05, -0.45, -0.3]), [0.2, 0, 0], [0, 0, 0.2], 1.0)
    img = relight(phong5, [area], method="depth")
    # reference: the same parallelogram as a dense 24x24 sheet of point lights
    n = 24
    pts = [PointLight(area.center + ((i + .5) / n - .5) * area.u + ((j + .5) / n - .5) * area.v, 1.0 / n ** 2)
           for i in range(n) for j in range(n)]
    truth = phong_scene.render(pts)
    assert gray_levels(img, truth, phong5.mask) < ANALYTIC_BETWEEN_5DEG
    lam = AreaLight(area.center, area.u, area.v, 1.0, "lambertian")
    assert np.all(np.isfinite(relight(phong5, [lam], method="depth")))


def test_auto_picks_cheap_for_far_and_depth_for_near(phong_scene, phong5):
    far = PointLight(phong5.positions[40], 1.0)
    _, info = relight(phong5, [far], return_info=True)
    assert info.method == "nearest"
    near = _between(phong_scene, 5.0, frac=1 / 3, n=1)[0]
    _, info = relight(phong5, [near], return_info=True)
    assert info.method == "depth" and info.auto_errors["barycentric"] > 1.0


# --- numerical extremes: nothing non-finite, flags say what happened ---------------------------

def _finite(img):
    return np.all(np.isfinite(img)) and np.all(img >= 0)


@pytest.mark.parametrize("method", METHODS)
def test_light_at_surface_point_and_inside_object(phong10, method):
    p = phong10.points[60, 80].astype(float)  # a point on the sphere
    for pos in (p, phong10.center, phong10.center + [0.0, 0.0, -0.05]):
        img, info = relight(phong10, [PointLight(pos, 1.0)], method=method, return_info=True)
        assert _finite(img)
        if method == "depth" and pos is p:
            assert info.flags[60, 80] & CLAMPED


@pytest.mark.parametrize("method", METHODS)
def test_light_very_far(phong10, method):
    d = angles_to_dirs(22.0, 33.0)
    img = relight(phong10, [PointLight(phong10.center + 1e6 * d, 1e12)], method=method)
    ref = relight(phong10, [DirectionalLight(d, 1e12 * (phong10.radius / 1e6) ** 2)], method=method)
    assert _finite(img) and np.allclose(img, ref, rtol=1e-3, atol=1e-6)


def test_grazing_and_outside_the_sampled_region(phong10):
    # below the lowest sampled elevation and behind the object: outside the quarter sphere
    for d in (angles_to_dirs(0.0, -20.0), np.array([0.0, 0.0, 1.0]), angles_to_dirs(89.9, 1.0)):
        for m in METHODS:
            img, info = relight(phong10, [DirectionalLight(d, 1.0)], method=m, return_info=True)
            assert _finite(img)
        assert info.flags is not None
    img, info = relight(phong10, [DirectionalLight(np.array([0.0, 0.0, 1.0]), 1.0)], method="barycentric",
                        return_info=True)
    assert info.light_outside.all() and info.notes


def test_three_light_dataset(phong_scene):
    dirs = angles_to_dirs(np.array([0.0, 20.0, 10.0]), np.array([20.0, 20.0, 40.0]))
    ds = make_dataset(phong_scene, dirs)
    for m in METHODS:
        inside = relight(ds, [PointLight(ds.center + 0.6 * angles_to_dirs(10.0, 26.0), 1.0)], method=m)
        outside, info = relight(ds, [DirectionalLight(angles_to_dirs(-60.0, 70.0), 1.0)], method=m,
                                return_info=True)
        assert _finite(inside) and _finite(outside)


def test_black_saturated_and_hdr_pixels(phong10):
    ds = make_dataset(AnalyticScene(brdf="phong"), quarter_sphere_directions(10.0))
    ds.images[:, :10] = 0.0          # black rows
    ds.images[:, 10:20] = 1.0        # saturated rows
    ds.images[:, 20:30] = 1e6        # HDR
    light = PointLight(ds.center + 0.2 * angles_to_dirs(5.0, 30.0), 1.0)
    for m in METHODS:
        img = relight(ds, [light], method=m)
        assert _finite(img)
        assert np.all(img[:10] == 0)
        assert img[20:30].max() > 1e5


def test_missing_depth_pixels_fall_back_flagged(phong10):
    ds = make_dataset(AnalyticScene(brdf="phong"), quarter_sphere_directions(10.0))
    ds.depth[:, :40] = np.nan
    ds.__dict__.pop("points", None)
    img, info = relight(ds, [PointLight(ds.center + 0.3 * angles_to_dirs(5.0, 30.0), 1.0)], method="depth",
                        return_info=True)
    assert _finite(img)
    assert np.all(info.flags[:, :40] & NO_DEPTH) and not np.any(info.flags[:, 40:] & NO_DEPTH)
    bary = relight(ds, [PointLight(ds.center + 0.3 * angles_to_dirs(5.0, 30.0), 1.0)], method="barycentric")
    assert np.allclose(img[:, :40], bary[:, :40], rtol=1e-5, atol=1e-7)


def test_depth_method_needs_depth(phong_scene):
    ds = make_dataset(phong_scene, quarter_sphere_directions(10.0), with_depth=False)
    with pytest.raises(InputError, match="needs a depth map"):
        relight(ds, [PointLight(ds.positions[0], 1.0)], method="depth")
    _, info = relight(ds, [PointLight(ds.positions[0] * 0.9 + ds.center * 0.1, 1.0)], return_info=True)
    assert info.method in ("nearest", "barycentric")


def test_unknown_method_lists_valid():
    with pytest.raises(InputError, match="valid: nearest, barycentric, depth, auto"):
        relight(None, [], method="fancy")


def test_flags_outside_region_in_depth(phong10):
    img, info = relight(phong10, [DirectionalLight(np.array([0.0, 1.0, 0.0]), 1.0)], method="depth",
                        return_info=True)
    assert _finite(img) and np.any(info.flags & OUTSIDE)


def test_depth_does_not_depend_on_pixel_order(phong10, phong_scene):
    """The depth kernel holds each row's triangle and walks on from it; the general walk starts
    from a cube-map seed.  Reversing and shuffling the columns changes every walk's start, so
    equal pictures show both paths settle each pixel in the same triangle with the same weights."""
    import copy
    lights = [PointLight(phong_scene.center + 0.3 * phong_scene.light_radius * angles_to_dirs(12.0, 40.0), 1.0),
              PointLight(phong_scene.center + 1.7 * phong_scene.light_radius * angles_to_dirs(-50.0, 20.0), 1.0),
              DirectionalLight(angles_to_dirs(30.0, 75.0), 1.0),
              AreaLight(phong_scene.center + 0.5 * phong_scene.light_radius * angles_to_dirs(-20.0, 50.0),
                        [0.05, 0, 0], [0, 0.05, 0], [1.0, 0.5, 0.25], emission="lambertian")]
    ref = relight(phong10, lights, method="depth")  # a grey dataset under an RGB light: 3 channels
    perm = np.random.default_rng(3).permutation(phong10.width)
    shuffled = copy.copy(phong10)
    shuffled.images = np.ascontiguousarray(phong10.images[:, :, perm])
    shuffled.depth = np.ascontiguousarray(phong10.depth[:, perm])
    shuffled.mask = phong10.mask[:, perm]
    shuffled.K = phong10.K
    pts = phong10.points[:, perm]
    shuffled.__dict__["points"] = np.ascontiguousarray(pts)
    out = relight(shuffled, lights, method="depth")
    assert np.allclose(out, ref[:, perm], rtol=EXACT_REL, atol=EXACT_REL * ref.max())


def test_depth_subsampled_is_the_full_picture_subsampled(phong10, phong_scene):
    """auto evaluates depth on every 4th pixel; those pixels must be exactly the full picture's."""
    from vidcomp.relight.kernels import depth_relight
    from vidcomp.relight.lightset import MIN_DISTANCE_FRACTION, expand_lights, light_set
    lights = [PointLight(phong_scene.center + 0.3 * phong_scene.light_radius * angles_to_dirs(12.0, 40.0), 1.0),
              PointLight(phong_scene.center + phong_scene.light_radius * angles_to_dirs(0.0, -60.0), 1.0)]
    la = light_set(phong10.triangulation, expand_lights(phong10.triangulation, lights), 1)
    tri = phong10.triangulation
    full, ff = depth_relight(phong10.images, phong10.points, tri.geometry, la)
    sub, fs = depth_relight(phong10.images, phong10.points, tri.geometry, la, step=4)
    assert np.allclose(sub, full[::4, ::4], rtol=EXACT_REL, atol=EXACT_REL * full.max())
    assert np.array_equal(fs, ff[::4, ::4])


@pytest.mark.parametrize("packed", [False, True])
def test_superposition_subsampled_is_the_full_picture_subsampled(phong10, phong_scene, packed):
    """auto's candidates read only every 4th pixel; those must be the full picture's pixels."""
    import copy
    from vidcomp.relight.lightset import expand_lights, light_set
    from vidcomp.relight.relighter import _sampled
    ds = copy.copy(phong10)
    if packed:
        ds.images = phong10.images.astype(np.float16).view(np.uint16)
    lights = [PointLight(phong_scene.center + phong_scene.light_radius * angles_to_dirs(12.0, 40.0), [1.0, 0.5, 2.0])]
    la = light_set(ds.triangulation, expand_lights(ds.triangulation, lights), 3)   # a grey dataset under an RGB light
    for method in ("nearest", "barycentric"):
        full = _sampled(ds, la, method, 1)
        sub = _sampled(ds, la, method, 4)
        assert np.allclose(sub, full[::4, ::4], rtol=EXACT_REL, atol=EXACT_REL * full.max())


def test_every_float16_value_decodes_exactly():
    """The kernels decode float16 in hardware where the CPU has F16C, else by table: every finite value exact,
    in the superposition's row decode and in the depth kernel's per-pixel decode (the sub-sampled superposition
    uses the latter)."""
    from vidcomp.relight.kernels import F16_TABLE, superpose, superpose_sub
    bits = np.arange(65536, dtype=np.uint32).astype(np.uint16)
    bits = np.where(np.isfinite(bits.view(np.float16)), bits, 0).astype(np.uint16).reshape(1, 256, 256, 1)
    want = F16_TABLE[bits[0]]
    one = np.ones((1, 1), np.float32)
    assert np.array_equal(superpose(bits, [0], one), want)
    assert np.array_equal(superpose_sub(bits, [0], one, 1), want)


def test_outside_shortcut_gives_the_walks_picture(phong10):
    # a near light behind the surface sends most rays out of the sampled region: the shortcut that projects
    # rays from surely-outside cube-map cells at once must give the picture of the full walk (the same
    # pixels projected onto the same points, to rounding: the runs of outside pixels are computed together)
    import dataclasses

    from vidcomp.relight.kernels import depth_relight
    from vidcomp.relight.lightset import expand_lights, light_set
    tri = phong10.triangulation
    b = tri.boundary
    walk = dataclasses.replace(tri, boundary=b._replace(cm2=np.full_like(b.cm2, -1.0)))
    la = light_set(phong10.triangulation, expand_lights(phong10.triangulation, [PointLight(phong10.center + [0.05, -0.1, 0.15], 1.0)]), 3)
    a, fa = depth_relight(phong10.images, phong10.points, tri.geometry, la._replace(dmin=0.006))
    c, fc = depth_relight(phong10.images, phong10.points, walk.geometry, la._replace(dmin=0.006))
    assert np.mean(fa & OUTSIDE != 0) > 0.2
    assert np.allclose(a, c, rtol=EXACT_REL, atol=EXACT_REL * a.max()) and np.array_equal(fa, fc)


@pytest.mark.parametrize("rgb", [False, True])
def test_outside_runs_give_the_per_pixel_picture(phong10, rgb):
    """Runs of rays that leave the sampled region are tested and projected together (vectorised); each
    pixel must get what the per-pixel path gives it (depth_weights: no held triangle, no runs): for rays
    the bound calls surely outside, for rays whose walk from the seed reaches the boundary, and for points
    beyond the light sphere, whose rays miss it (the fixed-distance weights)."""
    import copy

    from vidcomp.relight.kernels import depth_relight, depth_weights
    from vidcomp.relight.lightset import MIN_DISTANCE_FRACTION, expand_lights, light_set
    from vidcomp.relight.kernels import cell_index_many as _cell_index_many
    ds = copy.copy(phong10)
    if rgb:  # three channels: the runs are gathered contiguously
        ds.images = np.ascontiguousarray(phong10.images * np.array([1.0, 0.6, 0.3], np.float32))
    tri = ds.triangulation
    lights = [PointLight(ds.center + [0.05, -0.1, 0.15], [1.0, 0.7, 0.2]),
              DirectionalLight(angles_to_dirs(30.0, 75.0), 1.0)]
    m = ds.points.reshape(-1, 3).astype(np.float64) - tri.center
    kinds = np.zeros(2, np.int64)
    crossings = 0
    for light in lights:
        la = light_set(ds.triangulation, expand_lights(ds.triangulation, [light]), 3)
        out, flags = depth_relight(ds.images, ds.points, tri.geometry, la)
        idx, w, _ = depth_weights(tri.geometry, la, ds.points)
        img = ds.images.transpose(1, 2, 0, 3)  # (H, W, N, C)
        ref = sum(w[0, ..., k, None] * np.take_along_axis(img, idx[0, ..., k, None, None].astype(np.int64), 2)[:, :, 0]
                  for k in range(3)) * la.inten[0]
        assert np.allclose(out, ref, rtol=EXACT_REL, atol=EXACT_REL * ref.max())
        out_px = (flags & OUTSIDE != 0).ravel()
        if isinstance(light, PointLight):
            d = light.position - ds.center - m
            u = d / np.linalg.norm(d, axis=1, keepdims=True)
        else:
            u = np.broadcast_to(la.vec[0], m.shape)
        b = np.sum(m * u, 1)
        q = m + (-b + np.sqrt(np.maximum(b * b - np.sum(m * m, 1) + tri.radius ** 2, 0)))[:, None] * u
        cells = _cell_index_many(q, tri.cube_n)
        sure = np.sum(m * m, 1) < tri.boundary[3][cells]
        kinds += np.sum(out_px & sure), np.sum(out_px & ~sure)
        # a run goes on into the next cube-map cell while the nearest edge stays the same: such neighbours
        # must be there, or the test would not see that part of the run
        o = (flags & OUTSIDE != 0)[:, :-1] & (flags & OUTSIDE != 0)[:, 1:]
        same_edge = np.all((idx[0, :, :-1] == idx[0, :, 1:]) & ((w[0, :, :-1] == 0) == (w[0, :, 1:] == 0)), -1)
        crossing = cells.reshape(ds.height, ds.width)[:, :-1] != cells.reshape(ds.height, ds.width)[:, 1:]
        crossings += np.sum(o & same_edge & crossing)
    assert np.all(kinds > 500)  # both kinds of outside ray are there in numbers
    assert crossings > 50


def test_depth_picture_does_not_depend_on_the_row_bands(phong10, phong_scene, monkeypatch):
    """The kernel relights bands of rows, a band's rows in order, and sizes each held triangle's chunk from
    where its run ended in the row above: only how many pixels are tested at once, never which triangle or
    weights a pixel gets; the threads take bands in turns.  One-row bands (no guesses), odd bands, one band
    for the whole image (a thread finds none left) and the default, on one thread and on all, must give the
    same picture, every row written once (to rounding: how far an outside run reaches depends on the chunk,
    and a pixel the run does not reach is projected by the scalar path, equal to a few ulps)."""
    import numba
    from vidcomp.relight import kernels
    from vidcomp.relight.kernels import _rows
    from vidcomp.relight.lightset import MIN_DISTANCE_FRACTION, expand_lights, light_set
    lights = [PointLight(phong_scene.center + 0.3 * phong_scene.light_radius * angles_to_dirs(12.0, 40.0), 1.0),
              PointLight(phong10.center + [0.05, -0.1, 0.15], 1.0)]  # a near light and one behind the surface
    la = light_set(phong10.triangulation, expand_lights(phong10.triangulation, lights), 3)
    tri = phong10.triangulation

    def run():
        return kernels.depth_relight(phong10.images, phong10.points, tri.geometry, la)
    ref, fref = run()
    threads = numba.get_num_threads()
    try:
        for nthreads in sorted({1, threads}):
            numba.set_num_threads(nthreads)
            for rows in (1, 7, phong10.height):
                monkeypatch.setattr(_rows, "band_rows", lambda _, rows=rows: rows)
                out, fl = run()
                assert np.allclose(out, ref, rtol=EXACT_REL, atol=EXACT_REL * ref.max()), (nthreads, rows)
                assert np.array_equal(fl, fref), (nthreads, rows)
    finally:
        numba.set_num_threads(threads)


def test_band_counter_hands_out_each_value_once():
    """The bands' counter under contention: every thread adds in a tight loop, and no value is taken twice
    or skipped (a plain load, add and store would lose updates between two threads)."""
    import numba

    from vidcomp.relight.kernels._compile import fetch_add as _fetch_add
    from vidcomp.relight.kernels._rows import band_rows as _band_rows

    @numba.njit(parallel=True)
    def take(counter, got, per_thread):
        for t in numba.prange(got.shape[0]):
            for i in range(per_thread):
                got[t, i] = _fetch_add(counter)

    n = max(2, numba.get_num_threads())
    got = np.empty((n, 20000), np.int64)
    counter = np.zeros(1, np.int64)
    take(counter, got, got.shape[1])
    assert counter[0] == got.size and np.array_equal(np.sort(got.ravel()), np.arange(got.size))
    assert all(1 <= _band_rows(rows) <= max(1, min(32, rows)) for rows in range(1, 400))


@pytest.mark.parametrize("shape", [(37, 53), (1, 1), (64, 8)])
def test_flag_counts_match_numpy(shape):
    from vidcomp.relight.kernels import flag_counts
    rng = np.random.default_rng(shape[0])
    flags = (rng.integers(0, 16, shape) * (rng.random(shape) < 0.3)).astype(np.uint8)
    flags[shape[0] // 2] = 0  # an empty row among full ones
    mask = rng.random(shape) < 0.5
    bits = (1, 2, 4, 8)
    counts, none = flag_counts(flags)
    assert counts.tolist() == [np.count_nonzero(flags & b) for b in bits] and not none.any()
    counts_m, inside = flag_counts(flags, mask)
    assert np.array_equal(counts_m, counts)
    assert inside.tolist() == [np.count_nonzero((flags & b).astype(bool) & mask) for b in bits]
    assert flag_counts(flags, np.asfortranarray(mask))[1].tolist() == inside.tolist()  # any layout


def test_no_depth_note_only_when_inside_the_mask(phong10):
    light = [PointLight(phong10.center + 0.3 * angles_to_dirs(5.0, 30.0), 1.0)]
    for cols, noted in ((slice(0, 2), False), (slice(70, 90), True)):
        ds = make_dataset(AnalyticScene(brdf="phong"), quarter_sphere_directions(10.0))
        assert ds.mask[:, cols].any() == noted  # the columns without depth miss the object, or not
        ds.depth[:, cols] = np.nan
        ds.__dict__.pop("points", None)
        _, info = relight(ds, light, method="depth", return_info=True)
        n = int(np.count_nonzero(info.flags & NO_DEPTH))
        assert n == ds.height * (cols.stop - cols.start)
        assert any(f"{n} pixels have no depth" in s for s in info.notes) == noted, info.notes


def test_depth_weights_of_any_points_array_are_the_images(phong10, phong_scene):
    """depth_weights takes row segments in turns, and the GPU path passes the pixels it leaves to the CPU as
    one (1, n) row: the same points as an image, as one row, on one thread and on all, get the same
    corners and weights (the walk restarts at each segment; pixels on an edge may name the neighbour
    across it, with the same weights to rounding)."""
    import numba

    from vidcomp.relight.kernels import depth_weights
    from vidcomp.relight.lightset import expand_lights, light_set
    lights = [PointLight(phong_scene.center + 0.3 * phong_scene.light_radius * angles_to_dirs(12.0, 40.0), 1.0),
              PointLight(phong10.center + [0.05, -0.1, 0.15], 1.0)]  # a near light and one behind the surface
    la = light_set(phong10.triangulation, expand_lights(phong10.triangulation, lights), 3)
    ref_i, ref_w, _ = depth_weights(phong10.triangulation.geometry, la, phong10.points)
    nl, h, w = ref_i.shape[:3]
    threads = numba.get_num_threads()
    try:
        for nthreads in sorted({1, threads}):
            numba.set_num_threads(nthreads)
            for pts in (phong10.points, phong10.points.reshape(1, -1, 3), phong10.points.reshape(-1, 1, 3)):
                i, wt = (a.reshape(nl, h, w, 3) for a in depth_weights(phong10.triangulation.geometry, la, pts)[:2])
                same = (i == ref_i).all(-1)
                assert same.mean() > 0.999, (nthreads, pts.shape)
                assert np.allclose(wt[same], ref_w[same], rtol=1e-6, atol=1e-7 * ref_w.max()), (nthreads, pts.shape)
                assert np.allclose(wt.sum(-1), ref_w.sum(-1), rtol=1e-5, atol=1e-7 * ref_w.max())
    finally:
        numba.set_num_threads(threads)
