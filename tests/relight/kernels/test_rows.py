"""The depth kernel over rows (``_rows``): sub-sampling, the outside shortcut and runs, the row bands."""

import numpy as np
import pytest
from tolerances import EXACT_REL

from vidcomp import DirectionalLight, PointLight
from vidcomp.relight.kernels import OUTSIDE
from vidcomp.synthetic import angles_to_dirs


def test_depth_subsampled_is_the_full_picture_subsampled(phong10, phong_scene):
    """auto evaluates depth on every 4th pixel; those pixels must be exactly the full picture's."""
    from vidcomp.relight.kernels import depth_relight
    from vidcomp.relight.lightset import expand_lights, light_set
    lights = [PointLight(phong_scene.center + 0.3 * phong_scene.light_radius * angles_to_dirs(12.0, 40.0), 1.0),
              PointLight(phong_scene.center + phong_scene.light_radius * angles_to_dirs(0.0, -60.0), 1.0)]
    la = light_set(phong10.triangulation, expand_lights(phong10.triangulation, lights), 1)
    tri = phong10.triangulation
    full, ff = depth_relight(phong10.images, phong10.points, tri.geometry, la)
    sub, fs = depth_relight(phong10.images, phong10.points, tri.geometry, la, step=4)
    assert np.allclose(sub, full[::4, ::4], rtol=EXACT_REL, atol=EXACT_REL * full.max())
    assert np.array_equal(fs, ff[::4, ::4])


def test_outside_shortcut_gives_the_walks_picture(phong10):
    # a near light behind the surface sends most rays out of the sampled region: the shortcut that projects
    # rays from surely-outside cube-map cells at once must give the picture of the full walk (the same
    # pixels projected onto the same points, to rounding: the runs of outside pixels are computed together)
    import dataclasses

    from vidcomp.relight.kernels import depth_relight
    from vidcomp.relight.lightset import expand_lights, light_set
    tri = phong10.triangulation
    b = tri.boundary
    walk = dataclasses.replace(tri, geometry=tri.geometry._replace(boundary=b._replace(cm2=np.full_like(b.cm2, -1.0))))
    la = light_set(phong10.triangulation, expand_lights(phong10.triangulation, [PointLight(phong10.center + [0.05, -0.1, 0.15], 1.0)]), 3)
    a, fa = depth_relight(phong10.images, phong10.points, tri.geometry, la._replace(dmin=0.006))
    c, fc = depth_relight(phong10.images, phong10.points, walk.geometry, la._replace(dmin=0.006))
    assert np.mean(fa & OUTSIDE != 0) > 0.2
    assert np.allclose(a, c, rtol=EXACT_REL, atol=EXACT_REL * a.max()) and np.array_equal(fa, fc)


@pytest.mark.slow  # compiles the per-pixel kernel (depth_weights) for its reference
@pytest.mark.parametrize("rgb", [False, True])
def test_outside_runs_give_the_per_pixel_picture(phong10, rgb):
    """Runs of rays that leave the sampled region are tested and projected together (vectorised); each
    pixel must get what the per-pixel path gives it (depth_weights: no held triangle, no runs): for rays
    the bound calls surely outside, for rays whose walk from the seed reaches the boundary, and for points
    beyond the light sphere, whose rays miss it (the fixed-distance weights)."""
    import copy

    from vidcomp.relight.kernels import cell_index_many as _cell_index_many
    from vidcomp.relight.kernels import depth_relight, depth_weights
    from vidcomp.relight.lightset import expand_lights, light_set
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
    from vidcomp.relight.lightset import expand_lights, light_set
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
