"""Physically based sample scenes (Mitsuba 3, ``scalar_rgb`` on the CPU).

Writes an illumination dataset (docs/formats.md section 2) of a hard object, its
background dataset, depth map, mask, and ground-truth renders under novel
lights::

    python samples/generate.py                    # the committed sample: samples/statue
    python samples/generate.py --step 5 -o /tmp/statue5 --width 320 --height 240

The object ("statue"): an anisotropic rough-gold sphere (alpha_u != alpha_v)
on a pedestal with a checkerboard (spatially varying) diffuse albedo, beside a
red rough-plastic post; it shadows itself and the floor and wall, and the post
and sphere interreflect (path tracer, 4 bounces).  Lights are isotropic point
emitters on a sphere of radius 0.6 m about the object, over the upper front
quarter sphere, on a grid with a block of missing samples (as real captures
have).  Depth and mask come from ray casts through pixel centres with the
dataset's own K (OpenCV convention), so they match docs/formats.md exactly; the
renderer's camera is checked against K in the tests (tests/test_samples.py).

Units: one dataset light is a Mitsuba point light of radiant intensity
``UNIT_INTENSITY``; a lighting-file intensity k is ``k * UNIT_INTENSITY``.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from vidcomp.io import write_image  # noqa: E402
from vidcomp.synthetic import angles_to_dirs  # noqa: E402

UNIT_INTENSITY = 1.5          # Mitsuba radiant intensity of one dataset light (W/sr)
CENTER = np.array([0.0, 0.05, 1.0])
RADIUS = 0.6
INNER_RADIUS = 0.35   # the inner dataset's light sphere (vidcomp depth recovers the depth map from the two)
INNER_STEP = 15.0     # its sampling step, degrees (coarser than the outer's: fewer, nearer lights)
HOLE = (-30.0, -6.0, 40.0, 60.0)  # azimuth, elevation ranges (deg) left unsampled


def _mi():
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    return mi


def camera(width, height):
    fx = 150.0 * width / 128.0
    return fx, np.array([[fx, 0, (width - 1) / 2], [0, fx, (height - 1) / 2], [0, 0, 1.0]])


def base_scene(width, height, spp, *, with_object=True, max_depth=4):
    mi = _mi()
    T = mi.ScalarTransform4f
    fx, _ = camera(width, height)
    fov = math.degrees(2 * math.atan(width / 2 / fx))
    d = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {"type": "perspective", "fov": fov, "fov_axis": "x",
                   "to_world": T().look_at(origin=[0, 0, 0], target=[0, 0, 1], up=[0, -1, 0]),
                   "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": spp}},
        # floor (y = 0.2, y points down) and back wall (z = 1.35), grey diffuse
        "floor": {"type": "rectangle",
                  "to_world": T().translate([0, 0.2, 1.0]) @ T().rotate([1, 0, 0], 90) @ T().scale(1.5),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.55, 0.5, 0.45]}}},
        "wall": {"type": "rectangle", "to_world": T().translate([0, 0, 1.35]) @ T().rotate([0, 1, 0], 180)
                 @ T().scale(1.5),
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.45, 0.5, 0.55]}}},
    }
    if with_object:
        d["ball"] = {"type": "sphere", "center": [-0.03, 0.01, 1.0], "radius": 0.09,
                     "bsdf": {"type": "roughconductor", "material": "Au", "distribution": "ggx",
                              "alpha_u": 0.12, "alpha_v": 0.4}}
        d["pedestal"] = {"type": "cube",
                         "to_world": T().translate([-0.03, 0.15, 1.0]) @ T().scale([0.12, 0.05, 0.1]),
                         "bsdf": {"type": "diffuse", "reflectance": {
                             "type": "checkerboard", "color0": {"type": "rgb", "value": [0.8, 0.8, 0.75]},
                             "color1": {"type": "rgb", "value": [0.15, 0.3, 0.6]},
                             "to_uv": mi.ScalarTransform3f().scale([4, 4])}}}
        d["post"] = {"type": "cylinder", "p0": [0.11, 0.2, 0.97], "p1": [0.11, -0.06, 0.97], "radius": 0.025,
                     "bsdf": {"type": "roughplastic", "diffuse_reflectance": {"type": "rgb", "value": [0.7, 0.1, 0.08]},
                              "alpha": 0.15}}
        d["post_cap"] = {"type": "disk", "to_world": T().translate([0.11, -0.06, 0.97]) @ T().rotate([1, 0, 0], 90)
                         @ T().scale(0.025),
                         "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.7, 0.1, 0.08]}}}
    return d


def emitter_dicts(light, mi):
    """Mitsuba emitters for one light of a lighting file (docs/formats.md 3.1)."""
    T = mi.ScalarTransform4f
    k = np.broadcast_to(np.asarray(light.get("intensity", 1.0), float), (3,)) * UNIT_INTENSITY
    kind = light["type"]
    if kind == "point":
        return [{"type": "point", "position": list(map(float, light["position"])),
                 "intensity": {"type": "rgb", "value": k.tolist()}}]
    if kind == "directional":
        dvec = np.asarray(light["direction"], float)
        dvec /= np.linalg.norm(dvec)
        return [{"type": "directional", "direction": (-dvec).tolist(),
                 "irradiance": {"type": "rgb", "value": (k / RADIUS ** 2).tolist()}}]
    if kind == "area":
        c, u, v = (np.asarray(light[key], float) for key in ("center", "u", "v"))
        if light.get("emission", "isotropic") != "lambertian":
            raise ValueError("the renderer's area emitter is Lambertian: use emission 'lambertian'")
        n = np.cross(u, v)
        area = float(np.linalg.norm(n))
        n /= area
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = u / 2, v / 2, n, c
        # same power as an isotropic point of intensity k: radiance = 4 k / A
        return [{"type": "rectangle", "to_world": T(m.tolist()),
                 "emitter": {"type": "area", "radiance": {"type": "rgb", "value": (4 * k / area).tolist()}}}]
    raise ValueError(f"light type {kind} not rendered here")


def render(scene_dict, lights, seed=0):
    mi = _mi()
    d = dict(scene_dict)
    for i, light in enumerate(lights):
        for j, e in enumerate(emitter_dicts(light, mi)):
            d[f"light_{i}_{j}"] = e
    scene = mi.load_dict(d)
    return np.array(mi.render(scene, seed=seed), dtype=np.float32)


def geometry(width, height, with_object=True):
    """z-depth (NaN: nothing) and object mask from ray casts through pixel centres."""
    mi = _mi()
    _, K = camera(width, height)
    with_obj = mi.load_dict(base_scene(width, height, 1, with_object=with_object))
    kinv = np.linalg.inv(K)
    depth = np.full((height, width), np.nan, np.float32)
    mask = np.zeros((height, width), bool)
    object_ids = {"ball", "pedestal", "post", "post_cap"}
    for v in range(height):
        for u in range(width):
            d = kinv @ np.array([u, v, 1.0])
            ray = mi.Ray3f(mi.Point3f(0, 0, 0), mi.Vector3f(*(d / np.linalg.norm(d))))
            si = with_obj.ray_intersect(ray)
            if si.is_valid():
                depth[v, u] = float(si.p[2])
                mask[v, u] = si.shape.id() in object_ids
    return depth, mask


def light_grid(step, radius=RADIUS):
    a = np.arange(-90 + step / 2, 90, step)
    e = np.arange(step / 2, 90, step)
    aa, ee = (x.ravel() for x in np.meshgrid(a, e))
    a0, a1, e0, e1 = HOLE
    keep = ~((aa > a0) & (aa < a1) & (ee > e0) & (ee < e1))
    return CENTER + radius * angles_to_dirs(aa[keep], ee[keep])


def novel_lights(step):
    """Named ground-truth lightings: between samples, near (R/3), directional, area, several (the environment
    truth is :func:`write_environment_truth`)."""
    h = step / 2
    mid = angles_to_dirs(np.array([12.0 + h, -55.0 + h, 40.0 + h]) - 0.3 * step, np.array([30.0 + h, 18.0 + h, 66.0]))
    between = [{"type": "point", "position": (CENTER + RADIUS * d).round(5).tolist(), "intensity": 1.0} for d in mid]
    near = [{"type": "point", "position": (CENTER + RADIUS / 3 * d).round(5).tolist(), "intensity": 0.15}
            for d in mid]
    out = {f"between_{i}": [l] for i, l in enumerate(between)}
    out.update({f"near_{i}": [l] for i, l in enumerate(near)})
    out["directional"] = [{"type": "directional", "direction": angles_to_dirs(20.0, 50.0).round(5).tolist(),
                           "intensity": 1.0}]
    out["area"] = [{"type": "area", "center": [0.0, -0.55, 0.85], "u": [0.2, 0, 0], "v": [0, 0, -0.2],
                    "emission": "lambertian", "intensity": 1.0}]
    out["several"] = [dict(between[0], intensity=[0.8, 0.6, 0.4]), dict(between[1], intensity=[0.2, 0.4, 0.9])]
    return out


def write_dataset(root, width, height, positions, images_fn, *, depth=None, mask=None, background=None,
                  progress=True, radius=RADIUS):
    root.mkdir(parents=True, exist_ok=True)
    (root / "lights").mkdir(exist_ok=True)
    _, K = camera(width, height)
    lights = []
    for i, p in enumerate(positions):
        name = f"lights/{i:04d}.exr"
        write_image(root / name, images_fn(p, i), pixel_format="half")
        lights.append({"image": name, "position": [round(float(x), 6) for x in p]})
        if progress:
            print(f"\r{root.name}: {i + 1}/{len(positions)}", end="", flush=True, file=sys.stderr)
    if progress:
        print()
    doc = {"format": "vidcomp.dataset/1", "width": width, "height": height,
           "intrinsics": {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]},
           "color": "linear",
           "light_surface": {"kind": "sphere", "center": CENTER.tolist(), "radius": radius},
           "lights": lights}
    if depth is not None:
        write_image(root / "depth.exr", np.nan_to_num(depth, nan=0.0), pixel_format="float")
        doc["depth"] = "depth.exr"
    if mask is not None:
        write_image(root / "mask.png", mask.astype(np.float32), transfer="linear")
        doc["mask"] = "mask.png"
    if background is not None:
        doc["background"] = background
    (root / "dataset.json").write_text(json.dumps(doc, indent=1))


def write_inner(out, width, height, spp, mask):
    """inner/: the object under lights on the inner sphere (no depth map: ``vidcomp depth dataset inner``
    recovers it; the truth is dataset/depth.exr).  Its own noise seeds (10000 + i)."""
    obj = base_scene(width, height, spp)
    write_dataset(out / "inner", width, height, light_grid(INNER_STEP, INNER_RADIUS),
                  lambda p, i: render(obj, [{"type": "point", "position": p.tolist(), "intensity": 1.0}],
                                      seed=10000 + i),
                  mask=mask, radius=INNER_RADIUS)


def video_lights(n):
    """Per-frame lights of the sample video: a key light sweeping across the front, a fixed fill light.

    Frames 0-3 share their lights (the pipeline must not recompute them).
    """
    frames = []
    for i in range(n):
        k = max(0, i - 3) / max(1, n - 4)
        az, el = -50.0 + 100.0 * k, 35.0 + 20.0 * math.sin(math.pi * k)
        key = {"type": "point", "position": (CENTER + RADIUS * angles_to_dirs(az, el)).round(5).tolist(),
               "intensity": 1.0}
        fill = {"type": "point", "position": (CENTER + RADIUS * angles_to_dirs(40.0, 70.0)).round(5).tolist(),
                "intensity": [0.15, 0.17, 0.2]}
        frames.append([key, fill])
    return frames


def write_video(root, w, h, n, spp):
    """The scene without the object under moving lights (the "video", 8-bit sRGB PNG frames, as a
    camera records it), the same frames with the object (the truth) and the lights per frame."""
    from vidcomp.composite import encode_u8
    (root / "frames").mkdir(parents=True, exist_ok=True)
    (root / "truth").mkdir(exist_ok=True)
    bg = base_scene(w, h, spp, with_object=False)
    obj = base_scene(w, h, spp)
    lights = video_lights(n)
    with open(root / "lights.jsonl", "w") as f:
        for i, ls in enumerate(lights):
            f.write(json.dumps({"frame": i, "lights": ls}) + "\n")
    for i, ls in enumerate(lights):
        for sub, scene in (("frames", bg), ("truth", obj)):
            img = encode_u8(render(scene, ls, seed=1000 + i), "srgb")
            write_image(root / sub / f"{i:04d}.png", img.astype(np.float32) / 255.0, pixel_format="uint8",
                        transfer="linear")
        print(f"\rvideo: {i + 1}/{n}", end="", flush=True, file=sys.stderr)
    print(file=sys.stderr)


PROBE_R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # probe looks up: its z is the scene's -y
PROBE_EXPOSURE = 0.01   # linear probe value = radiance x this (8-bit sRGB frames, the key light clipped)


def probe_lens():
    """The sample's probe lens: a 190-degree Kannala-Brandt fisheye, 256x256, looking up (calib/statue_probe.yaml)."""
    from vidcomp.probe.synthetic import fisheye_lens
    lens = fisheye_lens(size=256)
    lens.R = PROBE_R
    return lens


