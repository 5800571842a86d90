"""The ``vidcomp`` command line (spec section 5).

Exit status: 0 success, 2 bad usage or bad input (one line naming the file and
what is wrong), 1 any other failure.  Outputs are written atomically.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import sys
import time

import numpy as np

from .errors import InputError

__all__ = ["main"]

# --fast: auto may trade this many 8-bit gray levels (mean, inside the mask) for speed
FAST_TOLERANCE = 3.0

log = logging.getLogger("vidcomp")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors: one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _build_parser():
    from .relight.methods import AUTO_TOLERANCE, METHODS
    p = _Parser(prog="vidcomp", description="Image-based relighting and video compositing "
                                            "(Koudelka et al., CVPR 2001).")
    p.add_argument("--version", action="version", version=f"vidcomp {_version()}")
    p.add_argument("-q", "--quiet", action="store_true", help="print warnings and errors only")
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser("relight", help="one image of the object under the given lights",
                       description="Relight an illumination dataset under the lights of a lighting file "
                                   "(spec 3.1) and write one image.")
    r.add_argument("dataset", metavar="DATASET", help="dataset directory (holding dataset.json)")
    r.add_argument("--lights", required=True, metavar="LIGHTS.json", help="lighting file (spec 3.1)")
    r.add_argument("--method", default="auto", choices=METHODS,
                   help="nearest: closest dataset image; barycentric: 3 images around the light's direction "
                        "(fixed distance); depth: per-pixel ray through the light with inverse-square "
                        "correction (needs the dataset's depth map); auto (default): the cheapest method "
                        "within --tolerance of depth")
    r.add_argument("--tolerance", type=float, default=AUTO_TOLERANCE, metavar="LEVELS",
                   help=f"auto: largest mean difference from the depth method, in 8-bit sRGB gray levels "
                        f"inside the object mask (default {AUTO_TOLERANCE:g})")
    speed = r.add_mutually_exclusive_group()
    speed.add_argument("--fast", action="store_true",
                       help=f"auto with a {FAST_TOLERANCE:g}-level tolerance (prefers the fixed-distance methods)")
    speed.add_argument("--accurate", action="store_true",
                       help="the depth method wherever the dataset has depth (auto's reference)")
    r.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"),
                   help="cpu: numpy/numba (default); cuda: torch on the GPU; auto: cuda when torch sees one")
    r.add_argument("--compressed", action="store_true",
                   help="relight from the PCA written by 'vidcomp pack --compress' (nearest/barycentric)")
    r.add_argument("--flags", metavar="FLAGS.png",
                   help="also write the per-pixel coverage flags (depth method: 1 light outside the sampled "
                        "region, 2 no depth, 4 light clamped to the minimum distance, 8 point outside the "
                        "light surface), as an 8-bit image of the raw bit values")
    r.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output image; the extension picks the format: .exr (linear 32-bit float), "
                        ".png/.jpg (8-bit sRGB), .tif (linear 32-bit float), .hdr")
    r.set_defaults(func=_cmd_relight)

    c = sub.add_parser("composite", help="composite the relit object, its shadows and interreflections into a video",
                       description="Frame by frame: relight the object and background datasets under each frame's "
                                   "lights, take P = I_obj / I_bg (regularised), and composite in linear light: "
                                   "object pixels take the relit object, active-region pixels the frame times P, "
                                   "all other pixels are left unchanged.")
    c.add_argument("--dataset", required=True, metavar="DATASET", help="object dataset (with 'background')")
    c.add_argument("--video", required=True, metavar="VIDEO",
                   help="video file, image sequence (frames/%%04d.png), capture device (/dev/video0 or an index) "
                        "or stream (rtsp://, udp://, pipe: or - for standard input)")
    src = c.add_mutually_exclusive_group(required=True)
    src.add_argument("--lights", metavar="LIGHTS.jsonl", help="lights per frame (spec 3.2)")
    src.add_argument("--probe", metavar="PROBE", help="fisheye radiance-map video (needs --calib)")
    c.add_argument("--calib", metavar="LENS.yaml", help="lens calibration of the probe")
    c.add_argument("--probe-color", default="srgb", choices=("srgb", "linear"), help="8-bit probe transfer function")
    c.add_argument("--probe-gain", type=float, default=1.0, metavar="G",
                   help="scale detected intensities into dataset-light units")
    c.add_argument("--active-region", metavar="MASK", help="image: nonzero where the object may change the scene "
                                                           "(default: computed from the two datasets)")
    c.add_argument("--method", default="auto", choices=METHODS, help="relighting method (default auto)")
    c.add_argument("--tolerance", type=float, default=AUTO_TOLERANCE, metavar="LEVELS", help="auto's tolerance")
    cspeed = c.add_mutually_exclusive_group()
    cspeed.add_argument("--fast", action="store_true", help=f"auto with a {FAST_TOLERANCE:g}-level tolerance")
    cspeed.add_argument("--accurate", action="store_true", help="the depth method wherever the dataset has depth")
    c.add_argument("--video-color", default="srgb", choices=("srgb", "linear"),
                   help="transfer function of the video's values (default srgb); the output is encoded the same way")
    c.add_argument("--offset", type=int, default=0, metavar="N", help="video frame i uses the lights of frame i+N")
    c.add_argument("--device", default="cpu", choices=("cpu", "cuda", "auto"),
                   help="cpu: numpy/numba (default); cuda: torch on the GPU, datasets resident there (the depth "
                        "method's geometry too, but for pixels its candidates miss); auto: cuda when torch sees one")
    c.add_argument("--crf", type=int, default=18, help="H.264 quality for video outputs (0-51, lower is better)")
    c.add_argument("--exr-layers", metavar="PATTERN",
                   help="also write a multi-layer EXR per frame (e.g. layers/%%04d.exr): RGBA composite, "
                        "object.RGB, P.RGB, active.Y")
    c.add_argument("--resume", action="store_true", help="image-sequence output: continue after the last frame written")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("-o", "--output", required=True, metavar="OUT", help="video file (.mp4, .mkv, .mov) or image "
                                                                          "pattern (out/%%04d.png)")
    c.set_defaults(func=_cmd_composite)

    li = sub.add_parser("lights", help="detect the light sources in a fisheye radiance map, frame by frame",
                        description="Per frame: low-pass filter, threshold above the robust background, split "
                                    "components at local maxima, intensity-weighted centroid, intensity integrated "
                                    "over the pixels' solid angles (clipped lights: fitted to their glow), "
                                    "direction through the lens model rotated by R; tracked over frames.")
    li.add_argument("probe", metavar="PROBE", help="image, image sequence (probe/%%04d.exr), video file or device")
    li.add_argument("--calib", required=True, metavar="LENS.yaml", help="lens calibration (spec 4)")
    li.add_argument("--probe-color", default="srgb", choices=("srgb", "linear"),
                    help="transfer function of 8-bit probe frames (float images are linear)")
    li.add_argument("--probe-gain", type=float, default=1.0, metavar="G",
                    help="scale detected intensities into dataset-light units")
    li.add_argument("--no-track", action="store_true", help="independent frames (no identities, no smoothing)")
    li.add_argument("-o", "--output", required=True, metavar="LIGHTS.jsonl")
    li.set_defaults(func=_cmd_lights)

    ca = sub.add_parser("calibrate", help="fisheye lens calibration from checkerboard images",
                        description="Checkerboard calibration with cv2.fisheye (Kannala-Brandt) or cv2.omnidir "
                                    "(Mei, beyond 180 degrees). Views without a board are skipped, views that make "
                                    "the problem ill-conditioned are dropped and the calibration retried; the RMS "
                                    "and per-view reprojection errors are printed.")
    ca.add_argument("images", nargs="+", metavar="IMAGES")
    ca.add_argument("-o", "--output", required=True, metavar="LENS.yaml")
    ca.add_argument("--model", default="fisheye", choices=("fisheye", "omnidir"))
    ca.add_argument("--board", default="9x6", metavar="COLSxROWS", help="inner corners (default 9x6)")
    ca.add_argument("--square", type=float, default=0.03, metavar="METRES", help="square size (default 0.03)")
    ca.set_defaults(func=_cmd_calibrate)

    co = sub.add_parser("calibrate-orientation", help="set R in a lens file from lights at known directions",
                        description="Detect the lights in probe frames in which lights stand at known scene "
                                    "directions, match them, and fit the rotation probe -> scene (Kabsch). KNOWN "
                                    "is a lights.jsonl (spec 3.2) with, per probe frame, the true lights: "
                                    "'directional' (direction from the object) or 'point' (with --center).")
    co.add_argument("calib", metavar="LENS.yaml")
    co.add_argument("--probe", required=True, metavar="PROBE", help="probe image, sequence or video")
    co.add_argument("--known", required=True, metavar="KNOWN.jsonl")
    co.add_argument("--center", type=float, nargs=3, metavar=("X", "Y", "Z"),
                    help="the object's centre (scene frame, metres) for point lights in KNOWN")
    co.add_argument("--probe-color", default="srgb", choices=("srgb", "linear"))
    co.add_argument("-o", "--output", metavar="OUT.yaml", help="default: update LENS.yaml in place")
    co.set_defaults(func=_cmd_orientation)

    d = sub.add_parser("demo", help="composite the shipped sample (samples/statue) into demo.mp4",
                       description="vidcomp composite on the shipped sample scene, with no other arguments.")
    d.add_argument("-o", "--output", default="demo.mp4", metavar="OUT", help="default demo.mp4")
    d.add_argument("--method", default="auto", choices=METHODS)
    d.add_argument("--probe", action="store_true",
                   help="take the lights from the sample's fisheye probe video (vidcomp lights) instead of "
                        "its lights.jsonl")
    d.set_defaults(func=_cmd_demo)

    k = sub.add_parser("pack", help="write a memory-mapped store for fast, low-memory relighting",
                       description="Write DATASET/vidcomp.pack/: the images as one light-major float16 "
                                   "(float32 for HDR beyond 65504) array that relighting memory-maps, "
                                   "reading only the pixels it needs. Used automatically while up to date.")
    k.add_argument("dataset", metavar="DATASET")
    k.add_argument("--bits", type=int, choices=(8, 16), default=16,
                   help="16 (default): float16 values; 8: 8-bit sRGB codes, each image scaled to its own peak "
                        "(half the size and the bytes read; error in bench/tradeoff.md)")
    k.add_argument("--compress", metavar="pca:K",
                   help="also write a K-component PCA of the images (vidcomp.pack/pca.npz); relight and "
                        "composite use it with --compressed (fixed-distance methods)")
    k.set_defaults(func=_cmd_pack)
    return p


def _version():
    from . import __version__
    return __version__


def _apply_speed_choice(args):
    """--fast / --accurate: auto's tolerance (3 levels, or 0: the depth method wherever there is depth)."""
    if args.fast or args.accurate:
        if args.method != "auto":
            raise InputError("--method", "--fast and --accurate choose the method; leave --method at auto")
        args.tolerance = FAST_TOLERANCE if args.fast else 0.0


