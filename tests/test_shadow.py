"""The shadow ratio and the noise estimate: pure functions, analytic expectations."""

import numpy as np
from tolerances import NOISE_ESTIMATE_ABS, SHADOW_NOISE_MEDIAN, SHADOW_NOISE_P99, SHADOW_RATIO_REL

from vidcomp.shadow import NOISE_SIGMAS, P_MAX, estimate_noise, shadow_ratio


def test_ratio_is_one_where_the_object_changes_nothing():
    rng = np.random.default_rng(0)
    b = rng.random((20, 30, 3)).astype(np.float32)
    assert np.array_equal(shadow_ratio(b, b, 0.01), np.ones_like(b))


def test_ratio_above_noise_and_black_and_clamp():
    b = np.full((4, 4, 3), 0.5, np.float32)
    a = b * 0.3
    p = shadow_ratio(a, b, 1e-4)
    assert np.allclose(p, 0.3, rtol=SHADOW_RATIO_REL)                          # far above the noise: the plain ratio
    z = np.zeros((4, 4, 3), np.float32)
    assert np.array_equal(shadow_ratio(z, z, 1e-3), np.ones_like(z))   # both black: 1
    p = shadow_ratio(np.full_like(b, 100.0), np.full_like(b, 1e-6), 1e-3)
    assert np.all(p <= P_MAX) and np.all(np.isfinite(p))
    p = shadow_ratio(np.full_like(b, 1e6), np.full_like(b, 1.0), 1e-3)   # saturated / HDR
    assert np.all(p == P_MAX)


def test_ratio_is_stable_in_noise():
    rng = np.random.default_rng(1)
    sigma = 0.01
    bg = np.abs(rng.normal(0, sigma, (200, 200, 3))).astype(np.float32)   # dark, noise-dominated
    obj = np.abs(rng.normal(0, sigma, (200, 200, 3))).astype(np.float32)
    p = shadow_ratio(obj, bg, sigma)
    # a plain ratio of two noise images has a heavy (Cauchy-like) tail; the regularised one stays near 1
    assert np.all(np.isfinite(p)) and abs(float(np.median(p)) - 1) < SHADOW_NOISE_MEDIAN and np.percentile(p, 99) < SHADOW_NOISE_P99


def test_noise_estimate():
    rng = np.random.default_rng(2)
    smooth = np.linspace(0, 1, 100)[None, :, None, None] * np.ones((3, 100, 100, 3))
    noisy = smooth + rng.normal(0, 0.02, smooth.shape)
    assert abs(estimate_noise(noisy) - 0.02) < NOISE_ESTIMATE_ABS
    assert NOISE_SIGMAS == 3.0
