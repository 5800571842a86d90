"""The probe as a pipeline stage: radiance-map frames in, the scene's lights out, one frame at a time."""

from __future__ import annotations

import logging

import numpy as np

from ..errors import InputError
from ..lights import parse_lights
from .detect import LightDetector
from .frames import probe_frames
from .track import LightTracker

__all__ = ["ProbeStage"]

log = logging.getLogger("vidcomp")

# a frame with more of its image circle clipped than this is reported: the probe is over-exposed
SATURATED_WARN = 0.5


class ProbeStage:
    """Detect (and track) the lights of a fisheye probe, streaming.

    Parameters
    ----------
    spec : str               image, image sequence, video file, device or stream
    lens : Lens              the probe's calibration (its size must be the frames')
    color : {'srgb', 'linear'}  transfer function of 8-bit frames (float frames are linear)
    gain : float or None     detected intensities times this are in dataset-light units; None: the
                             lens file's ``gain`` (vidcomp calibrate-gain), else 1 (probe units)
    track : bool             keep identities and smooth over frames (:class:`LightTracker`)

    Iterating yields, per probe frame, its lights (a list of DirectionalLight);
    :meth:`detections` yields ``(index, detections, clipped_fraction)``.  The
    frames are read as they are needed, so a live probe drives a live composite.
    """

    def __init__(self, spec, lens, *, color="srgb", gain=None, track=True, detector=None):
        if gain is None:
            gain = lens.gain if lens.gain is not None else 1.0
        if not gain > 0:
            raise InputError("--probe-gain", f"must be positive, got {gain}")
        self.spec, self.lens, self.gain = str(spec), lens, float(gain)
        self._frames, size, self.fps = probe_frames(spec, color=color)
        if tuple(size) != tuple(lens.size):
            raise InputError(spec, f"probe frames are {size[0]}x{size[1]}, the calibration is for "
                                   f"{lens.size[0]}x{lens.size[1]} (no silent rescale)")
        self.frames = None  # unknown until the probe ends
        self.detector = detector or LightDetector(lens)
        self.tracker = LightTracker(fps=self.fps or 30.0) if track else None

    def detections(self):
        """Yield ``(index, detections, clipped_fraction)`` per frame (clipped: share of the image circle)."""
        inside = None
        held = []
        told = False
        for i, (frame, clipped) in enumerate(self._frames):
            found = self.detector.detect(frame, clipped)
            if not told and any(d.saturated and not d.extended for d in found):
                told = True
                log.warning("%s: frame %d has clipped lights: their intensities are estimated from their "
                            "glows (within a few percent for lamps of one size, off by up to 1.7x where "
                            "their sizes differ); for exact intensities shoot exposure brackets and merge "
                            "them with vidcomp hdr-merge", self.spec, i)
            if len(found) > self.detector.max_lights:
                log.warning("%s: frame %d shows more than %d light sources, more than a real scene's radiance "
                            "map does: a damaged frame? The previous frame's lights are kept", self.spec,
                            i, self.detector.max_lights)
                found = held
            held = found
            if inside is None:
                inside = self.detector.inside(*frame.shape[:2])
            frac = 0.0 if clipped is None else float(np.mean(clipped[inside]))
            if frac > SATURATED_WARN:
                log.warning("%s: frame %d is saturated (%.0f%% of the image circle clipped): expose the probe "
                            "darker", self.spec, i, 100 * frac)
            yield i, (self.tracker.update(found) if self.tracker else found), frac
        else:
            if inside is None:
                raise InputError(self.spec, "no probe frames")

    def __iter__(self):
        for i, dets, _ in self.detections():
            yield parse_lights([d.to_json(self.gain) for d in dets], f"{self.spec}: frame {i}")
