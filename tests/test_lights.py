"""Lighting files (docs/formats.md section 3): parsing and the ranges lights must lie in."""

import pytest

from vidcomp import InputError, parse_lights
from vidcomp.lights import MAX_INTENSITY


@pytest.mark.parametrize("intensity", [1e20, [1.0, 2e7, 1.0], -1.0, float("inf")])
def test_intensity_outside_its_range_is_refused(intensity):
    """A light of intensity 1e20 would overflow the relit images and the shadow ratio in float32."""
    with pytest.raises(InputError, match=r"lights\[0\]: 'intensity' must be finite, non-negative and at most 1e\+06"):
        parse_lights([{"type": "point", "position": [0, 0, 1], "intensity": intensity}], "lights[0]")


def test_intensity_at_the_limit_is_accepted():
    (light,) = parse_lights([{"type": "directional", "direction": [0, 0, 1], "intensity": MAX_INTENSITY}])
    assert light.intensity[0] == MAX_INTENSITY


def test_numbers_beyond_float64_are_refused_not_overflowed():
    """JSON integers have no size limit: 10**400 is not a finite number (it raised OverflowError)."""
    with pytest.raises(InputError, match="'position' must be a list of 3 numbers"):
        parse_lights([{"type": "point", "position": [10 ** 400, 0, 1]}], "lights[0]")
    with pytest.raises(InputError, match="'intensity' must be finite"):
        parse_lights([{"type": "point", "position": [0, 0, 1], "intensity": 10 ** 400}], "lights[0]")
