"""The depth method pixel by pixel (``_pixel``): depth_weights of any layout of points."""

import numpy as np
import pytest
from tolerances import DEPTH_WEIGHT_SUM_REL, DEPTH_WEIGHTS_ABS, DEPTH_WEIGHTS_REL, EDGE_TIE_FRACTION

from vidcomp import PointLight
from vidcomp.synthetic import angles_to_dirs


@pytest.mark.slow  # compiles the per-pixel kernel (depth_weights)
def test_depth_weights_of_any_points_array_are_the_images(phong10, phong_scene):
    """depth_weights takes row segments in turns, and the GPU path passes the pixels it leaves to the CPU as
    one (1, n) row: the same points as an image, as one row, on one thread and on all, get the same
    corners and weights (the walk restarts at each segment; pixels on an edge may name the neighbour
    across it, with the same weights to rounding)."""
    import numba

    from vidcomp.relight.kernels import depth_weights
    from vidcomp.relight.lightset import expand_lights, light_set
    lights = [PointLight(phong_scene.center + 0.3 * phong_scene.light_radius * angles_to_dirs(12.0, 40.0), 1.0),
              PointLight(phong10.center + [0.05, -0.1, 0.15], 1.0)]  # a near light and one behind the surface
    la = light_set(phong10.triangulation, expand_lights(phong10.triangulation, lights), 3)
    ref_i, ref_w, _ = depth_weights(phong10.triangulation.geometry, la, phong10.points)
    nl, h, w = ref_i.shape[:3]
    threads = numba.get_num_threads()
    try:
        for nthreads in sorted({1, threads}):
            numba.set_num_threads(nthreads)
            for pts in (phong10.points, phong10.points.reshape(1, -1, 3), phong10.points.reshape(-1, 1, 3)):
                i, wt = (a.reshape(nl, h, w, 3) for a in depth_weights(phong10.triangulation.geometry, la, pts)[:2])
                same = (i == ref_i).all(-1)
                assert same.mean() > EDGE_TIE_FRACTION, (nthreads, pts.shape)
                assert np.allclose(wt[same], ref_w[same], rtol=DEPTH_WEIGHTS_REL, atol=DEPTH_WEIGHTS_ABS * ref_w.max()), (nthreads, pts.shape)
                assert np.allclose(wt.sum(-1), ref_w.sum(-1), rtol=DEPTH_WEIGHT_SUM_REL, atol=DEPTH_WEIGHTS_ABS * ref_w.max())
    finally:
        numba.set_num_threads(threads)
