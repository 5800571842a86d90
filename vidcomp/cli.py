"""The ``vidcomp`` command line (spec section 5).

Exit status: 0 success, 2 bad usage or bad input (one line naming the file and
what is wrong), 1 any other failure.  Outputs are written atomically.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from .errors import InputError

__all__ = ["main"]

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
    r.add_argument("--flags", metavar="FLAGS.png",
                   help="also write the per-pixel coverage flags (depth method: 1 light outside the sampled "
                        "region, 2 no depth, 4 light clamped to the minimum distance, 8 point outside the "
                        "light surface), as an 8-bit image of the raw bit values")
    r.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output image; the extension picks the format: .exr (linear half float), "
                        ".png/.jpg (8-bit sRGB), .tif (linear 32-bit float), .hdr")
    r.set_defaults(func=_cmd_relight)

    k = sub.add_parser("pack", help="write a memory-mapped store for fast, low-memory relighting",
                       description="Write DATASET/vidcomp.pack/: the images as one light-major float16 "
                                   "(float32 for HDR beyond 65504) array that relighting memory-maps, "
                                   "reading only the pixels it needs. Used automatically while up to date.")
    k.add_argument("dataset", metavar="DATASET")
    k.set_defaults(func=_cmd_pack)
    return p


def _version():
    from . import __version__
    return __version__


def _cmd_relight(args):
    import numpy as np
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
    t0 = time.perf_counter()
    ds = load_dataset(args.dataset)
    t1 = time.perf_counter()
    img, info = relight(ds, lights, method=args.method, tolerance=args.tolerance, return_info=True)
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


def _cmd_pack(args):
    from .dataset import pack_dataset
    t0 = time.perf_counter()
    path = pack_dataset(args.dataset)
    log.info("%s: packed in %.1f s", path, time.perf_counter() - t0)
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
