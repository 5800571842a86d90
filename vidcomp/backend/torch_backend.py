"""The torch backend: datasets resident on the device, superposition, shadow ratio and compositing there.

Same pictures as the numpy path (``tests/backend``): superposition is the
same weighted sum of the same float16 images, the ratio the same formula,
and the 8-bit encode the same exact threshold count (``torch.searchsorted``
on the encoded-midpoint thresholds).  The per-pixel depth geometry (a
data-dependent walk) stays in the numba kernel; its weights are computed on
the CPU and the gathers run on the device: this is said, not hidden
(:attr:`TorchRelighter.notes`).

Torch code follows its input's device; tensors are created on ``device`` once.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TorchRelighter", "torch_composite"]


def _torch():
    import torch
    return torch


class TorchRelighter:
    """A dataset's images on a torch device.

    Parameters
    ----------
    dataset : Dataset
    device : str, 'cpu' or 'cuda' (torch device names)
    """

    def __init__(self, dataset, device="cpu"):
        torch = _torch()
        self.device = torch.device(device)
        imgs = np.ascontiguousarray(dataset.images)
        if imgs.dtype == np.uint16:
            t = torch.from_numpy(imgs.view(np.float16))
        else:
            t = torch.from_numpy(imgs.astype(np.float32))
            if float(np.abs(imgs).max()) <= 65504.0:
                t = t.half()
        self.stack = t.to(self.device)
        self.dataset = dataset
        self.notes = []

    def superpose(self, idx, coef):
        """``sum_j coef[j] * images[idx[j]]`` on the device: (H, W, Cout) float32 tensor."""
        torch = _torch()
        idx_t = torch.as_tensor(np.asarray(idx, np.int64), device=self.device)
        c = torch.as_tensor(np.asarray(coef, np.float32), device=self.device)  # (K, Cout)
        imgs = self.stack.index_select(0, idx_t).float()                     # (K, H, W, Cin)
        if imgs.shape[3] == c.shape[1]:
            return torch.einsum("kc,khwc->hwc", c, imgs)
        return torch.einsum("kc,khw->hwc", c, imgs[..., 0])

    def relight(self, lights, *, method="barycentric"):
        """Relight on the device: (H, W, C) float32 tensor (same weights as :func:`vidcomp.relight`)."""
        from ..relight.methods import _fixed, _light_arrays, _output_channels, expand_lights
        ds = self.dataset
        pts = expand_lights(ds, lights)
        cout = _output_channels(ds, pts)
        torch = _torch()
        if not pts:
            return torch.zeros((ds.height, ds.width, cout), device=self.device)
        la = _light_arrays(ds, pts, cout)
        if method in ("nearest", "barycentric"):
            idx, coef = _fixed(ds, la, method)
            return self.superpose(idx, coef)
        if method != "depth":
            raise ValueError(f"torch backend: method {method!r} (auto is resolved by the caller)")
        from ..relight.kernels import depth_weights
        idx, w = depth_weights(ds, la)            # (L, H, W, 3) int32 / float32 on the CPU
        if "depth geometry on the CPU" not in self.notes:
            self.notes.append("depth geometry on the CPU")
        idx_t = torch.as_tensor(idx.astype(np.int64), device=self.device)
        w_t = torch.as_tensor(w, device=self.device)
        inten = torch.as_tensor(la["inten"], device=self.device)  # (L, Cout)
        h, wd = ds.height, ds.width
        out = torch.zeros((h, wd, cout), device=self.device)
        flat = self.stack.reshape(len(self.stack), h * wd, -1)
        pix = torch.arange(h * wd, device=self.device)
        for li in range(idx_t.shape[0]):
            acc = 0.0
            for k in range(3):
                vals = flat[idx_t[li, ..., k].reshape(-1), pix].float().reshape(h, wd, -1)
                acc = acc + w_t[li, ..., k:k + 1] * vals
            out += acc * inten[li] if acc.shape[2] == cout else acc[..., :1] * inten[li]
        return out


def torch_composite(frame_u8, obj, bg, noise, alpha, region, *, transfer="srgb"):
    """Shadow ratio and composite on the device; the same result as :func:`vidcomp.composite.composite_fused`.

    frame_u8 : (H, W, 3) uint8 tensor;  obj, bg : (H, W, 3) float32 tensors;  alpha : (H, W) float32;
    region : (H, W) bool.  Returns a (H, W, 3) uint8 tensor on the same device.
    """
    torch = _torch()
    from ..composite import _TABLES
    from ..shadow import NOISE_SIGMAS, P_MAX
    dev = obj.device
    dec, thr = (torch.as_tensor(t, device=dev) for t in _TABLES[transfer])
    k2 = float((NOISE_SIGMAS * max(float(noise), 1e-12)) ** 2)
    p = ((obj * bg + k2) / (bg * bg + k2)).clamp_(0.0, P_MAX)
    a = alpha[..., None]
    f = dec[frame_u8.long()]
    v = a * obj + (1.0 - a) * f * p
    code = torch.searchsorted(thr, v.contiguous(), right=False).clamp_(0, 255).to(torch.uint8)
    return torch.where(region[..., None], code, frame_u8)
