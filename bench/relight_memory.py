"""Resident memory when relighting a dataset far larger than the working set.

The paper's own capture: 2,025 lights (every 2 degrees over a quarter sphere,
45 x 45, here with a block of 25 missing, as in the paper's data) at 720x480
RGB.  The store is written once as a light-major float16 memmap (4.2 GB, the
layout ``vidcomp pack`` writes); each method then relights it in a fresh
process, and the peak resident set size of that process is reported next to
the store's size and next to the same process's RSS before relighting
(interpreter + numba + the depth map).  Target: under 1 GB.

    python bench/relight_memory.py [--dir /tmp/vidcomp-mem]
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

W, H = 720, 480


def grid():
    from vidcomp.synthetic import angles_to_dirs
    a = np.arange(-44.0, 45.0, 2.0)
    e = np.arange(1.0, 90.0, 2.0)
    aa, ee = (x.ravel() for x in np.meshgrid(a, e))
    keep = ~((aa > -12) & (aa < -2) & (ee > 40) & (ee < 50))  # the missing block
    full = np.array([aa, ee]).T
    return angles_to_dirs(aa, ee), keep, len(full)


def scene():
    from vidcomp.synthetic import AnalyticScene
    return AnalyticScene(width=W, height=H, f=220.0 * W / 160, brdf="lambert")


def write_store(d: Path):
    from vidcomp.dataset.format import backproject
    sc = scene()
    dirs, keep, total = grid()
    dirs = dirs[keep]
    pos = sc.center + sc.light_radius * dirs
    depth, n, on = sc.geometry()
    pts = backproject(np.nan_to_num(depth), sc.K).astype(np.float32)
    store = np.lib.format.open_memmap(d / "images.npy", "w+", np.uint16, (len(pos), H, W, 3))
    alb = np.where(on, 0.7, 0.5).astype(np.float32)[..., None] * np.array([1.0, 0.9, 0.8], np.float32)
    for i, p in enumerate(pos):
        to_l = (p - pts).astype(np.float32)
        d2 = np.sum(to_l * to_l, -1)
        cos = np.maximum(np.sum(n.astype(np.float32) * to_l, -1) / np.sqrt(d2), 0)
        img = alb * (cos * sc.light_radius ** 2 / d2)[..., None]
        store[i] = img.astype(np.float16).view(np.uint16)
    store.flush()
    np.save(d / "positions.npy", pos)
    np.save(d / "depth.npy", depth)
    np.save(d / "mask.npy", on)
    return len(pos), total


def child(d: Path, method: str):
    import vidcomp as vc
    from vidcomp.dataset import Dataset
    from vidcomp.synthetic import angles_to_dirs
    sc = scene()
    images = np.load(d / "images.npy", mmap_mode="r")
    ds = Dataset(d, W, H, sc.K, sc.center, sc.light_radius, False, np.load(d / "positions.npy"), images,
                 np.load(d / "depth.npy"), np.load(d / "mask.npy"))
    _ = ds.triangulation, ds.points
    vc.relight(ds, [vc.PointLight(ds.positions[0], 1.0)], method="nearest")  # compile
    before = _rss()
    lights = [vc.PointLight(sc.center + 0.2 * angles_to_dirs(10.3, 47.1), 1.0),
              vc.PointLight(sc.center + 0.6 * angles_to_dirs(-20.1, 30.5), [1.0, 0.5, 0.2]),
              vc.DirectionalLight(angles_to_dirs(30.0, 60.0), 0.5)]
    t = time.perf_counter()
    img = vc.relight(ds, lights, method=method)
    dt = time.perf_counter() - t
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss over fork + exec from the parent
    peak = _rss("VmHWM")
    print(json.dumps({"method": method, "rss_before_mb": before, "peak_mb": peak, "seconds": dt,
                      "finite": bool(np.isfinite(img).all())}))


def _rss(key="VmRSS"):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key):
                return int(line.split()[1]) / 1024
    return float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", default="/tmp/vidcomp-mem")
    ap.add_argument("--child", nargs=2)
    args = ap.parse_args()
    if args.child:
        return child(Path(args.child[0]), args.child[1])
    d = Path(args.dir)
    d.mkdir(parents=True, exist_ok=True)
    if not (d / "images.npy").is_file():
        t = time.perf_counter()
        n, total = write_store(d)
        print(f"wrote {n} of {total} lights in {time.perf_counter() - t:.0f} s")
    size = os.path.getsize(d / "images.npy") / 2 ** 20
    print(f"# relight memory: store {size:.0f} MB ({W}x{H} RGB float16, light-major memmap)")
    print("| method | peak RSS MB | RSS before relight MB | peak / store | s |")
    print("|---|---|---|---|---|")
    for method in ("nearest", "barycentric", "depth", "auto"):
        r = subprocess.run([sys.executable, __file__, "--child", str(d), method], capture_output=True, text=True)
        if r.returncode:
            print(r.stderr)
            continue
        rec = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"| {method} | {rec['peak_mb']:.0f} | {rec['rss_before_mb']:.0f} | {rec['peak_mb'] / size:.3f} | "
              f"{rec['seconds']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
