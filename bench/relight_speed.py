"""Time per relit image, each method, 720x480 and 1920x1080, 1 and 3 point lights.

Every figure is also printed as ratios to baselines measured in the same run:
"x copy", the time numpy takes to copy the bytes the method must touch (the
images it reads plus the float32 output it writes), and "x roofline", those
bytes over the copy's bandwidth counted as STREAM counts it (bytes read plus
bytes written), which is half the copy's time: a method that touches each
byte once, at the copy's bandwidth, is at 1.0x roofline.  The copies and
the method are timed in turns, and each ratio is the median of the ratios
rep by rep (``_common.interleaved``): this machine's bandwidth moves by up to
1.5x within minutes, and baselines timed apart from the method would move the
ratios with it.  The depth method is
also compared with a straightforward numpy implementation (vectorised, fancy
indexing).  The last column counts, for the depth method, the surface
points it reads too (three float32 per pixel, once per image; the other
methods read none): the bytes it must touch.  "x roofline" leaves them out.

    python bench/relight_speed.py [--sizes 720x480,1920x1080] [--step 10]
"""

import argparse

import numpy as np
from _common import interleaved, machine, timeit

from vidcomp import PointLight, relight
from vidcomp.relight.lightset import expand_lights, light_set
from vidcomp.relight.methods import METHODS
from vidcomp.synthetic import AnalyticScene, angles_to_dirs, make_dataset, quarter_sphere_directions


def build(width, height, step):
    scene = AnalyticScene(width=width, height=height, f=220.0 * width / 160, brdf="phong")
    ds = make_dataset(scene, quarter_sphere_directions(step))
    ds.images = np.ascontiguousarray(np.repeat(ds.images, 3, axis=3).astype(np.float16).view(np.uint16))
    return ds


def bench_lights(ds, radius=0.6):
    """The benchmarks' lights: one near point light (0.2 m from the centre) and three at ``radius``.

    At the default 0.6 m, the dataset's light-sphere radius, every ray from a
    surface point through one of the three ends at the light itself: each
    keeps one triangle over the whole image (the depth method's easy case).
    """
    c = ds.center
    near1 = [PointLight(c + 0.2 * angles_to_dirs(12.3, 47.2), 1.0)]
    three = [PointLight(c + radius * d, 1.0) for d in angles_to_dirs(np.array([12.3, -33.1, 41.7]),
                                                                      np.array([31.2, 22.4, 55.5]))]
    return near1, three


def numpy_depth(ds, light):
    """Reference: the depth method in plain numpy (fancy indexing), one point light."""
    tri = ds.triangulation
    pts = ds.points.reshape(-1, 3).astype(np.float64)
    m = pts - tri.center
    lrel = light.position - tri.center
    d = lrel - m
    dist = np.linalg.norm(d, axis=1)
    u = d / dist[:, None]
    b = np.sum(m * u, 1)
    c = np.sum(m * m, 1) - tri.radius ** 2
    s = -b + np.sqrt(np.maximum(b * b - c, 0))
    q = m + s[:, None] * u
    idx, w, _ = tri.locate(q)              # (compiled) locate: the numpy version gets it for free
    d2 = np.sum((tri.rel[idx] - m[:, None, :]) ** 2, axis=2)
    w = w * d2 / dist[:, None] ** 2
    flat = ds.images.reshape(len(ds.images), -1, 3)
    pix = np.arange(flat.shape[1])
    vals = sum(w[:, k:k + 1] * flat[idx[:, k], pix].view(np.float16).astype(np.float32) for k in range(3))
    return vals.reshape(ds.height, ds.width, 3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="720x480,1920x1080")
    ap.add_argument("--step", type=float, default=10.0)
    args = ap.parse_args()
    print(f"# relight speed ({machine()})")
    print("| size | lights | method | ms/image (median +- half range) | images/s | copy ms | x copy | roofline ms "
          "| x roofline | x roofline, points counted |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for size in args.sizes.split(","):
        w, h = map(int, size.split("x"))
        ds = build(w, h, args.step)
        near1, lights3 = bench_lights(ds)
        off3 = bench_lights(ds, radius=0.4)[1]
        _ = ds.points, ds.triangulation
        pts_src = ds.points_planar
        pts_dst = np.empty_like(pts_src)
        rows = [(str(nl), method, near1 if (method == "depth" and nl == 1) else lights)
                for nl, lights in ((1, lights3[:1]), (3, lights3)) for method in ("nearest", "barycentric", "depth")]
        rows.append(("3 at 0.4 m", "depth", off3))  # off the light sphere: rays change triangle along rows
        for nl, method, ls in rows:
            la = light_set(ds.triangulation, expand_lights(ds.triangulation, ls), 3)
            n_img = len(METHODS[method].coefficients(ds, la)[0]) if method != "depth" else 3 * len(ls)
            src = np.ascontiguousarray(ds.images[:max(1, min(n_img, len(ds.images)))])
            dst = np.empty_like(src)
            out_src = np.empty((h, w, 3), np.float32)
            out_dst = np.empty_like(out_src)

            def copy():
                np.copyto(dst, src)
                np.copyto(out_dst, out_src)

            def copy_pts():  # the depth method also reads each pixel's surface point (float32 x 3, once per image)
                np.copyto(pts_dst, pts_src)

            def run():
                relight(ds, ls, method=method)
            if method == "depth":
                t_copy, t_pts, t = interleaved([copy, copy_pts, run])
            else:
                t_copy, t = interleaved([copy, run])
                t_pts = np.zeros_like(t)
            # a copy reads and writes every byte: the roofline is half its time; ratios are taken rep by rep
            x_copy, x_roof, x_pts = np.median(t / t_copy), np.median(t / (t_copy / 2)), \
                np.median(t / ((t_copy + t_pts) / 2))
            med, spread = np.median(t), (t.max() - t.min()) / 2
            print(f"| {w}x{h} | {nl} | {method} | {1e3 * med:.2f} +- {1e3 * spread:.2f} | {1 / med:.1f} | "
                  f"{1e3 * np.median(t_copy):.2f} | {x_copy:.2f} | {1e3 * np.median(t_copy) / 2:.2f} | {x_roof:.2f} | "
                  f"{x_pts:.2f} |", flush=True)
        t_np, _ = timeit(lambda: numpy_depth(ds, near1[0]), repeat=3)
        t_d, _ = timeit(lambda: relight(ds, near1, method="depth"))
        a = numpy_depth(ds, near1[0])
        b = relight(ds, near1, method="depth")
        print(f"\n{w}x{h} depth, 1 near light: numpy fancy-indexing {1e3 * t_np:.1f} ms, compiled "
              f"{1e3 * t_d:.2f} ms: {t_np / t_d:.1f}x faster (max abs difference {np.abs(a - b).max():.2e})\n",
              flush=True)


if __name__ == "__main__":
    main()
