"""The sRGB transfer functions (IEC 61966-2-1)."""

import numpy as np
from tolerances import SRGB_LINEAR_SEGMENT_ABS, SRGB_REFERENCE_ABS, SRGB_ROUND_TRIP_ABS, SRGB_ROUND_TRIP_REL

from vidcomp.colour import eotf_inverse_sRGB, eotf_sRGB


def test_srgb_known_values_and_round_trip():
    # IEC 61966-2-1: 0.5 encoded is 0.2140 linear; the linear segment below 0.04045
    assert abs(float(eotf_sRGB(0.5)) - 0.21404) < SRGB_REFERENCE_ABS
    assert abs(float(eotf_sRGB(0.04)) - 0.04 / 12.92) < SRGB_LINEAR_SEGMENT_ABS
    x = np.linspace(0, 4, 1001, dtype=np.float32)  # HDR above 1 survives
    assert np.allclose(eotf_sRGB(eotf_inverse_sRGB(x)), x, rtol=SRGB_ROUND_TRIP_REL, atol=SRGB_ROUND_TRIP_ABS)
