"""The fisheye radiance-map stage (paper section 3.3): lens models, light detection, tracking, calibration.

===============  ==========================================================
``lens``         Kannala-Brandt and Mei lens models, their YAML files
``frames``       probe frames as linear float with their clipped pixels
``detect``       lights in one frame (:class:`LightDetector`)
``track``        identities and smoothing over frames (:class:`LightTracker`)
``stage``        the probe as a streaming pipeline stage (:class:`ProbeStage`)
``calibrate``    checkerboard calibration, orientation from known lights
===============  ==========================================================
"""

from .lens import Lens, load_lens, save_lens
from .stage import ProbeStage

__all__ = ["Lens", "load_lens", "save_lens", "ProbeStage"]
