"""The structures the kernels take: the triangulated light surface, the lights, a stack of images.

Each is a ``NamedTuple`` of arrays, which numba passes as one typed value;
the kernels read fields by name.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Boundary", "Geometry", "LightSet", "Store"]


class Boundary(NamedTuple):
    """The sampled region's boundary, for projecting directions that fall outside it.

    edges : (B, 2) int32     each boundary edge as (triangle, slot of the corner opposite it)
    cstart : (C + 1,) int32  for cube-map cell ``c``, ``cedge[cstart[c]:cstart[c + 1]]`` are the
    cedge : (E,) int32       boundary edges its directions can be nearest to
    cm2 : (C,) float64       a ray from a surface point ``m`` (relative to the centre) whose sphere
                             point falls in cell ``c`` surely meets no facet when ``|m|^2 < cm2[c]``
                             (-1: never); metres squared
    frame : (B, 5, 3) float64  each edge's unit ends a, b, the unit normal n of their great circle,
                             ``n x a`` and ``b x n`` (a direction c lies in the arc's wedge when both
                             dot c >= 0)
    """
    edges: np.ndarray
    cstart: np.ndarray
    cedge: np.ndarray
    cm2: np.ndarray
    frame: np.ndarray


class Geometry(NamedTuple):
    """The triangulated light surface (see :class:`vidcomp.relight.triangulation.LightTriangulation`).

    center : (3,) float64, metres   the light sphere's centre (the object's)
    radius : float, metres          the light sphere's radius
    rel : (N, 3) float64, metres    light positions minus ``center``
    dirs : (N, 3) float64           unit directions of ``rel``
    tris : (T, 3) int32             corner (light) indices, counter-clockwise seen from outside
    minv : (T, 3, 3) float64        inverse of ``[rel_a, rel_b, rel_c]`` (columns)
    normal : (T, 3) float64         unit normal of each flat facet ...
    offset : (T,) float64, metres   ... and its offset: the facet's plane is ``normal . x = offset``
    nbr : (T, 3) int32              the triangle across the edge opposite each corner, -1 at the boundary
    seed : (6 n^2,) int32           cube-map cell -> a triangle at or near it
    cube_n : int                    cells per cube-face side (n)
    boundary : Boundary
    """
    center: np.ndarray
    radius: float
    rel: np.ndarray
    dirs: np.ndarray
    tris: np.ndarray
    minv: np.ndarray
    normal: np.ndarray
    offset: np.ndarray
    nbr: np.ndarray
    seed: np.ndarray
    cube_n: int
    boundary: Boundary


class LightSet(NamedTuple):
    """Point and directional lights as arrays, with their fixed-distance weights.

    kinds : (L,) int64            0 point light, 1 directional light
    vec : (L, 3) float64          point: position minus the sphere's centre, metres;
                                  directional: unit direction towards the light
    nrm : (L, 3) float64          emission normal of a Lambertian emitter (area-light samples); 0: isotropic
    rd : (L,) float64, metres     the fixed-distance radius along the light's direction (the interpolated
                                  distance of the surface there; directional lights divide by its square)
    inten : (L, C) float32        intensity per output channel, relative to one dataset light
    q : (L, 3) float64            direction from the centre that the fixed-distance methods locate
    dist : (L,) float64, metres   distance from the centre (point lights; at least ``dmin``), else 1
    fb_idx : (L, 3) int32         fixed-distance corners: the triangle ``q`` falls in ...
    fb_w : (L, 3) float64         ... and their weights, each corner's inverse square included
                                  (pixels without depth use these)
    outside : (L,) bool           ``q`` lies outside the sampled region (projected onto its edge)
    dmin : float, metres          a light nearer a surface point than this counts as this far
    """
    kinds: np.ndarray
    vec: np.ndarray
    nrm: np.ndarray
    rd: np.ndarray
    inten: np.ndarray
    q: np.ndarray
    dist: np.ndarray
    fb_idx: np.ndarray
    fb_w: np.ndarray
    outside: np.ndarray
    dmin: float

    def select(self, li: int) -> "LightSet":
        """The set holding light ``li`` alone."""
        return LightSet(*(f[li:li + 1] for f in self[:-1]), self.dmin)


class Store(NamedTuple):
    """A stack of images as the kernels read it (:func:`vidcomp.relight.kernels.store`).

    arr : (N, H, W, C) float32, uint16 (float16 bits) or uint8 (codes of an 8-bit store)
    table : decode table: (65536,) float32 for float16 bits without hardware conversion,
            (N, 256) float32 per image for 8-bit codes, else unused
    flat : (N H W C,) the same values, flat (the depth kernel's contiguous runs)
    """
    arr: np.ndarray
    table: np.ndarray
    flat: np.ndarray
