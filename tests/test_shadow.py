"""The shadow ratio and compositing: pure functions, analytic expectations."""

import numpy as np
import pytest

from vidcomp.composite import composite_frame, decode_u8, encode_u8, feather
from vidcomp.shadow import NOISE_SIGMAS, P_MAX, estimate_noise, shadow_ratio


def test_ratio_is_one_where_the_object_changes_nothing():
    rng = np.random.default_rng(0)
    b = rng.random((20, 30, 3)).astype(np.float32)
    assert np.array_equal(shadow_ratio(b, b, 0.01), np.ones_like(b))


def test_ratio_above_noise_and_black_and_clamp():
    b = np.full((4, 4, 3), 0.5, np.float32)
    a = b * 0.3
    p = shadow_ratio(a, b, 1e-4)
    assert np.allclose(p, 0.3, rtol=1e-6)                          # far above the noise: the plain ratio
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
    assert np.all(np.isfinite(p)) and abs(float(np.median(p)) - 1) < 0.05 and np.percentile(p, 99) < 1.3


def test_noise_estimate():
    rng = np.random.default_rng(2)
    smooth = np.linspace(0, 1, 100)[None, :, None, None] * np.ones((3, 100, 100, 3))
    noisy = smooth + rng.normal(0, 0.02, smooth.shape)
    assert abs(estimate_noise(noisy) - 0.02) < 0.002
    assert NOISE_SIGMAS == 3.0


def test_srgb_8bit_round_trip_is_exact():
    v = np.arange(256, dtype=np.uint8).reshape(1, 256, 1).repeat(3, axis=2)
    assert np.array_equal(encode_u8(decode_u8(v, "srgb"), "srgb"), v)
    assert np.array_equal(encode_u8(decode_u8(v, "linear"), "linear"), v)


def test_composite_leaves_other_pixels_bit_exact():
    rng = np.random.default_rng(3)
    frame = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    mask = np.zeros((40, 50), bool)
    mask[10:20, 10:20] = True
    alpha = feather(mask)
    active = np.zeros_like(mask)
    active[25:35, 5:45] = True
    region = (alpha > 0) | active
    obj = np.full((40, 50, 3), 0.25, np.float32)
    P = np.full((40, 50, 3), 0.5, np.float32)
    out = composite_frame(frame, obj, P, alpha, region)
    assert np.array_equal(out[~region], frame[~region])
    core = mask.copy()
    core[10, :] = core[19, :] = core[:, 10] = core[:, 19] = False
    assert np.all(out[core] == encode_u8(np.float32(0.25), "srgb"))
    want = encode_u8(decode_u8(frame[active & ~(alpha > 0)], "srgb") * 0.5, "srgb")
    assert np.array_equal(out[active & ~(alpha > 0)], want)
    # P = 1 and no object: the region is unchanged too (8-bit sRGB round trip is exact)
    out = composite_frame(frame, obj, np.ones_like(P), np.zeros_like(alpha), region)
    assert np.array_equal(out, frame)


def test_feather_ramp():
    mask = np.zeros((30, 30), bool)
    mask[10:20, 10:20] = True
    a = feather(mask)
    assert a[15, 15] == 1 and a[0, 0] == 0 and 0 < a[10, 15] < 1 and 0 < a[9, 15] < a[10, 15]


@pytest.mark.parametrize("transfer", ["srgb", "linear"])
def test_fused_kernel_matches_the_reference(transfer):
    from vidcomp.composite import composite_fused
    rng = np.random.default_rng(4)
    frame = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    obj = rng.random((30, 40, 3)).astype(np.float32) * 1.5
    bg = rng.random((30, 40, 3)).astype(np.float32)
    bg[:5] = 0.0
    obj[:3] = 0.0
    mask = np.zeros((30, 40), bool)
    mask[10:20, 10:25] = True
    alpha = feather(mask)
    region = np.ones((30, 40), bool)
    region[25:] = False
    ref = composite_frame(frame, obj, shadow_ratio(obj, bg, 0.01), alpha, region, transfer=transfer)
    got = composite_fused(frame, obj, bg, 0.01, alpha, region, transfer=transfer)
    assert np.abs(got.astype(int) - ref.astype(int)).max() <= 1          # float order: at most one level
    assert np.mean(got != ref) < 0.01
    assert np.array_equal(got[~region], frame[~region])
    same = composite_fused(frame, bg, bg, 0.01, np.zeros_like(alpha), region, transfer=transfer)
    assert np.array_equal(same, frame)                                    # P = 1, no object: unchanged
