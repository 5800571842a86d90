"""The fisheye radiance-map stage (paper section 3.3): lens models, light detection, tracking."""

from .lens import Lens, load_lens, save_lens

__all__ = ["Lens", "load_lens", "save_lens"]


def detect_sequence(spec, lens, *, color="srgb", track=True, detector=None):
    """Detect lights frame by frame.

    Yields ``(index, detections, clipped_fraction)``; raises InputError when a
    frame's size differs from the calibration's.
    """
    import numpy as np

    from ..errors import InputError
    from .detect import LightDetector
    from .frames import probe_frames
    from .track import LightTracker
    frames, size, fps = probe_frames(spec, color=color)
    if tuple(size) != tuple(lens.size):
        raise InputError(spec, f"probe frames are {size[0]}x{size[1]}, the calibration is for "
                               f"{lens.size[0]}x{lens.size[1]} (no silent rescale)")
    det = detector or LightDetector(lens)
    tracker = LightTracker(fps=fps or 30.0) if track else None
    inside = None
    for i, (frame, clipped) in enumerate(frames):
        found = det.detect(frame, clipped)
        if inside is None:
            inside = det._maps["inside"]
        frac = 0.0 if clipped is None else float(np.mean(clipped[inside]))
        yield i, (tracker.update(found) if tracker else found), frac
