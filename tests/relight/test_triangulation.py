import numpy as np
import pytest

from vidcomp.relight.triangulation import OUTSIDE, triangulate_lights
from vidcomp.synthetic import angles_to_dirs, quarter_sphere_directions

C = np.array([0.0, 0.0, 1.0])


def test_vertices_locate_to_themselves_and_coverage_is_a_quarter():
    d = quarter_sphere_directions(10.0)
    tri = triangulate_lights(C + 0.6 * d, C, 0.6)
    idx, w, f = tri.locate(d)
    assert not f.any()
    assert np.all(idx[np.arange(len(d)), np.argmax(w, 1)] == np.arange(len(d)))
    q = np.random.default_rng(0).normal(size=(20000, 3))
    _, w, f = tri.locate(q)
    # the sampled region spans the cell centres 5..85 deg: a bit less than a quarter sphere
    assert 0.18 < np.mean(f == 0) < 0.25
    assert np.all(np.isfinite(w)) and np.all(w >= 0) and np.allclose(w.sum(1), 1)


def test_hole_is_not_interpolated_across():
    d = quarter_sphere_directions(5.0, hole=(-20, 20, 30, 60))
    tri = triangulate_lights(C + 0.6 * d, C, 0.6)
    _, _, f = tri.locate(angles_to_dirs(np.array([0.0, 2.0]), np.array([45.0, 44.0])))
    assert np.all(f == OUTSIDE)
    _, _, f = tri.locate(angles_to_dirs(np.array([40.0]), np.array([45.0])))
    assert np.all(f == 0)
    assert len(tri.boundary_edges()) > 0


def test_projection_lands_on_the_nearest_edge():
    d = quarter_sphere_directions(10.0)
    tri = triangulate_lights(C + 0.6 * d, C, 0.6)
    q = angles_to_dirs(30.0, -10.0)       # 15 deg below the lowest row (elevation 5)
    idx, w, f = tri.locate(q)
    assert f[0] == OUTSIDE
    p = w[0] @ tri.dirs[idx[0]]
    el = np.degrees(np.arcsin(-p[1] / np.linalg.norm(p)))
    assert abs(el - 5.0) < 0.5


def test_three_lights_and_degenerate_sets():
    d = angles_to_dirs(np.array([0.0, 20.0, 10.0]), np.array([20.0, 20.0, 40.0]))
    tri = triangulate_lights(C + 0.6 * d, C, 0.6)
    assert len(tri.tris) == 1
    _, w, f = tri.locate(angles_to_dirs(10.0, 26.0))
    assert f[0] == 0 and np.all(w > 0)
    ring = angles_to_dirs(np.arange(0, 360, 30.0), np.zeros(12))   # a great circle
    with pytest.raises(ValueError, match="degenerate"):
        triangulate_lights(C + 0.6 * ring, C, 0.6)
    small = angles_to_dirs(np.arange(0, 360, 30.0), np.full(12, 60.0))  # a small circle: a flat cap
    tri = triangulate_lights(C + 0.6 * small, C, 0.6)
    _, _, f = tri.locate(angles_to_dirs(0.0, 89.0))
    assert f[0] == 0


def test_full_sphere_has_no_boundary():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(400, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    tri = triangulate_lights(C + 0.6 * d, C, 0.6)
    assert len(tri.boundary_edges()) == 0
    _, _, f = tri.locate(rng.normal(size=(5000, 3)))
    assert not f.any()