def _cmd_relight(args):
    from .dataset import load_dataset
    from .io import write_image
    from .io.images import WRITE_FORMATS
    from .lights import load_lights
    from .relight import relight
    from pathlib import Path
    out = Path(args.output)
    if out.suffix.lower() not in WRITE_FORMATS:
        raise InputError(out, f"unknown output format {out.suffix or '(none)'}; valid: {', '.join(WRITE_FORMATS)}")
    if args.flags and Path(args.flags).suffix.lower() not in (".png", ".tif", ".tiff"):
        raise InputError(args.flags, "flags image must be .png or .tif")
    if not (args.tolerance >= 0):
        raise InputError("--tolerance", f"must be a non-negative number, got {args.tolerance}")
    lights = load_lights(args.lights)
    _apply_speed_choice(args)
    from .backend import resolve_device
    device = resolve_device(args.device)
    t0 = time.perf_counter()
    ds = load_dataset(args.dataset, compressed=args.compressed)
    if args.compressed and args.method == "depth":
        raise InputError("--compressed", "the depth method needs the full images (use nearest or barycentric)")
    t1 = time.perf_counter()
    img, info = relight(ds, lights, method=args.method, tolerance=args.tolerance, return_info=True)
    if device != "cpu":  # the same method on the device: the picture comes from there
        from .backend.torch_backend import TorchRelighter
        img = TorchRelighter(ds, device).relight(lights, method=info.method).cpu().numpy()
    t2 = time.perf_counter()
    for note in info.notes:
        log.info("%s", note)
    write_image(out, img)
    if args.flags:
        flags = info.flags if info.flags is not None else np.zeros((ds.height, ds.width), np.uint8)
        write_image(args.flags, flags.astype(np.float32) / 255.0, pixel_format="uint8", transfer="linear")
    log.info("%s: %dx%d, method %s, %d lights; load %.2f s, relight %.3f s", out, ds.width, ds.height,
             info.method, len(info.light_outside), t1 - t0, t2 - t1)
    return 0


