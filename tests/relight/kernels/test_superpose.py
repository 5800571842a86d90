"""The superposition kernels: float16 decode."""

import numpy as np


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
