"""Property-based checks (hypothesis) over light positions, intensities and pixel values."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tolerances import (
    DATASET_POSITION_ABS,
    DATASET_POSITION_REL,
    EDGE_CONTINUITY_REL,
    PROPERTY_SCALE_ABS,
    PROPERTY_SCALE_REL,
    SUPERPOSITION_ABS,
    SUPERPOSITION_REL,
)

from vidcomp import DirectionalLight, PointLight, relight
from vidcomp.synthetic import AnalyticScene, angles_to_dirs, make_dataset, quarter_sphere_directions

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
METHODS = ("nearest", "barycentric", "depth")


@pytest.fixture(scope="module")
def small():
    return make_dataset(AnalyticScene(width=48, height=36, f=66.0, brdf="phong"), quarter_sphere_directions(15.0))


az = st.floats(-120, 120)
el = st.floats(-30, 100)
dist = st.floats(1e-4, 1e6)
inten = st.floats(0.0, 1e6)


def _point(ds, a, e, r, i):
    return PointLight(ds.center + r * angles_to_dirs(a, e), i)


@SETTINGS
@given(a=az, e=el, r=dist, i=inten, method=st.sampled_from(METHODS))
def test_finite_nonnegative_and_linear(small, a, e, r, i, method):
    light = _point(small, a, e, r, 1.0)
    one = relight(small, [light], method=method)
    assert np.all(np.isfinite(one)) and np.all(one >= 0)
    scaled = relight(small, [PointLight(light.position, i)], method=method)
    assert np.allclose(scaled, i * one, rtol=PROPERTY_SCALE_REL, atol=PROPERTY_SCALE_ABS)


@SETTINGS
@given(a1=az, e1=el, a2=az, e2=el, method=st.sampled_from(METHODS))
def test_superposition(small, a1, e1, a2, e2, method):
    A = _point(small, a1, e1, 0.5, 1.0)
    B = DirectionalLight(angles_to_dirs(a2, e2), 0.7)
    both = relight(small, [A, B], method=method)
    assert np.allclose(both, relight(small, [A], method=method) + relight(small, [B], method=method),
                       rtol=SUPERPOSITION_REL, atol=SUPERPOSITION_ABS)


@SETTINGS
@given(k=st.integers(0, 200), method=st.sampled_from(METHODS))
def test_dataset_position_reproduces_its_image(small, k, method):
    k = k % len(small.positions)
    img = relight(small, [PointLight(small.positions[k], 1.0)], method=method)
    assert np.allclose(img, small.images[k], rtol=DATASET_POSITION_REL, atol=DATASET_POSITION_ABS)


@SETTINGS
@given(t=st.integers(0, 10_000), s=st.floats(0.01, 0.99), method=st.sampled_from(("barycentric", "depth")))
def test_continuous_across_triangle_edges(small, t, s, method):
    """A light crossing an edge between two triangles changes the image by no more than its step."""
    tri = small.triangulation
    inner = np.nonzero(tri.nbr >= 0)
    j = t % len(inner[0])
    ti, slot = inner[0][j], inner[1][j]
    a, b = tri.tris[ti, (slot + 1) % 3], tri.tris[ti, (slot + 2) % 3]
    on_edge = s * tri.rel[a] + (1 - s) * tri.rel[b]
    normal = np.cross(tri.rel[a], tri.rel[b])
    normal /= np.linalg.norm(normal)
    eps = 1e-6 * tri.radius
    imgs = [relight(small, [PointLight(tri.center + on_edge + k * eps * normal, 1.0)], method=method)
            for k in (-1, 1)]
    scale = max(float(small.images[[a, b]].max()), 1e-6)
    assert np.abs(imgs[0] - imgs[1]).max() < EDGE_CONTINUITY_REL * scale


@SETTINGS
@given(v=st.floats(0.0, 1e6), method=st.sampled_from(METHODS))
def test_extreme_pixel_values(v, method):
    ds = make_dataset(AnalyticScene(width=24, height=18, f=33.0), quarter_sphere_directions(20.0))
    ds.images[:] = np.float32(v)
    img = relight(ds, [_point(ds, 10, 30, 0.4, 1.0)], method=method)
    assert np.all(np.isfinite(img)) and np.all(img >= 0)