def _cmd_composite(args):
    from pathlib import Path
    from .dataset import load_dataset
    from .io.images import read_image
    from .io.video import is_pattern, open_sink, open_source
    from .lights import load_lights_jsonl
    from .pipeline import Compositor, composite_video
    if args.resume and not is_pattern(args.output):
        raise InputError(args.output, "--resume needs an image-sequence output (out/%04d.png)")
    _apply_speed_choice(args)
    if args.probe is not None:
        if not args.calib:
            raise InputError("--probe", "needs --calib LENS.yaml")
        frames_lights, _ = _probe_lights(args.probe, args.calib, color=args.probe_color, gain=args.probe_gain)
    else:
        frames_lights = load_lights_jsonl(args.lights)
    ds = load_dataset(args.dataset)
    if ds.background is None:
        raise InputError(Path(args.dataset) / "dataset.json", "has no 'background' dataset: compositing needs one")
    bg = load_dataset(ds.background)
    active = None
    if args.active_region:
        a = read_image(args.active_region, raw=True)
        if a.shape[:2] != (ds.height, ds.width):
            raise InputError(args.active_region, f"is {a.shape[1]}x{a.shape[0]}, the dataset is {ds.width}x{ds.height}")
        active = a.max(axis=2) > 0
    source = open_source(args.video)
    if (source.width, source.height) != (ds.width, ds.height):
        source.close()
        raise InputError(args.video, f"video is {source.width}x{source.height}, the dataset is {ds.width}x{ds.height}")
    probe_fps = None
    if args.probe is not None:
        from .probe.frames import probe_fps as _probe_fps
        probe_fps = _probe_fps(args.probe)
    if probe_fps and not is_pattern(args.video) and abs(float(source.fps) - probe_fps) > 1e-3 * probe_fps:
        log.warning("%s runs at %.3f frames/s, the probe %s at %.3f: frames are paired by index (--offset %d)",
                    args.video, float(source.fps), args.probe, probe_fps, args.offset)
    if source.frames is not None and source.frames != len(frames_lights) - args.offset:
        log.warning("%s has %d frames, %s lights %d (offset %d): compositing the frames both cover",
                    args.video, source.frames, args.lights, len(frames_lights), args.offset)
    start = 0
    if args.resume:
        while Path(args.output % start).is_file():
            start += 1
        log.info("resuming at frame %d", start)
    from .backend import resolve_device
    device = resolve_device(args.device)
    comp = Compositor(ds, bg, active=active, method=args.method, tolerance=args.tolerance, device=device)
    sink = open_sink(args.output, ds.width, ds.height, source.fps, crf=args.crf, start=start)
    stats = composite_video(comp, source, frames_lights, sink, offset=args.offset, transfer=args.video_color,
                            progress=not args.no_progress and not args.quiet, layers_pattern=args.exr_layers,
                            start=start)
    for note in stats.notes + comp.notes:
        log.warning("%s", note)
    fps = stats.frames / stats.seconds if stats.seconds > 0 else float("inf")
    log.info("%s: %d frames in %.2f s (%.1f frames/s), lights changed %d times, method %s%s", args.output,
             stats.frames, stats.seconds, fps, stats.recomputed, comp.last_method,
             f", {stats.dropped} frames dropped (processing slower than capture)" if stats.dropped else "")
    if stats.interrupted:
        log.warning("interrupted: %s holds the %d frames done", args.output, stats.frames)
        return 130
    return 0


