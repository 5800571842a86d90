"""Regenerate the golden composite frames (an explicit step: python tests/golden/regenerate.py).

Golden frames are the pipeline's output on the shipped sample for a few frames,
method 'barycentric' (fixed and fast); review the images before committing.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

FRAMES = (0, 4, 12, 23)
METHOD = "barycentric"


def render_frames():
    """{frame index: composite uint8} for FRAMES, through the real pipeline objects."""
    import vidcomp as vc
    from vidcomp.io.video import open_source
    from vidcomp.lights import load_lights_jsonl
    from vidcomp.pipeline import Compositor
    sample = HERE.parent.parent / "samples" / "statue"
    ds = vc.load_dataset(sample / "dataset")
    comp = Compositor(ds, vc.load_dataset(ds.background), method=METHOD)
    lights = load_lights_jsonl(sample / "video" / "lights.jsonl")
    out = {}
    for i, frame in enumerate(open_source(str(sample / "video" / "frames" / "%04d.png"))):
        if i in FRAMES:
            out[i] = comp.frame(frame, lights[i])
    return out


def main():
    import numpy as np

    from vidcomp.io import write_image
    for i, img in render_frames().items():
        write_image(HERE / f"statue_{i:04d}.png", img.astype(np.float32) / 255, pixel_format="uint8",
                    transfer="linear")
        print("wrote", HERE / f"statue_{i:04d}.png")


if __name__ == "__main__":
    main()
