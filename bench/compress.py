"""Compressed datasets: size and error against the full dataset and against the renderer, per k.

The 8-bit store (``vidcomp pack --bits 8``) and PCA with k components.

On the shipped sample (101 lights, 128x96 RGB): relight under every truth
lighting of samples/statue/truth with 'barycentric' from the full images and
from a k-component PCA; mean absolute error inside the mask in 8-bit sRGB
levels against the full relight and against Mitsuba's truth; time per image.

    python bench/compress.py
"""

import sys
from pathlib import Path

import numpy as np
from _common import machine, timeit

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
from conftest import SAMPLE, gray_levels  # noqa: E402

import vidcomp as vc  # noqa: E402
from vidcomp.dataset.compress import pca_fit  # noqa: E402
from vidcomp.dataset.stack import Stack8  # noqa: E402


def main():
    ds = vc.load_dataset(SAMPLE / "dataset")
    names = sorted(p.stem for p in (SAMPLE / "truth").glob("*.json") if not p.stem.startswith("near"))
    cases = [(vc.load_lights(SAMPLE / "truth" / f"{n}.json"), vc.read_image(SAMPLE / "truth" / f"{n}.exr")) for n in names]
    full = [vc.relight(ds, l, method="barycentric") for l, _ in cases]
    full_bytes = ds.images.astype(np.float16).nbytes
    print(f"# Compressed datasets ({machine()})\n")
    print(f"sample: {len(ds.positions)} lights, {ds.width}x{ds.height}x{ds.channels}; lightings: {', '.join(names)}; "
          f"sizes relative to the float16 images ({full_bytes / 2**20:.1f} MB)\n")
    print("| representation | size | error vs full (levels) | error vs truth (levels) | ms/image |")
    print("|---|---|---|---|---|")
    t, _ = timeit(lambda: vc.relight(ds, cases[-1][0], method="barycentric"))
    e_truth = np.mean([gray_levels(f, tr, ds.mask) for f, (_, tr) in zip(full, cases)])
    print(f"| full float16 | 100% | 0 | {e_truth:.2f} | {1e3 * t:.2f} |")
    f16 = ds.images
    ds.images = Stack8.encode(f16)
    imgs = [vc.relight(ds, l, method="barycentric") for l, _ in cases]
    e_full = np.mean([gray_levels(a, b, ds.mask) for a, b in zip(imgs, full)])
    e_tr = np.mean([gray_levels(a, tr, ds.mask) for a, (_, tr) in zip(imgs, cases)])
    t, _ = timeit(lambda: vc.relight(ds, cases[-1][0], method="barycentric"))
    size = ds.images.codes.nbytes + ds.images.scale.nbytes
    print(f"| 8-bit sRGB, per-image scale | {100 * size / full_bytes:.1f}% | {e_full:.2f} | {e_tr:.2f} | "
          f"{1e3 * t:.2f} |", flush=True)
    ds.images = f16
    for k in (2, 4, 8, 16, 32, 64):
        ds.compressed = pca_fit(ds.images, k)
        size = (ds.compressed.mean.size + ds.compressed.basis.size) * 2 + ds.compressed.coeff.nbytes
        imgs = [vc.relight(ds, l, method="barycentric") for l, _ in cases]
        e_full = np.mean([gray_levels(a, b, ds.mask) for a, b in zip(imgs, full)])
        e_tr = np.mean([gray_levels(a, tr, ds.mask) for a, (_, tr) in zip(imgs, cases)])
        t, _ = timeit(lambda: vc.relight(ds, cases[-1][0], method="barycentric"))
        print(f"| PCA k={k} | {100 * size / full_bytes:.1f}% | {e_full:.2f} | {e_tr:.2f} | {1e3 * t:.2f} |", flush=True)
    ds.compressed = None


if __name__ == "__main__":
    main()