def _probe_lights(probe, calib, *, color, gain, track=True, out_lines=None):
    """Lights per frame from a probe: (list of lists of DirectionalLight, json lines)."""
    from .lights import parse_lights
    from .probe import detect_sequence, load_lens
    lens = load_lens(calib)
    frames, lines = [], []
    for i, dets, clipped in detect_sequence(probe, lens, color=color, track=track):
        if clipped > 0.5:
            log.warning("%s: frame %d is saturated (%.0f%% of the image circle clipped): expose the probe "
                        "darker", probe, i, 100 * clipped)
        entries = [d.to_json(gain) for d in dets]
        lines.append(json.dumps({"frame": i, "lights": entries}))
        frames.append(parse_lights(entries, f"{probe}: frame {i}"))
    if not frames:
        raise InputError(probe, "no probe frames")
    return frames, lines


def _cmd_lights(args):
    from .io.images import atomic_path
    if not args.probe_gain > 0:
        raise InputError("--probe-gain", f"must be positive, got {args.probe_gain}")
    t0 = time.perf_counter()
    frames, lines = _probe_lights(args.probe, args.calib, color=args.probe_color, gain=args.probe_gain,
                                  track=not args.no_track)
    with atomic_path(args.output) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    n = sum(len(f) for f in frames)
    log.info("%s: %d frames, %d lights (%.1f per frame), %.1f ms per frame", args.output, len(frames), n,
             n / len(frames), 1e3 * (time.perf_counter() - t0) / len(frames))
    return 0


