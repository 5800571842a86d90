"""The 8-bit stack (Stack8): quantisation bounds, and every path reads it as its decoded values."""

import numpy as np
import pytest
from tolerances import (
    STACK8_DEPTH_ABS,
    STACK8_DEPTH_REL,
    STACK8_NEAREST_SLACK,
    STACK8_PCA_ABS,
    STACK8_PCA_REL,
    STACK8_SUPERPOSE_ABS,
    STACK8_SUPERPOSE_REL,
)

from vidcomp import PointLight
from vidcomp.colour import SRGB8
from vidcomp.dataset.compress import pca_fit
from vidcomp.dataset.stack import Stack8, encode8
from vidcomp.relight.kernels import depth_relight, superpose, superpose_sub


def test_encode_picks_the_nearest_code_in_linear_light():
    rng = np.random.default_rng(3)
    img = np.concatenate([rng.uniform(0, 7.5, 5000), [7.5, 0.0, -0.01]]).astype(np.float32).reshape(-1, 1, 1)
    codes, scale = encode8(img)
    assert scale == np.float32(7.5) and codes.max() == 255 and codes[-1, 0, 0] == 0
    dec = scale * SRGB8[codes]
    err = np.abs(dec - np.maximum(img, 0))
    # no other code is nearer: the error is at most half the gap to the neighbouring codes
    lo = scale * SRGB8[np.maximum(codes.astype(int) - 1, 0)]
    hi = scale * SRGB8[np.minimum(codes.astype(int) + 1, 255)]
    assert np.all(err <= np.maximum(dec - lo, hi - dec) / 2 + STACK8_NEAREST_SLACK * scale)


def test_8bit_srgb_source_round_trips_exactly():
    codes = np.arange(256, dtype=np.uint8).reshape(16, 16, 1)
    got, scale = encode8(SRGB8[codes])
    assert scale == 1.0 and np.array_equal(got, codes)


def test_indexing_decodes():
    rng = np.random.default_rng(0)
    s = Stack8.encode(rng.uniform(0, 3, (5, 4, 6, 3)).astype(np.float32))
    assert s.shape == (5, 4, 6, 3) and len(s) == 5
    full = np.asarray(s)
    assert full.dtype == np.float32
    for i in range(5):
        assert np.array_equal(s[i], s.scale[i] * SRGB8[s.codes[i]])
        assert np.array_equal(full[i], s[i])
    assert np.array_equal(s[1:4, 2], full[1:4, 2])
    # a packed float16 stack (its bits as uint16) is encoded by its values, not its bits
    assert np.array_equal(Stack8.encode(full.astype(np.float16).view(np.uint16)).codes,
                          Stack8.encode(full.astype(np.float16).astype(np.float32)).codes)


@pytest.mark.slow  # compiles the depth kernel for an 8-bit store
def test_kernels_read_the_decoded_values(phong10):
    """superpose, its sub-sampled form and the depth kernel give on a Stack8 what they give on its decoded floats."""
    s = Stack8.encode(phong10.images)
    dec = np.asarray(s)
    idx = np.array([0, 7, 19])
    coef = np.array([[0.5], [1.25], [2.0]], np.float32)
    assert np.allclose(superpose(s, idx, coef), superpose(dec, idx, coef), rtol=STACK8_SUPERPOSE_REL, atol=STACK8_SUPERPOSE_ABS)
    assert np.allclose(superpose_sub(s, idx, coef, 3), superpose_sub(dec, idx, coef, 3), rtol=STACK8_SUPERPOSE_REL,
                       atol=STACK8_SUPERPOSE_ABS)
    from vidcomp.relight.lightset import expand_lights, light_set
    lights = expand_lights(phong10.triangulation, [PointLight(phong10.center + phong10.radius * np.array([0.3, -0.5, -0.4]), 2.0)])
    la = light_set(phong10.triangulation, lights, 1)
    a, fa = depth_relight(s, phong10.points, phong10.triangulation.geometry, la)
    b, fb = depth_relight(dec, phong10.points, phong10.triangulation.geometry, la)
    assert np.array_equal(fa, fb) and np.allclose(a, b, rtol=STACK8_DEPTH_REL, atol=STACK8_DEPTH_ABS * b.max())


def test_pca_of_stack8_is_pca_of_its_values(phong10):
    s = Stack8.encode(phong10.images)
    a, b = pca_fit(s, 6), pca_fit(np.asarray(s), 6)
    for i in (0, 11, 40):
        assert np.allclose(a.image(i), b.image(i), rtol=STACK8_PCA_REL,
                           atol=STACK8_PCA_ABS * float(b.image(i).max()))
