"""Relighting real photographs: held-out lights of DiLiGenT's "ball", vidcomp against the fits RTI tools use.

The protocol (../shared/data/diligent/ball/README.md): import the capture with
``vidcomp import``, hold out every 4th light (indices 3, 7, ..., 95: 24 lights),
relight from the other 72 under each held-out light's direction, and compare with
its photograph divided by its intensity, inside the mask.  The per-pixel fits of
reflectance-transformation imaging are computed here, in the same run, from the
same 72 unit-light images (least squares per pixel, every sample, as RTI tools fit):

* PTM: 6 terms (Malzbender et al. 2001), biquadratic in the direction's (u, v);
* HSH: 4 and 9 terms (hemispherical harmonics, Gautron et al. 2004);
* TPS: a thin-plate spline over (u, v) with a linear term (scipy's RBFInterpolator).

Scores, over the 24 held-out lights:

* MAE: mean absolute difference in 8-bit sRGB levels at one fixed exposure (the one
  that maps the photographs' median inside the mask to 18 % grey), all channels;
* PSNR: linear values at that exposure, clipped to [0, 1] (the picture a viewer sees), peak 1;
* SSIM: scikit-image's, on those sRGB pictures, averaged inside the mask;
* > 10: share of mask pixels whose mean channel difference exceeds 10 levels.

Also the time per relit image at 1080p (the capture's images upsampled), as a ratio to
barycentric's in the same run.

Run: ``python bench/real.py`` (writes nothing; the figures are in bench/real.md).
Needs ../shared/data/diligent/ball; exits 0 with a message when it is absent.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.interpolate import RBFInterpolator
from skimage.metrics import structural_similarity

import vidcomp
from vidcomp.colour import eotf_inverse_sRGB
from vidcomp.dataset.importer import import_capture
from vidcomp.lights import DirectionalLight
from vidcomp.relight.rbf import rbf_model

BALL = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "diligent" / "ball"


def subset(ds, keep):
    """The dataset with only lights ``keep`` (in memory; its triangulation and models are its own)."""
    fields = {"positions": ds.positions[keep], "images": ds.images[keep],
              "image_paths": [ds.image_paths[i] for i in keep],
              "clipped": None if ds.clipped is None else ds.clipped[keep],
              "intensity": None if ds.intensity is None else ds.intensity[keep],
              "saturation": None if ds.saturation is None else ds.saturation[keep]}
    out = dataclasses.replace(ds, **fields)
    for key in ("triangulation", "_rbf_model"):
        out.__dict__.pop(key, None)
    return out


def hsh(d, n):
    """Hemispherical harmonics (Gautron et al. 2004) of directions ``d`` (scene frame: -z towards the camera)."""
    ct = np.clip(-d[:, 2], 0.0, 1.0)
    ph = np.arctan2(-d[:, 1], d[:, 0])
    a = np.sqrt(np.maximum(ct - ct * ct, 0.0))
    c, s, c2, s2 = np.cos(ph), np.sin(ph), np.cos(2 * ph), np.sin(2 * ph)
    b = [np.full_like(ct, 1 / np.sqrt(2 * np.pi)), np.sqrt(6 / np.pi) * c * a, np.sqrt(3 / (2 * np.pi)) * (2 * ct - 1),
         np.sqrt(6 / np.pi) * s * a, np.sqrt(30 / np.pi) * c2 * (ct - ct * ct),
         np.sqrt(30 / np.pi) * c * (2 * ct - 1) * a, np.sqrt(5 / (2 * np.pi)) * (6 * ct * ct - 6 * ct + 1),
         np.sqrt(30 / np.pi) * s * (2 * ct - 1) * a, np.sqrt(30 / np.pi) * s2 * (ct - ct * ct)]
    return np.stack(b[:n], 1)


def ptm(d):
    u, v = d[:, 0], -d[:, 1]
    return np.stack([u * u, v * v, u * v, u, v, np.ones_like(u)], 1)


def fit_predict(basis, train_dirs, test_dirs, values):
    """Per-pixel least squares of ``values`` (N, P) on ``basis``; predictions at ``test_dirs`` (M, P)."""
    coef = np.linalg.lstsq(basis(train_dirs), values, rcond=None)[0]
    return basis(test_dirs) @ coef


def srgb8(x, exposure):
    return 255.0 * eotf_inverse_sRGB(np.clip(x * exposure, 0.0, 1.0))


def scores(pred, truth, mask, exposure):
    """MAE, PSNR, SSIM, share > 10 levels over held-out lights; pred, truth (M, H, W, C) linear."""
    a, b = srgb8(pred, exposure), srgb8(truth, exposure)
    d = np.abs(a - b)[:, mask]
    pe, te = np.clip(pred * exposure, 0, 1)[:, mask], np.clip(truth * exposure, 0, 1)[:, mask]
    ys, xs = np.nonzero(mask)
    box = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
    ssim = []
    for i in range(len(pred)):
        _, smap = structural_similarity(a[i][box], b[i][box], data_range=255.0, channel_axis=2, full=True)
        ssim.append(smap.mean(axis=2)[mask[box]].mean())
    return (float(d.mean()), float(10 * np.log10(1.0 / np.mean((pe - te) ** 2))), float(np.mean(ssim)),
            float(100 * np.mean(d.mean(axis=-1) > 10)))


def relight_all(ds, dirs, method):
    return np.stack([vidcomp.relight(ds, [DirectionalLight(d, 1.0)], method=method) for d in dirs])


def timing(ds, dirs, methods, repeats=3):
    """Seconds per relit image, each method, interleaved (best of ``repeats`` rounds)."""
    best = {m: float("inf") for m in methods}
    for m in methods:  # warm-up: compilation, cross-validation
        vidcomp.relight(ds, [DirectionalLight(dirs[0], 1.0)], method=m)
    for _ in range(repeats):
        for m in methods:
            t0 = time.perf_counter()
            for d in dirs:
                vidcomp.relight(ds, [DirectionalLight(d, 1.0)], method=m)
            best[m] = min(best[m], (time.perf_counter() - t0) / len(dirs))
    return best


def main():
    logging.getLogger("vidcomp").setLevel(logging.ERROR)  # the held-out edge lights' notes, 24 times
    if not (BALL / "light_directions.txt").is_file():
        print(f"{BALL} is absent: nothing to measure")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        full = vidcomp.load_dataset(import_capture(BALL, Path(tmp) / "ball"))
        print(f"imported and loaded {len(full.positions)} lights in {time.perf_counter() - t0:.1f} s; "
              f"{int(full.clipped[:, full.mask].sum())} clipped samples (pixel-lights) inside the mask")
        test = np.arange(3, 96, 4)
        train = np.setdiff1d(np.arange(96), test)
        ds = subset(full, train)
        truth = np.stack([full.image(i) for i in test])
        mask = full.mask
        exposure = 0.18 / float(np.median(truth[:, mask]))
        dirs_tr, dirs_te = ds.positions, full.positions[test]
        rows = []
        for m in ("nearest", "barycentric", "rbf"):
            t0 = time.perf_counter()
            pred = relight_all(ds, dirs_te, m)
            rows.append((f"vidcomp {m}", scores(pred, truth, mask, exposure), time.perf_counter() - t0))
        model = rbf_model(ds)
        vals = np.stack([ds.image(i)[mask] for i in range(len(train))]).reshape(len(train), -1)
        clipped = ds.clipped[:, mask]

        def as_images(p):
            out = np.zeros((len(test),) + truth.shape[1:], np.float32)
            out[:, mask] = p.reshape(len(test), -1, truth.shape[3])
            return out

        for name, basis in (("PTM, 6 terms", ptm), ("HSH, 4 terms", lambda d: hsh(d, 4)),
                            ("HSH, 9 terms", lambda d: hsh(d, 9))):
            rows.append((name + " per pixel", scores(as_images(fit_predict(basis, dirs_tr, dirs_te, vals)), truth,
                                                     mask, exposure), None))
        # the best fit again with clipped samples left out per pixel (what rbf does), for a fair comparison
        vals3 = vals.reshape(len(train), -1, truth.shape[3])
        pred = np.empty((len(test),) + vals3.shape[1:])
        keys, inverse = np.unique(clipped.T, axis=0, return_inverse=True)
        for g, key in enumerate(keys):
            px = np.nonzero(inverse.ravel() == g)[0]
            keep = ~key if (~key).sum() >= 12 else np.ones_like(key)
            pred[:, px] = fit_predict(lambda d: hsh(d, 9), dirs_tr[keep], dirs_te,
                                      vals3[keep][:, px].reshape(int(keep.sum()), -1)).reshape(len(test), len(px), -1)
        rows.append(("HSH, 9 terms, clipped left out", scores(as_images(pred), truth, mask, exposure), None))
        tps = RBFInterpolator(dirs_tr[:, :2], vals, kernel="thin_plate_spline", degree=1, smoothing=0.01)
        rows.append(("TPS over (u, v), linear term", scores(as_images(tps(dirs_te[:, :2])), truth, mask, exposure),
                     None))
        print(f"\nrbf parameters chosen by leave-one-light-out on the 72 lights: k={model.params.k}, "
              f"eps={model.params.eps:g}, ridge={model.params.ridge:g} (CV error {model.params.cv_error:.2f} levels)")
        print(f"exposure {exposure:.3f} (the photographs' median inside the mask -> 0.18)\n")
        print("| method | MAE (levels) | PSNR dB | SSIM | > 10 levels |")
        print("| --- | --- | --- | --- | --- |")
        for name, (mae, psnr, ssim, bad), _ in rows:
            print(f"| {name} | {mae:.2f} | {psnr:.2f} | {ssim:.4f} | {bad:.1f} % |")

        # time per image at 1080p: the 72 images upsampled
        big = dataclasses.replace(ds, width=1920, height=1080, mask=None,
                                  images=np.stack([cv2.resize(ds.image(i), (1920, 1080), interpolation=cv2.INTER_LINEAR)
                                                   for i in range(len(train))]),
                                  clipped=np.stack([cv2.resize(ds.clipped[i].astype(np.uint8), (1920, 1080),
                                                               interpolation=cv2.INTER_NEAREST) > 0
                                                    for i in range(len(train))]))
        for key in ("triangulation", "_rbf_model"):
            big.__dict__.pop(key, None)
        t = timing(big, dirs_te[:8], ("barycentric", "rbf", "nearest"))
        print(f"\n1080p, seconds per image: barycentric {t['barycentric']:.4f}; as ratios to it: "
              f"nearest {t['nearest'] / t['barycentric']:.2f}, rbf {t['rbf'] / t['barycentric']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