def _cmd_calibrate(args):
    import cv2
    from .probe import save_lens
    from .probe.calibrate import calibrate
    m = re.fullmatch(r"(\d+)x(\d+)", args.board)
    if not m or int(m.group(1)) < 2 or int(m.group(2)) < 2:
        raise InputError("--board", f"must be COLSxROWS inner corners like 9x6, got {args.board!r}")
    if not args.square > 0:
        raise InputError("--square", f"must be positive, got {args.square}")
    images = []
    for p in args.images:
        img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(p, "cannot read image")
        images.append(img)
    res = calibrate(images, args.images, model=args.model, board=(int(m.group(1)), int(m.group(2))),
                    square=args.square)
    for name, why in res.skipped.items():
        log.warning("%s: skipped: %s", name, why)
    for name, e in res.per_view.items():
        log.info("%s: %.3f px", name, e)
    save_lens(args.output, res.lens, extra={"rms_px": res.rms, "views_used": len(res.per_view)})
    log.info("%s: %s model, RMS reprojection error %.3f px over %d views (%d skipped)", args.output, args.model,
             res.rms, len(res.per_view), len(res.skipped))
    return 0


def _cmd_orientation(args):
    import itertools
    from .lights import DirectionalLight, PointLight, load_lights_jsonl
    from .probe import detect_sequence, load_lens, save_lens
    from .probe.calibrate import fit_rotation
    lens = load_lens(args.calib)
    lens.R = np.eye(3)  # detect in the probe's own frame
    known = load_lights_jsonl(args.known)
    pairs_p, pairs_s = [], []
    for i, dets, _ in detect_sequence(args.probe, lens, color=args.probe_color, track=False):
        if i >= len(known):
            break
        truth = []
        for light in known[i]:
            if isinstance(light, DirectionalLight):
                truth.append(light.direction)
            elif isinstance(light, PointLight):
                if args.center is None:
                    raise InputError(args.known, "point lights need --center (the object's centre)")
                v = light.position - np.asarray(args.center)
                truth.append(v / np.linalg.norm(v))
        if not truth:
            continue
        if len(dets) < len(truth):
            raise InputError(args.probe, f"frame {i}: {len(dets)} lights detected, {len(truth)} known")
        if len(truth) > 6:
            raise InputError(args.known, f"frame {i}: at most 6 known lights per frame (matching is exhaustive)")
        found = [d.direction for d in dets[:len(truth)]]
        pairs_p.append(found)
        pairs_s.append(truth)
    if not pairs_p:
        raise InputError(args.known, "no frame with known lights")
    # match detections to known lights: the permutation per frame with the smallest rotation residual
    n_perms = int(np.prod([math.factorial(len(f)) for f in pairs_p], dtype=float))
    if n_perms > 5000:
        raise InputError(args.known, f"{n_perms} ways to match the detections to the known lights: "
                                     "use fewer lights per frame (one or two) and more frames")
    best = None
    for perms in itertools.product(*[list(itertools.permutations(range(len(f)))) for f in pairs_p]):
        a = np.concatenate([np.asarray(f)[list(pm)] for f, pm in zip(pairs_p, perms)])
        b = np.concatenate([np.asarray(t) for t in pairs_s])
        try:
            R, res = fit_rotation(a, b)
        except ValueError:
            continue
        if best is None or res.mean() < best[1].mean():
            best = (R, res)
    if best is None:
        raise InputError(args.known, "the known directions are all parallel: R is not determined")
    lens = load_lens(args.calib)
    lens.R = best[0]
    save_lens(args.output or args.calib, lens)
    log.info("%s: R fitted from %d lights, residual mean %.3f deg, max %.3f deg", args.output or args.calib,
             len(best[1]), best[1].mean(), best[1].max())
    return 0


