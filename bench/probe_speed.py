"""Light detection time per 640x640 probe frame, on one core, as a ratio to cv2.GaussianBlur of the same frame.

Frames: 0, 1 or 8 lights with glow on a dim environment, noise, black border (the
synthetic probe of the tests).  Target: under 5 ms per frame.  And frames of 3
lights of which one is clipped (its intensity from the glows' joint fit, each
light a round source of the radius that fits best): the probe's slow path.

    python bench/probe_speed.py
"""

import cv2
import numpy as np
from _common import machine, timeit

from vidcomp.probe.detect import LightDetector
from vidcomp.probe.synthetic import fisheye_lens, render_probe


def row(label, model, det, frame, clipped=None):
    """Time ``det`` on ``frame`` (after one warm-up call) and GaussianBlur on its luminance; print a table row."""
    det.detect(frame, clipped)
    t, s = timeit(lambda: det.detect(frame, clipped), repeat=15)
    lum = frame[..., 1].copy()
    tb, _ = timeit(lambda: cv2.GaussianBlur(lum, (0, 0), det.sigma), repeat=15)
    print(f"| {label} | {model} | {1e3 * t:.2f} +- {1e3 * s:.2f} | {1e3 * tb:.2f} | {t / tb:.1f} |", flush=True)


def main():
    cv2.setNumThreads(1)
    import numba
    numba.set_num_threads(1)
    print(f"# probe detection ({machine()}; one core: cv2.setNumThreads(1))\n")
    print("| lights | model | detect ms (median +- half range) | GaussianBlur ms | x blur |")
    print("|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    for model in ("fisheye", "omnidir"):
        lens = fisheye_lens(size=640, model=model)
        det = LightDetector(lens)
        for n in (0, 1, 8):
            dirs = [d / np.linalg.norm(d) for d in rng.normal(size=(n, 3)) + [0, 0, 1.5]]
            row(n, model, det, render_probe(lens, [(d, 1.0) for d in dirs], rng=rng))
        dirs = [d / np.linalg.norm(d) for d in rng.normal(size=(3, 3)) + [0, 0, 1.5]]
        frame = render_probe(lens, [(dirs[0], 40.0), (dirs[1], 0.5), (dirs[2], 0.2)], rng=rng)
        clipped = frame.max(axis=2) >= 1.0
        frame = np.minimum(frame, 1.0)
        row("3, 1 clipped", model, det, frame, clipped)
        row("3, 1 clipped, glows as points", model, LightDetector(lens, round_sources=False), frame, clipped)


if __name__ == "__main__":
    main()
