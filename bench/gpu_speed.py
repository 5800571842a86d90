"""The torch backend's frame rates: each method at 1080p and 4K, next to a device copy of the same bytes.

For each size an analytic scene (Phong sphere before a wall) is made with a
quarter sphere of lights (``--step`` degrees) and put on the device as float16.
Per method it times one relit image (1 near point light, 3 lights), the CUDA
stream synchronised, next to a roofline measured in the same run: a device
copy of the bytes the method must touch (3 images per light and the float32
output).  It also times the shadow ratio and the exact 8-bit composite of one
frame on the device.  Depth runs its geometry on the device too (every
triangle's affine ray test at once); the pixels no triangle holds come from
the CPU kernel, and their count is printed.

    python bench/gpu_speed.py [--device cuda] [--sizes 1920x1080,3840x2160] [--step 10]

Without a GPU, ``--device cpu --sizes 320x180`` checks that the script runs.
"""

import argparse
import time

import numpy as np
from _common import machine
from relight_speed import bench_lights, build

from vidcomp.relight.lightset import expand_lights, light_set


def device_timer(torch, device):
    def sync():
        if device.type == "cuda":
            torch.cuda.synchronize()

    def timeit(fn, repeat=10):
        fn()
        sync()
        ts = []
        for _ in range(repeat):
            t = time.perf_counter()
            fn()
            sync()
            ts.append(time.perf_counter() - t)
        return float(np.median(ts))
    return timeit


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--sizes", default="1920x1080,3840x2160")
    ap.add_argument("--step", type=float, default=10.0)
    args = ap.parse_args()
    import torch

    from vidcomp.backend.torch import TorchRelighter, torch_composite
    device = torch.device(args.device)
    timeit = device_timer(torch, device)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    print(f"# torch backend speed ({name}; torch {torch.__version__}; host: {machine()})\n")
    print("| size | lights | method | ms/image | images/s | device copy ms | x copy |")
    print("|---|---|---|---|---|---|---|")
    for size in args.sizes.split(","):
        w, h = map(int, size.split("x"))
        ds = build(w, h, args.step)
        rl = TorchRelighter(ds, device)
        near1, three = bench_lights(ds)
        for lights in (near1, three):
            n_img = 3 * len(lights)
            src = rl.stack[:n_img].clone()
            out = torch.empty((h, w, 3), device=device)

            def copy(src=src, out=out):
                src.clone()
                out.clone()
            t_copy = timeit(copy)
            for method in ("nearest", "barycentric", "depth"):
                t = timeit(lambda method=method, lights=lights, rl=rl: rl.relight(lights, method=method))
                print(f"| {w}x{h} | {len(lights)} | {method} | {1e3 * t:.2f} | {1 / t:.1f} | {1e3 * t_copy:.2f} | "
                      f"{t / t_copy:.2f} |", flush=True)
        la = light_set(ds.triangulation, expand_lights(ds.triangulation, near1), 3)
        rl.depth_geometry(la)
        obj = rl.relight(three, method="barycentric")[0]
        bg = obj * 0.9 + 0.01
        frame = torch.randint(0, 256, (h, w, 3), dtype=torch.uint8, device=device)
        alpha = torch.zeros((h, w), device=device)
        region = torch.ones((h, w), dtype=torch.bool, device=device)
        t_c = timeit(lambda a=(frame, obj, bg, 0.01, alpha, region): torch_composite(*a))
        print(f"\n{w}x{h}: shadow ratio + exact 8-bit composite on the device {1e3 * t_c:.2f} ms. "
              f"{len(ds.images)} images, {len(ds.triangulation.tris)} triangles; depth, 1 near light: "
              f"{rl.cpu_pixels} of {h * w} pixels from the CPU kernel\n", flush=True)


if __name__ == "__main__":
    main()
