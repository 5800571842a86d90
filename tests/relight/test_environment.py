"""Environment lighting: one bright spot in the radiance map is one light in that direction."""

import numpy as np
from tolerances import (
    ENVIRONMENT_SPOT_REL,
    ENVIRONMENT_SUM_ABS,
    ENVIRONMENT_SUM_REL,
    SUPERPOSITION_ABS,
    SUPERPOSITION_REL,
)

from vidcomp import DirectionalLight, EnvironmentLight, relight
from vidcomp.io import write_image
from vidcomp.probe import save_lens
from vidcomp.probe.synthetic import fisheye_lens, render_probe
from vidcomp.synthetic import angles_to_dirs

R_UP = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])


def test_spot_in_the_map_is_a_directional_light(phong10, tmp_path):
    lens = fisheye_lens(size=256)
    lens.R = R_UP
    save_lens(tmp_path / "lens.yaml", lens)
    d = angles_to_dirs(17.0, 38.0)
    write_image(tmp_path / "env.exr", render_probe(lens, [(R_UP.T @ d, 1.5)], ambient=0.0, noise=0.0),
                pixel_format="float")
    env = EnvironmentLight(tmp_path / "env.exr", tmp_path / "lens.yaml", np.array([1.0]))
    got, info = relight(phong10, [env], return_info=True)
    ref = relight(phong10, [DirectionalLight(d, 1.5)], method="barycentric")
    assert got.shape[2] == 3
    # the lobe (0.8 deg) and the block reduction (5 deg blocks) blur the direction within a 10 deg triangle
    assert np.abs(got[..., 0] - ref[..., 0]).mean() < ENVIRONMENT_SPOT_REL * ref.mean()
    twice = relight(phong10, [EnvironmentLight(env.image, env.calib, np.array([2.0]))])
    assert np.allclose(twice, 2 * got, rtol=SUPERPOSITION_REL, atol=SUPERPOSITION_ABS)
    both = relight(phong10, [env, DirectionalLight(d, 1.0)], method="barycentric")
    assert np.allclose(both, got + ref / 1.5, rtol=ENVIRONMENT_SUM_REL, atol=ENVIRONMENT_SUM_ABS)
