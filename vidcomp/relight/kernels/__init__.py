"""The compiled kernels (numba), one module per job, behind this small public face.

=================  ============================================================
``_store``         reading stored values: float32, float16 bits, 8-bit codes
``_superpose``     weighted sums of dataset images (the fixed-distance methods)
``_sphere``        locating directions and rays on the triangulated light surface
``_pixel``         the depth method at one pixel: light weight, ray test, walk
``_rows``          the depth method over rows: vectorised runs, threads, bands
``_flags``         the depth method's per-pixel flags, and counting them
``_compile``       :func:`jit` (a cache that sees every module here), intrinsics
``_types``         the structures the kernels take (:class:`Geometry`, ...)
=================  ============================================================

Outputs are float32, linear.  Geometry is float64 (lights at 1e6 m and at
1e-3 m from a surface point must both stay finite and accurate), except the
row kernel's test of a held facet, in float32 to fill twice the vector
lanes: it is affine in the surface point and scales with the light's
distance, so float32 keeps ~1e-7 relative precision at any distance a
float32 output can show, and a pixel it does not hold (within rounding of
an edge, clamped, outside) goes to the float64 walk.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._compile import package_stamp
from ._flags import CLAMPED, MISSED, NO_DEPTH, OUTSIDE, flag_counts
from ._pixel import depth_weights_kernel, ray_planes
from ._rows import BAND_BYTES, depth_relight
from ._sphere import cell_candidates, cell_index_many, locate_many
from ._store import F16_TABLE, HARDWARE_F16, store
from ._superpose import superpose, superpose_sub
from ._superpose import COMPILED as SUPERPOSE_COMPILED
from ._types import Boundary, Geometry, LightSet, Store

__all__ = ["SUPERPOSE_COMPILED", "superpose", "superpose_sub", "depth_relight", "depth_weights", "flag_counts", "ray_planes",
           "locate_many", "cell_candidates", "cell_index_many", "store", "package_stamp",
           "Geometry", "Boundary", "LightSet", "Store", "OUTSIDE", "NO_DEPTH", "CLAMPED", "MISSED",
           "F16_TABLE", "HARDWARE_F16", "BAND_BYTES"]


def depth_weights(geo, lights, pts):
    """The depth method's corners and weights at every point, pixel by pixel.

    Parameters
    ----------
    geo : Geometry;  lights : LightSet
    pts : (H, W, 3) float32, metres, NaN where there is no surface; any layout of points, e.g. (1, n, 3)

    Returns
    -------
    idx : (L, H, W, 3) int32;  w : (L, H, W, 3) float32 (the weights :func:`depth_relight` applies);
    flags : (H, W) uint8
    """
    pts = np.ascontiguousarray(pts, dtype=np.float32)
    h, w = pts.shape[:2]
    nl = len(lights.kinds)
    idx = np.empty((nl, h, w, 3), np.int32)
    wts = np.empty((nl, h, w, 3), np.float32)
    flags = np.zeros((h, w), np.uint8)
    depth_weights_kernel(pts, geo, lights, ray_planes(geo, lights), idx, wts, flags, nb.get_num_threads(),
                         np.zeros(1, np.int64))
    return idx, wts, flags
