"""Image stacks as datasets hold them, and decoding them to linear float32.

A stack is (N, H, W, C): float32, float16 bits as uint16 (packed stores),
or a :class:`Stack8` (8-bit sRGB codes, each image scaled to its own peak).
"""

from __future__ import annotations

import numpy as np

from ..colour import SRGB8

__all__ = ["decode_stack", "Stack8", "encode8", "F16_MAX"]

F16_MAX = 65504.0  # float16's largest finite value


def decode_stack(a) -> np.ndarray:
    """Images of a stack as float32 (float16 bits stored as uint16 are decoded)."""
    a = np.asarray(a)
    return a.view(np.float16).astype(np.float32) if a.dtype == np.uint16 else a.astype(np.float32, copy=False)


_SRGB8_EDGES = (SRGB8[:-1] + SRGB8[1:]) / 2  # linear value where the nearest code changes


class Stack8:
    """An 8-bit image stack: ``codes[i]`` are sRGB codes of image ``i`` divided by ``scale[i]``.

    Indexing it (``stack[i]``, ``stack[a:b]``) gives linear float32 images, as a
    float stack would; the kernels read ``codes`` and decode through ``lut``
    ((N, 256) float32, row ``i`` = ``scale[i]`` x the sRGB decode table).

    codes : (N, H, W, C) uint8, possibly memory-mapped;  scale : (N,) float32
    """

    def __init__(self, codes, scale):
        self.codes = codes
        self.scale = np.asarray(scale, np.float32)
        self.lut = np.ascontiguousarray(self.scale[:, None] * SRGB8[None, :], dtype=np.float32)

    shape = property(lambda self: self.codes.shape)
    ndim = 4
    nbytes = property(lambda self: self.codes.nbytes)
    itemsize = 1

    @classmethod
    def encode(cls, images):
        """A Stack8 of a stack in memory (any stack type: float16 bits are decoded), image by image
        (see :func:`encode8`)."""
        enc = [encode8(decode_stack(images[i])) for i in range(len(images))]
        return cls(np.stack([c for c, _ in enc]), np.array([s for _, s in enc], np.float32))

    def __len__(self):
        return len(self.codes)

    def __getitem__(self, key):
        key = key if isinstance(key, tuple) else (key,)
        rows = np.arange(len(self.codes))[key[0]]
        codes = self.codes[key]
        if np.ndim(rows) == 0:
            return self.lut[rows][codes]
        out = np.empty(codes.shape, np.float32)
        for j, r in enumerate(rows):
            out[j] = self.lut[r][codes[j]]
        return out

    def __array__(self, dtype=None, copy=None):
        a = self[:]
        return a if dtype is None else a.astype(dtype)


def encode8(img):
    """(H, W, C) linear float -> (8-bit sRGB codes of ``img / scale``, scale); scale is the image's peak.

    Each value gets the code whose decoded value is nearest in linear light.
    Negative values (black-level noise) become code 0.
    """
    peak = float(np.max(img)) if img.size else 0.0
    scale = peak if peak > 0.0 else 1.0
    codes = np.searchsorted(_SRGB8_EDGES, np.asarray(img, np.float32) / np.float32(scale)).astype(np.uint8)
    return codes, np.float32(scale)
