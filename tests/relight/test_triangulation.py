import numpy as np
import pytest
from tolerances import FACET_INSIDE_ABS, NEAREST_BOUNDARY_RAD, PROJECTION_ELEVATION_DEG, QUARTER_COVERAGE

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
    assert QUARTER_COVERAGE[0] < np.mean(f == 0) < QUARTER_COVERAGE[1]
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
    assert abs(el - 5.0) < PROJECTION_ELEVATION_DEG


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


def _nearest_boundary_point(tri, q, n=4001):
    """Brute force: the boundary arcs sampled densely, the sample nearest each direction (unit vectors)."""
    e = tri.boundary_edges()
    a, b = tri.dirs[e[:, 0]], tri.dirs[e[:, 1]]
    s = np.linspace(0.0, 1.0, n)[None, :, None]
    pts = (1 - s) * a[:, None] + s * b[:, None]
    pts = (pts / np.linalg.norm(pts, axis=2, keepdims=True)).reshape(-1, 3)
    qn = q / np.linalg.norm(q, axis=1, keepdims=True)
    return pts[np.argmax(qn @ pts.T, axis=1)]


@pytest.mark.parametrize("hole", [None, pytest.param((-20, 20, 30, 60), marks=pytest.mark.slow)])  # brute force
def test_projection_is_the_nearest_boundary_point(hole):
    # outside directions everywhere around the region (behind it, beside it, in a hole): each lands on the
    # boundary point nearest to it, whichever edge the walk left by. Tolerance: the brute force samples
    # each 5-10 degree arc every ~0.002 degrees, so it is within 1e-4 rad of the true nearest point.
    d = quarter_sphere_directions(10.0 if hole is None else 5.0, hole=hole)
    tri = triangulate_lights(C + 0.6 * d, C, 0.6)
    q = np.random.default_rng(1).normal(size=(3000, 3))
    idx, w, f = tri.locate(q)
    out = f == OUTSIDE
    assert out.sum() > 1000
    p = np.einsum("mk,mkj->mj", w[out], tri.rel[idx[out]])
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    ref = _nearest_boundary_point(tri, q[out])
    qn = q[out] / np.linalg.norm(q[out], axis=1, keepdims=True)
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", p, qn), -1, 1))
    ang_ref = np.arccos(np.clip(np.einsum("ij,ij->i", ref, qn), -1, 1))
    # the same distance (ties between two equally near edges may pick either point)
    assert np.max(np.abs(ang - ang_ref)) < NEAREST_BOUNDARY_RAD


def test_surely_outside_cells_see_no_facet():
    # boundary[3]: a ray from a point this near the centre whose sphere point falls in the cell meets no
    # facet. Checked against the flat facets themselves: rays from random points to random sphere points
    # in such cells, intersected with every facet by brute force.
    d = quarter_sphere_directions(10.0)
    tri = triangulate_lights(C + 0.6 * d, C, 0.6)
    from vidcomp.relight.kernels import cell_index_many as _cell_index_many
    cm2 = tri.boundary[3]
    assert np.mean(cm2 > 0) > 0.5
    rng = np.random.default_rng(2)
    m = rng.normal(size=(20000, 3)) * 0.15
    m = m[np.linalg.norm(m, axis=1) < 0.5]  # inside the light sphere
    u = rng.normal(size=m.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    b = np.sum(m * u, 1)
    s = -b + np.sqrt(b * b - (np.sum(m * m, 1) - 0.36))
    q = m + s[:, None] * u
    sure = np.sum(m * m, 1) < cm2[_cell_index_many(q, tri.cube_n)]
    assert sure.sum() > 5000
    m, u = m[sure], u[sure]
    nu = u @ tri.normal.T                                            # (M, T)
    k = tri.offset[None, :] - m @ tri.normal.T
    hit = m[:, None, :] + (k / np.where(nu > 0, nu, 1.0))[..., None] * u[:, None, :]
    w = np.einsum("tij,mtj->mti", tri.minv, hit)
    assert not np.any((nu > 0) & (k > 0) & np.all(w >= -FACET_INSIDE_ABS, axis=2))
