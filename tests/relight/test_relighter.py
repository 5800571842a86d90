"""relight() and the Relighter: auto's choice, sub-sampled candidates, the notes on flags."""

import numpy as np
import pytest
from tolerances import AUTO_NEAR_BARYCENTRIC_LEVELS, EXACT_REL

from vidcomp import PointLight, relight
from vidcomp.relight.kernels import NO_DEPTH
from vidcomp.synthetic import AnalyticScene, angles_to_dirs, make_dataset, quarter_sphere_directions


def _between(scene, step, frac=1.0, n=3):
    """Light positions half a step off the grid in both angles."""
    az = np.array([-37.5, 12.5, 42.5])[:n] + step / 2
    el = np.array([22.5, 41.0, 62.5])[:n] + step / 2
    return [PointLight(scene.center + frac * scene.light_radius * d, 1.0) for d in angles_to_dirs(az, el)]


def test_auto_picks_cheap_for_far_and_depth_for_near(phong_scene, phong5):
    far = PointLight(phong5.positions[40], 1.0)
    _, info = relight(phong5, [far], return_info=True)
    assert info.method == "nearest"
    near = _between(phong_scene, 5.0, frac=1 / 3, n=1)[0]
    _, info = relight(phong5, [near], return_info=True)
    assert info.method == "depth" and info.auto_errors["barycentric"] > AUTO_NEAR_BARYCENTRIC_LEVELS


@pytest.mark.parametrize("packed", [False, True])
def test_superposition_subsampled_is_the_full_picture_subsampled(phong10, phong_scene, packed):
    """auto's candidates read only every 4th pixel; those must be the full picture's pixels."""
    import copy

    from vidcomp.relight.lightset import expand_lights, light_set
    from vidcomp.relight.relighter import subsampled
    ds = copy.copy(phong10)
    if packed:
        ds.images = phong10.images.astype(np.float16).view(np.uint16)
    lights = [PointLight(phong_scene.center + phong_scene.light_radius * angles_to_dirs(12.0, 40.0), [1.0, 0.5, 2.0])]
    la = light_set(ds.triangulation, expand_lights(ds.triangulation, lights), 3)   # a grey dataset under an RGB light
    for method in ("nearest", "barycentric"):
        full = subsampled(ds, la, method, 1)
        sub = subsampled(ds, la, method, 4)
        assert np.allclose(sub, full[::4, ::4], rtol=EXACT_REL, atol=EXACT_REL * full.max())


def test_no_depth_note_only_when_inside_the_mask(phong10):
    light = [PointLight(phong10.center + 0.3 * angles_to_dirs(5.0, 30.0), 1.0)]
    for cols, noted in ((slice(0, 2), False), (slice(70, 90), True)):
        ds = make_dataset(AnalyticScene(brdf="phong"), quarter_sphere_directions(10.0))
        assert ds.mask[:, cols].any() == noted  # the columns without depth miss the object, or not
        ds.depth[:, cols] = np.nan
        ds.__dict__.pop("points", None)
        _, info = relight(ds, light, method="depth", return_info=True)
        n = int(np.count_nonzero(info.flags & NO_DEPTH))
        assert n == ds.height * (cols.stop - cols.start)
        assert any(f"{n} pixels have no depth" in s for s in info.notes) == noted, info.notes
