"""Speed against accuracy: every method x representation x lighting kind, with the Pareto front.

Representations: the float16 store (``vidcomp pack``), the 8-bit store
(``vidcomp pack --bits 8``) and PCA with k components (``--compress pca:K``).

Scenes: the physically based sample at 12-degree light sampling (committed,
samples/statue) and, when given, denser ones made by the generator
(``python samples/generate.py --step 6 -o /tmp/statue6 --video-frames 0``).
For each configuration: error against Mitsuba's truth inside the mask (mean
absolute 8-bit sRGB levels, 95th percentile, PSNR on linear values) and time
per image (median), next to a roofline measured in the same run: the bytes the
method must touch (images read + output written) over a numpy copy's bandwidth.

Writes bench/tradeoff.md (table) and bench/tradeoff.png (error against ms per
image, Pareto front marked).

    python bench/tradeoff.py [--scene DIR ...]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from _common import machine, timeit

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import vidcomp as vc  # noqa: E402
from vidcomp.colour import eotf_inverse_sRGB  # noqa: E402
from vidcomp.dataset.compress import pca_fit  # noqa: E402
from vidcomp.dataset.stack import Stack8  # noqa: E402

KINDS = {"between": ["between_0", "between_1", "between_2"], "near R/3": ["near_0", "near_1", "near_2"],
         "several": ["several"], "area": ["area"], "directional": ["directional"], "environment": ["environment"]}


def metrics(img, truth, mask):
    a = np.clip(eotf_inverse_sRGB(img), 0, 1) * 255
    b = np.clip(eotf_inverse_sRGB(truth), 0, 1) * 255
    d = np.abs(a - b).mean(axis=2)[mask]
    mse = float(np.mean((img[mask] - truth[mask]) ** 2))
    peak = float(truth[mask].max())
    return float(d.mean()), float(np.percentile(d, 95)), 10 * np.log10(peak ** 2 / max(mse, 1e-30))


def copy_bandwidth():
    src = np.ones(64 * 2 ** 20 // 4, np.float32)
    dst = np.empty_like(src)
    t, _ = timeit(lambda: np.copyto(dst, src))
    return 2 * src.nbytes / t  # bytes read + written per second


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", nargs="*", default=[str(HERE.parent / "samples" / "statue")])
    args = ap.parse_args()
    bw = copy_bandwidth()
    rows = []
    for scene in map(Path, args.scene):
        ds = vc.load_dataset(scene / "dataset")
        step = round(np.degrees(ds.triangulation.spacing))
        f16 = np.ascontiguousarray(ds.images) if ds.images.dtype == np.uint16 else \
            np.asarray(ds.images, np.float32).astype(np.float16).view(np.uint16)
        reps = [("float16", None, f16), ("8-bit", None, Stack8.encode(f16))]
        reps += [(f"PCA k={k}", k, f16) for k in (16, 32) if k < len(ds.positions)]
        for rep, k, stack in reps:
            ds.images = stack
            img_bytes = ds.width * ds.height * ds.channels * (1 if rep == "8-bit" else 2)
            ds.compressed = pca_fit(ds.images, k) if k else None
            for method in ("nearest", "barycentric", "depth", "auto"):
                if k and method == "depth":
                    continue
                for kind, names in KINDS.items():
                    errs, times, touched = [], [], []
                    for n in names:
                        lights = vc.load_lights(scene / "truth" / f"{n}.json")
                        truth = vc.read_image(scene / "truth" / f"{n}.exr")
                        img, info = vc.relight(ds, lights, method=method, return_info=True)
                        errs.append(metrics(img, truth, ds.mask))
                        t, _ = timeit(lambda: vc.relight(ds, lights, method=method), repeat=5)
                        times.append(t)
                        if k:
                            n_img = k + 1
                        elif kind == "environment":
                            n_img = len(ds.positions)  # its coefficients reach (nearly) every dataset light
                        else:
                            n_img = 3 * max(1, len(lights)) if info.method != "nearest" else len(lights)
                        touched.append(n_img * img_bytes + ds.width * ds.height * 3 * 4)
                    e = np.mean(errs, axis=0)
                    t = float(np.median(times))
                    roof = float(np.median(touched)) / bw
                    rows.append((f"{step} deg", rep, method, kind, e[0], e[1], e[2], 1e3 * t, t / roof))
                    print(rows[-1], flush=True)
        ds.compressed = None
    lines = [f"# Speed against accuracy ({machine()})", "",
             f"copy bandwidth (same run): {bw / 1e9:.1f} GB/s; errors inside the mask against Mitsuba's truth", "",
             "| sampling | representation | method | lighting | mean levels | p95 levels | PSNR dB | ms/image | x roofline |",
             "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]:.2f} | {r[5]:.1f} | {r[6]:.1f} | {r[7]:.2f} | {r[8]:.1f} |"
              for r in rows]
    (HERE / "tradeoff.md").write_text("\n".join(lines) + "\n")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no plot")
        return
    fig, ax = plt.subplots(figsize=(8, 5))
    marks = {"nearest": "o", "barycentric": "s", "depth": "^", "auto": "*"}
    kinds = list(KINDS)
    for r in rows:
        ax.scatter(r[7], r[4], marker=marks[r[2]], c=[plt.cm.tab10(kinds.index(r[3]))],
                   s=60 if r[0].startswith(rows[0][0]) else 25, alpha=0.8)
    for kind in kinds:  # Pareto front per lighting kind
        pts = sorted((r[7], r[4]) for r in rows if r[3] == kind)
        front, best = [], np.inf
        for t, e in pts:
            if e < best:
                front.append((t, e))
                best = e
        ax.plot(*zip(*front), "-", c=plt.cm.tab10(kinds.index(kind)), lw=1, label=f"front: {kind}")
    for m, mk in marks.items():
        ax.scatter([], [], marker=mk, c="gray", label=m)
    ax.set_xscale("log")
    ax.set_xlabel("ms per image (median)")
    ax.set_ylabel("mean error, 8-bit sRGB levels (mask)")
    ax.set_title("vidcomp: speed against accuracy (large marks: 12 deg sampling)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(HERE / "tradeoff.png", dpi=110)


if __name__ == "__main__":
    main()