def _cmd_demo(args):
    from pathlib import Path
    sample = Path(__file__).resolve().parent.parent / "samples" / "statue"
    if not (sample / "dataset" / "dataset.json").is_file():
        raise InputError(sample, "the shipped sample is not here (vidcomp demo runs from a source checkout)")
    argv = ["composite", "--dataset", str(sample / "dataset"), "--video", str(sample / "video" / "frames" / "%04d.png"),
            "--method", args.method, "-o", args.output]
    if args.probe:
        meta = json.loads((sample / "sample.json").read_text())["probe"]
        argv += ["--probe", str(sample / "video" / "probe" / "%04d.png"), "--calib",
                 str(sample.parent.parent / meta["calib"]), "--probe-gain", str(meta["probe_gain"])]
    else:
        argv += ["--lights", str(sample / "video" / "lights.jsonl")]
    ns = _build_parser().parse_args(argv)
    ns.quiet, ns.debug = args.quiet, args.debug
    return _cmd_composite(ns)


def _cmd_pack(args):
    from .dataset import pack_dataset
    from .dataset.store import pack_compressed
    k = None
    if args.compress is not None:
        m = re.fullmatch(r"pca:(\d+)", args.compress)
        if not m:
            raise InputError("--compress", f"must be pca:K (K components), got {args.compress!r}")
        k = int(m.group(1))
    t0 = time.perf_counter()
    path = pack_dataset(args.dataset, bits=args.bits)
    log.info("%s: packed in %.1f s", path, time.perf_counter() - t0)
    if k is not None:
        p = pack_compressed(args.dataset, k)
        full = (path / "images.npy").stat().st_size
        log.info("%s: %d components, %.1f%% of the packed images", p, k, 100 * p.stat().st_size / full)
    return 0


def main(argv=None) -> int:
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0)
    logging.basicConfig(format="vidcomp: %(levelname)s: %(message)s",
                        level=logging.WARNING if args.quiet else logging.INFO, stream=sys.stderr, force=True)
    logging.getLogger("numba").setLevel(logging.WARNING)
    if not args.command:
        parser.print_help(sys.stderr)
        return 2
    try:
        return args.func(args) or 0
    except InputError as exc:
        print(f"vidcomp: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vidcomp: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the CLI's last resort: one line, exit 1
        if args.debug:
            raise
        msg = str(exc).splitlines()[0] if str(exc) else ""
        print(f"vidcomp: internal error: {exc.__class__.__name__}: {msg} (run with --debug for details)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
