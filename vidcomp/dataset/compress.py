"""Compressed illumination datasets: a PCA of the reflectance functions (paper, section 4's open question).

The dataset's N images, as an N x P matrix X (P = pixels x channels), are
approximated by their mean image plus k principal images:

    X_i  ~  mean + sum_j  coeff[i, j] * basis_j        (k << N)

Relighting is linear, so a superposition of dataset images with
coefficients ``c_i`` is, without decompressing anything,

    sum_i c_i X_i  ~  (sum_i c_i) mean + sum_j (sum_i c_i coeff[i, j]) basis_j

a superposition of k + 1 images instead of N.  The fit streams over pixel
chunks (the N x N Gram matrix, then the basis), so it needs memory for the
Gram matrix and one chunk, not for the dataset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .stack import decode_stack

__all__ = ["PCAImages", "pca_fit"]


@dataclass
class PCAImages:
    """mean (H, W, C) float32;  basis (k, H, W, C) float32 (orthonormal rows);  coeff (N, k) float32."""
    mean: np.ndarray
    basis: np.ndarray
    coeff: np.ndarray

    @property
    def k(self) -> int:
        return int(self.basis.shape[0])

    @property
    def shape(self):
        return (self.coeff.shape[0],) + self.mean.shape

    def image(self, i) -> np.ndarray:
        """Dataset image ``i`` reconstructed: (H, W, C) float32, linear."""
        return self.mean + np.tensordot(self.coeff[i], self.basis, axes=1)

    def superposition(self, idx, coef):
        """The (k + 1)-image superposition equal to ``sum_j coef[j] * X[idx[j]]``: (stack, coefficients)."""
        coef = np.asarray(coef, np.float64)
        c_mean = coef.sum(axis=0, keepdims=True)                        # (1, Cout)
        c_basis = self.coeff[np.asarray(idx)].T.astype(np.float64) @ coef  # (k, Cout)
        return self._stack, np.concatenate([c_mean, c_basis]).astype(np.float32)

    @property
    def _stack(self):
        if not hasattr(self, "_cached_stack"):
            object.__setattr__(self, "_cached_stack",
                               np.ascontiguousarray(np.concatenate([self.mean[None], self.basis]), np.float32))
        return self._cached_stack

    def nbytes(self) -> int:
        return int(self.mean.nbytes + self.basis.nbytes + self.coeff.nbytes)


def pca_fit(images, k: int, *, chunk_pixels: int = 1 << 16) -> PCAImages:
    """Fit a k-component PCA to a stack of images (any stack dtype; float16 bits decoded).

    Parameters
    ----------
    images : (N, H, W, C) array (float32, or float16 bits as uint16) or Stack8, possibly memory-mapped
    k : int, 1 <= k < N

    Returns
    -------
    PCAImages
    """
    n, h, w, c = images.shape
    if not 1 <= k < n:
        raise ValueError(f"k must be in 1..{n - 1}, got {k}")
    lut = getattr(images, "lut", None)
    flat = (images if lut is None else images.codes).reshape(n, h * w * c)
    rows = np.arange(n)[:, None]

    def columns(a):
        block = flat[:, a:a + chunk_pixels]
        return decode_stack(block) if lut is None else lut[rows, block]

    p = flat.shape[1]
    mean = np.zeros(p, np.float64)
    for a in range(0, p, chunk_pixels):
        mean[a:a + chunk_pixels] = columns(a).mean(axis=0)
    gram = np.zeros((n, n), np.float64)
    for a in range(0, p, chunk_pixels):
        x = columns(a).astype(np.float64) - mean[a:a + chunk_pixels]
        gram += x @ x.T
    lam, vec = np.linalg.eigh(gram)
    order = np.argsort(lam)[::-1][:k]
    lam, vec = np.maximum(lam[order], 1e-30), vec[:, order]
    basis = np.zeros((k, p), np.float32)
    for a in range(0, p, chunk_pixels):
        x = columns(a).astype(np.float64) - mean[a:a + chunk_pixels]
        basis[:, a:a + chunk_pixels] = (vec.T @ x) / np.sqrt(lam)[:, None]
    coeff = (vec * np.sqrt(lam)).astype(np.float32)
    return PCAImages(mean.reshape(h, w, c).astype(np.float32), basis.reshape(k, h, w, c), coeff)