def write_probe(root, frames_lights):
    """Fisheye radiance maps at the object's place for each video frame (8-bit sRGB PNG, as a camera records).

    Mitsuba has no fisheye sensor, so the probe is the analytic model of
    vidcomp.probe.synthetic: each light a Gaussian lobe (1.5 deg: the lens glare around it) integrating to
    its intensity, a dim sky, sensor noise.  Gain back to dataset units:
    ``--probe-gain 100`` (1 / PROBE_EXPOSURE).
    """
    from vidcomp.composite import encode_u8
    from vidcomp.probe.synthetic import render_probe
    lens = probe_lens()
    (root / "probe").mkdir(parents=True, exist_ok=True)
    for i, lights in enumerate(frames_lights):
        ls = []
        for l in lights:
            d = np.asarray(l["position"], float) - CENTER
            ls.append((PROBE_R.T @ (d / np.linalg.norm(d)), np.asarray(l["intensity"], float)))
        lin = render_probe(lens, ls, rng=np.random.default_rng(i), spread_deg=1.5, ambient=0.2,
                           noise=0.02) * PROBE_EXPOSURE
        img = encode_u8(lin, "srgb")
        write_image(root / "probe" / f"{i:04d}.png", img.astype(np.float32) / 255.0, pixel_format="uint8",
                    transfer="linear")
    return lens


