"""Does ``auto`` land within the user's tolerance?

``auto`` promises: the method it picks differs from the reference (``depth``)
by at most ``--tolerance`` mean 8-bit sRGB gray levels inside the mask.  It
decides on every ``AUTO_STEP``-th pixel in each direction; this bench checks
the promise on every pixel.  For each scene, lighting and tolerance it prints
the method auto chose, that method's full-resolution difference from depth,
whether it is within the tolerance, its error against the renderer's truth
(where there is one), and the time of auto (its decision included) as a ratio
to depth measured in the same run.

Scenes: the committed physically based sample (truth from Mitsuba), and the
analytic Phong sphere before a wall at 5-degree sampling under lights from far
(fixed distance is exact enough) to very near (it is not).

    python bench/auto_tolerance.py [--tolerances 0,0.5,1,2,3,5,10,20]
"""

import argparse
import sys
from pathlib import Path

from _common import machine, timeit

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import vidcomp as vc  # noqa: E402
from vidcomp.colour import gray_level_difference as _gray_levels  # noqa: E402
from vidcomp.synthetic import AnalyticScene, angles_to_dirs, make_dataset, quarter_sphere_directions  # noqa: E402


def sample_cases():
    scene = HERE.parent / "samples" / "statue"
    ds = vc.load_dataset(scene / "dataset")
    for f in sorted((scene / "truth").glob("*.json")):
        yield "statue (12 deg)", f.stem, ds, vc.load_lights(f), vc.read_image(f.with_suffix(".exr"))


def analytic_cases():
    scene = AnalyticScene(brdf="phong")
    ds = make_dataset(scene, quarter_sphere_directions(5.0))
    d = angles_to_dirs(17.5, 37.5)
    for frac in (8.0, 2.0, 1.0, 0.6, 1 / 3):
        lights = [vc.PointLight(scene.center + frac * scene.light_radius * d, frac ** 2)]
        yield "phong sphere (5 deg)", f"point at {frac:.2g} R", ds, lights, scene.render(lights)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tolerances", default="0,0.5,1,2,3,5,10,20")
    args = ap.parse_args()
    tols = [float(t) for t in args.tolerances.split(",")]
    print(f"# auto against its tolerance ({machine()})\n")
    print("Difference from depth: mean 8-bit sRGB levels inside the mask, every pixel.  "
          "Time: auto's median (decision included) over depth's, same run.\n")
    print("| scene | lighting | tolerance | auto chose | from depth | within | from truth | auto / depth time |")
    print("|---|---|---|---|---|---|---|---|")
    total = within = 0
    worst = 0.0
    for cases in (sample_cases(), analytic_cases()):
        for scene, name, ds, lights, truth in cases:
            depth = vc.relight(ds, lights, method="depth")
            t_depth, _ = timeit(lambda ds=ds, lights=lights: vc.relight(ds, lights, method="depth"), repeat=5)
            for tol in tols:
                img, info = vc.relight(ds, lights, method="auto", tolerance=tol, return_info=True)
                diff = _gray_levels(img, depth, ds.mask)
                ok = diff <= tol + 1e-9
                total += 1
                within += ok
                if tol > 0:
                    worst = max(worst, diff / tol)
                t_auto, _ = timeit(lambda ds=ds, lights=lights, tol=tol: vc.relight(ds, lights, method="auto", tolerance=tol),
                                   repeat=5)
                print(f"| {scene} | {name} | {tol:g} | {info.method} | {diff:.2f} | {'yes' if ok else 'NO'} | "
                      f"{_gray_levels(img, truth, ds.mask):.2f} | {t_auto / t_depth:.2f} |", flush=True)
    print(f"\n{within} of {total} choices within the tolerance; the largest difference was "
          f"{worst:.2f}x its (non-zero) tolerance.")
    decision_cost()


def decision_cost(size=(1280, 720)):
    """What auto's decision costs at video size, next to the methods it chooses between (same run)."""
    from relight_speed import build
    ds = build(*size, 10.0)
    c = ds.center
    _ = ds.points, ds.triangulation
    print(f"\nauto's cost at {size[0]}x{size[1]} (analytic scene, 10-degree sampling), ms per image, same run:\n")
    print("| light | auto chose | auto | barycentric | depth |")
    print("|---|---|---|---|---|")
    for name, frac in (("at the light sphere", 1.0), ("near, R/3", 1 / 3)):
        lights = [vc.PointLight(c + frac * ds.radius * angles_to_dirs(12.3, 31.2), frac ** 2)]
        _, info = vc.relight(ds, lights, method="auto", return_info=True)
        t = {m: timeit(lambda m=m, lights=lights: vc.relight(ds, lights, method=m))[0] for m in ("auto", "barycentric", "depth")}
        print(f"| {name} | {info.method} | {1e3 * t['auto']:.1f} | {1e3 * t['barycentric']:.1f} | "
              f"{1e3 * t['depth']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
