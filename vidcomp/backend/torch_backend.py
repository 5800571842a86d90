"""The torch backend: datasets resident on the device, superposition, shadow ratio and compositing there.

Same pictures as the numpy path (``tests/backend``): superposition is the
same weighted sum of the same float16 images, the ratio the same formula,
and the 8-bit encode the same exact threshold count (``torch.searchsorted``
on the encoded-midpoint thresholds).  The depth method's geometry runs
on the device too: the ray test of a triangle is affine in the surface point
(:func:`vidcomp.relight.kernels.ray_planes`), so each pixel tests a fixed set
of candidates at once instead of walking: the triangles sharing a corner with
the cube-map seed of the ray's sphere point.  Pixels none of them holds (the
ray leaves the sampled region and is projected, the light is clamped, no
depth, or the hit lies beyond the candidates) are few; their weights come
from the CPU kernel, so the result is exact either way.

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
        self.lut = None  # 8-bit stores stay 8-bit on the device, decoded per image through their tables
        if hasattr(dataset.images, "lut"):
            imgs = np.ascontiguousarray(dataset.images.codes)
            self.lut = torch.as_tensor(dataset.images.lut, device=self.device)
            t = torch.from_numpy(imgs)
        elif (imgs := np.ascontiguousarray(dataset.images)).dtype == np.uint16:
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
        imgs = self._values(idx_t, self.stack.index_select(0, idx_t))        # (K, H, W, Cin)
        if imgs.shape[3] == c.shape[1]:
            return torch.einsum("kc,khwc->hwc", c, imgs)
        return torch.einsum("kc,khw->hwc", c, imgs[..., 0])

    def _values(self, images, stored):
        """Stored values (any shape, first axis matching ``images``, the image index of each) as float32."""
        if self.lut is None:
            return stored.float()
        return self.lut[images.reshape((-1,) + (1,) * (stored.dim() - 1)), stored.long()]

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
        idx_t, w_t = self.depth_geometry(la)
        inten = torch.as_tensor(la["inten"], device=self.device)  # (L, Cout)
        h, wd = ds.height, ds.width
        out = torch.zeros((h, wd, cout), device=self.device)
        flat = self.stack.reshape(len(self.stack), h * wd, -1)
        pix = torch.arange(h * wd, device=self.device)
        for li in range(idx_t.shape[0]):
            acc = 0.0
            for k in range(3):
                corner = idx_t[li, ..., k].reshape(-1)
                vals = self._values(corner, flat[corner, pix]).reshape(h, wd, -1)
                acc = acc + w_t[li, ..., k:k + 1] * vals
            out += acc * inten[li] if acc.shape[2] == cout else acc[..., :1] * inten[li]
        return out

    # elements of the (pixels, candidates, 4, 4) block of ray tests evaluated at once
    BLOCK_ELEMENTS = 2 ** 24

    def _geometry_arrays(self):
        """Surface points, validity, corners, positions, seeds and candidate rings, on the device (once)."""
        if not hasattr(self, "_geometry"):
            torch = _torch()
            ds, dev = self.dataset, self.device
            tri = ds.triangulation
            pts = ds.points.reshape(-1, 3).astype(np.float64)
            valid = np.isfinite(pts[:, 0]) & (pts[:, 2] > 0.0)
            self._geometry = tuple(torch.as_tensor(a, device=dev) for a in (
                np.where(valid[:, None], pts - tri.center, 0.0), valid, tri.tris.astype(np.int64), tri.rel,
                tri.seed.astype(np.int64), _corner_rings(tri.tris)))
        return self._geometry

    def depth_geometry(self, la):
        """Depth-method corners and weights on the device: idx (L, H, W, 3) int64, w (L, H, W, 3) float32.

        The same triangles and weights as :func:`vidcomp.relight.kernels.depth_weights` (float64, the same
        inside test); pixels that none of their candidates holds get theirs from that CPU kernel.
        """
        torch = _torch()
        from ..relight.kernels import depth_weights, ray_planes
        from ..relight.methods import MIN_DISTANCE_FRACTION
        ds = self.dataset
        tri = ds.triangulation
        dev, f64 = self.device, torch.float64
        m, valid, tris, rel, seed, rings = self._geometry_arrays()
        planes = torch.as_tensor(ray_planes(tri, la), device=dev)       # (L, T, 4, 4)
        npx, nk = m.shape[0], rings.shape[1]
        d2min = (MIN_DISTANCE_FRACTION * tri.radius) ** 2
        nl = len(la["kinds"])
        idx = torch.empty((nl, npx, 3), dtype=torch.int64, device=dev)
        wts = torch.empty((nl, npx, 3), dtype=torch.float32, device=dev)
        block = max(1, self.BLOCK_ELEMENTS // (16 * nk))
        self.cpu_pixels = 0  # pixel-lights the CPU kernel settled, last call
        for li in range(nl):
            point = la["kinds"][li] == 0
            lv = torch.as_tensor(la["vec"][li], dtype=f64, device=dev)
            nrm = la["nrm"][li]
            rests = []  # pixels the candidates do not settle
            for a in range(0, npx, block):
                mb = m[a:a + block]
                d = lv - mb if point else lv.expand_as(mb)
                dd = (d * d).sum(-1) if point else torch.ones_like(mb[:, 0])
                u = d / dd.sqrt()[:, None]
                b = (mb * u).sum(-1)
                disc = (b * b - ((mb * mb).sum(-1) - tri.radius ** 2)).clamp(min=0.0)
                q = mb + (disc.sqrt() - b)[:, None] * u                      # the ray's sphere point
                cand = rings[seed[_cube_cells(torch, q, tri.cube_n)]]           # (P, K)
                pl = planes[li][cand]                                           # (P, K, 4, 4)
                v = torch.einsum("pkrc,pc->pkr", pl[..., :3], mb) + pl[..., 3]  # (P, K, 4)
                w3, k = v[..., :3], v[..., 3]
                sw = w3.sum(-1)
                tol = -1e-12 * w3.abs().sum(-1)
                inside = (k > 0) & (sw > 0) & (sw * sw > 1e-18 * dd[:, None]) & (w3 >= tol[..., None]).all(-1)
                found = inside.any(-1) & valid[a:a + block] & (dd >= d2min)
                first = inside.to(torch.uint8).argmax(-1)
                t = cand.gather(1, first[:, None])[:, 0]
                w = w3.gather(1, first[:, None, None].expand(-1, 1, 3))[:, 0].clamp(min=0.0)
                denom = dd if point else torch.full_like(dd, float(la["rd"][li]) ** 2)
                sc = 1.0 / (w.sum(-1) * denom).clamp(min=1e-300)
                if np.any(nrm != 0.0):
                    sc = sc * 4.0 * (-(d @ torch.as_tensor(nrm, dtype=f64, device=dev))).clamp(min=0.0) / dd.sqrt()
                corners = tris[t]                                                          # (P, 3)
                dist2 = ((rel[corners] - mb[:, None, :]) ** 2).sum(-1)
                idx[li, a:a + block] = corners
                wts[li, a:a + block] = (w * sc[:, None] * dist2).float()
                rests.append(torch.nonzero(~found).flatten() + a)
            rest = torch.cat(rests)
            self.cpu_pixels += len(rest)
            if len(rest):  # one CPU kernel call per light: projection, clamping, no depth, hits beyond the candidates
                r = rest.cpu().numpy()
                sub = {key: val[li:li + 1] for key, val in la.items()}  # every entry is per light
                ci, cw = depth_weights(ds, sub, ds.points.reshape(1, -1, 3)[:, r])
                idx[li, rest] = torch.as_tensor(ci[0, 0].astype(np.int64), device=dev)
                wts[li, rest] = torch.as_tensor(cw[0, 0], device=dev)
        h, wd = ds.height, ds.width
        return idx.reshape(-1, h, wd, 3), wts.reshape(-1, h, wd, 3)


def _corner_rings(tris):
    """(T, K) int: for each triangle the triangles sharing a corner with it (itself first), padded with itself."""
    by_vertex = {}
    for t, tri in enumerate(tris.tolist()):
        for v in tri:
            by_vertex.setdefault(v, []).append(t)
    rings = []
    for t, tri in enumerate(tris.tolist()):
        ring = [t] + sorted({u for v in tri for u in by_vertex[v]} - {t})
        rings.append(ring)
    k = max(len(r) for r in rings)
    return np.array([r + [r[0]] * (k - len(r)) for r in rings], np.int64)


def _cube_cells(torch, q, n):
    """:func:`vidcomp.relight.triangulation._cell_index` for (P, 3) directions, on their device."""
    a = q.abs()
    axis = a.argmax(-1)                           # first maximum: x, then y, then z, as the CPU walk decides
    rows = torch.arange(len(q), device=q.device)
    mx = a[rows, axis].clamp(min=1e-300)
    face = 2 * axis + (q[rows, axis] < 0).long()
    ca = q[rows, (axis + 1) % 3] / mx
    cb = q[rows, (axis + 2) % 3] / mx
    i = ((ca + 1.0) * 0.5 * n).long().clamp(0, n - 1)
    j = ((cb + 1.0) * 0.5 * n).long().clamp(0, n - 1)
    return (face * n + i) * n + j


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
