"""Superposition: a weighted sum of dataset images (the fixed-distance methods, environment maps, PCA)."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._compile import jit
from ._store import get, row_values, store

__all__ = ["superpose", "superpose_sub"]


@jit(parallel=True)
def _superpose(stack, table, idx, ctile, out):
    """``out = sum_j ctile[j] * stack[idx[j]]`` row by row.

    stack : (N, H, W, C) stored values, decoded through ``table`` (:mod:`._store`)
    idx : (K,) int64, the images used;  ctile : (K, W * C) float32, each image's coefficients tiled
    along a row, so that the inner loop is a plain FMA;  out : (H, W, C) float32, written
    """
    h, w, c = out.shape
    k = idx.shape[0]
    n = w * c
    for y in nb.prange(h):
        buf = np.empty(n, np.float32)
        acc = np.zeros(n, np.float32)
        for j in range(k):
            vals = row_values(stack[idx[j], y].reshape(n), buf, table, idx[j])
            cj = ctile[j]
            for i in range(n):
                acc[i] += cj[i] * vals[i]
        out[y] = acc.reshape(w, c)


@jit(parallel=True)
def _superpose_sub(stack, idx, coef, step, table, out):
    """:func:`_superpose` on every ``step``-th pixel: ``out`` (ceil(H/step), ceil(W/step), Cout), ``coef`` (K, Cout)."""
    ho, wo, cout = out.shape
    cin = stack.shape[3]
    for yo in nb.prange(ho):
        for xo in range(wo):
            for c in range(cout):
                ci = c if cin > 1 else 0
                acc = np.float32(0.0)
                for j in range(idx.shape[0]):
                    acc += coef[j, c] * get(stack, table, idx[j], yo * step, xo * step, ci)
                out[yo, xo, c] = acc


def superpose_sub(stack, idx, coef, step):
    """:func:`superpose` on every ``step``-th pixel in each direction (auto's sub-sampled evaluation).

    Returns (ceil(H/step), ceil(W/step), Cout) float32; reads only those pixels.
    """
    n, h, w, _ = stack.shape
    coef = np.ascontiguousarray(coef, dtype=np.float32)
    out = np.empty((-(-h // step), -(-w // step), coef.shape[1]), np.float32)
    arr, table, _ = store(stack, flat=False)
    _superpose_sub(arr, np.ascontiguousarray(idx, dtype=np.int64), coef, step, table, out)
    return out


def superpose(stack, idx, coef, out=None):
    """``out = sum_j coef[j] * stack[idx[j]]``.

    Parameters
    ----------
    stack : (N, H, W, Cin) float32 or uint16 (float16 bits), or a Stack8
    idx : (K,) int, images used;  coef : (K, Cout) float32, their weights
    out : (H, W, Cout) float32, optional, written in place

    Returns
    -------
    out : (H, W, Cout) float32, linear
    """
    idx = np.ascontiguousarray(idx, dtype=np.int64)
    coef = np.ascontiguousarray(coef, dtype=np.float32)
    n, h, w, _ = stack.shape
    if out is None:
        out = np.empty((h, w, coef.shape[1]), np.float32)
    if len(idx) == 0:
        out[...] = 0.0
        return out
    cin, cout = stack.shape[3], coef.shape[1]
    if cin != cout:  # a grey dataset under coloured light: one pass per output channel
        for c in range(cout):
            out[..., c:c + 1] = superpose(stack, idx, coef[:, c:c + 1])
        return out
    ctile = np.ascontiguousarray(np.tile(coef, (1, w)))
    arr, table, _ = store(stack, flat=False)
    _superpose(arr, table, idx, ctile, out)
    return out


# the compiled functions of this module (their cache tells a first run: vidcomp._jit.cache_is_cold)
COMPILED = (_superpose, _superpose_sub)