# The environment truth: a dim sky (brighter towards the zenith) and two soft lobes inside the sampled
# region, in dataset-light units (radiance x solid angle = a directional light's intensity); nothing below
# the horizon (the probe, looking up, sees the upper hemisphere and the floor blocks the rest anyway).
ENV_LOBES = ((25.0, 35.0, 0.6, 6.0), (-55.0, 20.0, 0.4, 8.0))  # azimuth, elevation (deg), intensity, sigma (deg)
ENV_SKY = 0.25  # the sky's total intensity over the hemisphere


def environment_field(d):
    """(..., 3) scene-frame unit directions -> (..., 3) radiance, dataset units per steradian."""
    d = np.asarray(d, float)
    up = -d[..., 1]  # elevation's sine (the scene's y points down)
    # sky: ENV_SKY * (1 + 2 sin e) / (2 pi) * 1/2 integrates to ENV_SKY over the hemisphere
    sky = ENV_SKY * (1 + 2 * np.clip(up, 0, 1)) / (4 * np.pi)
    rad = sky[..., None] * np.array([0.7, 0.85, 1.0])
    for az, el, k, sig in ENV_LOBES:
        c = angles_to_dirs(az, el)
        ang = np.arccos(np.clip(d @ c, -1, 1))
        s = math.radians(sig)
        rad += (k * np.exp(-0.5 * (ang / s) ** 2) / (2 * np.pi * s * s))[..., None] * np.array([1.0, 0.95, 0.85])
    return np.where((up > 0)[..., None], rad, 0.0)


def write_environment_truth(out, width, height, spp):
    """truth/environment.{json,exr}: the environment field as a fisheye probe (linear EXR and its lens file,
    what vidcomp reads) and as Mitsuba's lat-long envmap (what renders the truth)."""
    from vidcomp.probe.lens import save_lens
    mi = _mi()
    lens = probe_lens()
    n = int(lens.size[0])
    u, v = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    dirs = lens.to_scene(lens.unproject(np.stack([u, v], -1)))
    probe = np.where(np.isfinite(dirs[..., :1]), environment_field(np.nan_to_num(dirs)), 0.0)
    write_image(out / "truth" / "environment_probe.exr", probe.astype(np.float32), pixel_format="half")
    save_lens(out / "truth" / "environment_lens.yaml", lens)
    # Mitsuba's envmap: texel (u, v) is the direction (sin t sin p, cos t, -sin t cos p), t = pi v, p = 2 pi u
    # (checked against camera rays); its radiance in W/(m^2 sr): one dataset unit is UNIT_INTENSITY / R^2
    hh, ww = 512, 1024
    tv, tu = np.meshgrid((np.arange(hh) + 0.5) / hh, (np.arange(ww) + 0.5) / ww, indexing="ij")
    t, ph = np.pi * tv, 2 * np.pi * tu
    d = np.stack([np.sin(t) * np.sin(ph), np.cos(t), -np.sin(t) * np.cos(ph)], -1)
    env = (environment_field(d) * UNIT_INTENSITY / RADIUS ** 2).astype(np.float32)
    scene = dict(base_scene(width, height, spp))
    scene["environment"] = {"type": "envmap", "bitmap": mi.Bitmap(env)}
    lights = [{"type": "environment", "image": "environment_probe.exr", "calib": "environment_lens.yaml",
               "intensity": 1.0}]
    (out / "truth" / "environment.json").write_text(json.dumps({"lights": lights}, indent=1))
    write_image(out / "truth" / "environment.exr", np.array(mi.render(mi.load_dict(scene), seed=12345), np.float32))
    print("truth environment")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(HERE / "statue"))
    ap.add_argument("--step", type=float, default=12.0, help="light sampling step, degrees")
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--height", type=int, default=96)
    ap.add_argument("--spp", type=int, default=48, help="samples per pixel, dataset images")
    ap.add_argument("--truth-spp", type=int, default=128, help="samples per pixel, ground truth")
    ap.add_argument("--video-frames", type=int, default=24, help="frames of the compositing video (0: none)")
    ap.add_argument("--environment-only", action="store_true",
                    help="only (re)write the environment truth of the existing sample at --output")
    ap.add_argument("--inner-only", action="store_true",
                    help="only (re)write the inner dataset of the existing sample at --output")
    args = ap.parse_args(argv)
    out = Path(args.output)
    if args.environment_only:
        write_environment_truth(out, args.width, args.height, args.truth_spp)
        return
    if args.inner_only:
        write_inner(out, args.width, args.height, args.spp, geometry(args.width, args.height)[1])
        return
    if out.exists():
        shutil.rmtree(out)
    w, h = args.width, args.height
    positions = light_grid(args.step)
    depth, mask = geometry(w, h)
    obj = base_scene(w, h, args.spp)
    bg = base_scene(w, h, args.spp, with_object=False)

    def unit(p):
        return {"type": "point", "position": p.tolist(), "intensity": 1.0}

    write_dataset(out / "dataset", w, h, positions, lambda p, i: render(obj, [unit(p)], seed=i),
                  depth=depth, mask=mask, background="../background")
    write_dataset(out / "background", w, h, positions, lambda p, i: render(bg, [unit(p)], seed=i),
                  depth=geometry(w, h, with_object=False)[0])
    write_inner(out, w, h, args.spp, mask)
    (out / "truth").mkdir()
    truth_scene = base_scene(w, h, args.truth_spp)
    for name, lights in novel_lights(args.step).items():
        (out / "truth" / f"{name}.json").write_text(json.dumps({"lights": lights}, indent=1))
        write_image(out / "truth" / f"{name}.exr", render(truth_scene, lights, seed=12345))
        print("truth", name)
    write_environment_truth(out, w, h, args.truth_spp)
    if args.video_frames:
        write_video(out / "video", w, h, args.video_frames, args.truth_spp)
        write_probe(out / "video", video_lights(args.video_frames))
    meta = {"generator": "samples/generate.py", "video_frames": args.video_frames,
            "probe": {"calib": "calib/statue_probe.yaml", "exposure": PROBE_EXPOSURE,
                      "probe_gain": 1.0 / PROBE_EXPOSURE}, "step_deg": args.step, "spp": args.spp,
            "truth_spp": args.truth_spp, "unit_intensity": UNIT_INTENSITY, "hole_deg": HOLE,
            "inner": {"radius": INNER_RADIUS, "step_deg": INNER_STEP}}
    (out / "sample.json").write_text(json.dumps(meta, indent=1))


if __name__ == "__main__":
    main()
