"""Spherical Delaunay triangulation of the dataset's light positions.

The lights sample part of a sphere around the object (an open quarter sphere
with holes, typically).  Their directions from the sphere's centre are
triangulated on the sphere (the convex hull of unit vectors is the spherical
Delaunay triangulation); hull facets that do not lie on the sampled surface
(the "lid" over the open side, the patches over holes) are recognised by their
circumradius and removed.  A direction is located by a cube-map seed and a
walk over triangle neighbours; a direction outside the sampled region is
projected onto the nearest boundary edge and flagged, never extrapolated.

Barycentric coordinates are those of the ray from the centre through the
*flat* triangle whose corners are the light positions (the paper's
"triangulated surface of dataset lights"): for a direction ``q``,
``w = M^-1 q / sum(M^-1 q)`` with ``M = [L_a - C, L_b - C, L_c - C]``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

from .kernels import OUTSIDE, Boundary, Geometry, cell_candidates, cell_index_many, locate_many

__all__ = ["LightTriangulation", "triangulate_lights", "tangent_basis", "OUTSIDE"]


@dataclass(frozen=True)
class LightTriangulation:
    """Triangulated light surface: the kernels' :class:`Geometry` and the angular sampling step.

    The geometry's fields read through (``tri.rel``, ``tri.tris``, ...):

    center : (3,) float64, metres         sphere centre (the object's centre)
    radius : float, metres
    rel : (N, 3) float64                  light positions minus ``center``
    dirs : (N, 3) float64                 unit directions of ``rel``
    tris : (T, 3) int32                   vertex indices, counter-clockwise seen from outside
    minv : (T, 3, 3) float64              inverse of ``[rel_a, rel_b, rel_c]`` (columns)
    normal : (T, 3) float64, offset : (T,) plane of each flat triangle: ``normal . x = offset``
    nbr : (T, 3) int32                    triangle across the edge opposite each vertex, -1 at the boundary
    seed : (6 * n * n,) int32             cube-map cell -> a triangle at or near it
    cube_n : int
    boundary : Boundary                   the region's boundary edges and, per cube-map cell, the edges
                                          nearest to it and how far it lies outside (:func:`_boundary_tables`)

    Attributes
    ----------
    geometry : Geometry                   all of the above, as the kernels take it
    spacing : float, radians              median edge length (the angular sampling step)
    """
    geometry: Geometry
    spacing: float

    def __getattr__(self, name):
        if name == "geometry":  # not set yet (copying, unpickling): no recursion
            raise AttributeError(name)
        try:
            return getattr(self.geometry, name)
        except AttributeError:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}") from None

    def locate(self, q):
        """Locate directions.

        Parameters
        ----------
        q : (M, 3) float, directions from the centre (need not be unit)

        Returns
        -------
        idx : (M, 3) int32 vertex indices;  w : (M, 3) float64 barycentric
        weights (sum 1, >= 0);  flags : (M,) uint8, :data:`OUTSIDE` where projected.
        """
        q = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float64)
        return locate_many(q, self.geometry)

    def boundary_edges(self):
        """(B, 2) vertex indices of edges with a triangle on one side only."""
        t, i = np.nonzero(self.nbr < 0)
        return np.stack([self.tris[t, (i + 1) % 3], self.tris[t, (i + 2) % 3]], axis=1)

    def renumbered(self, order, positions) -> "LightTriangulation":
        """The same facets over other images: corner ``i`` becomes light ``order[i]`` at ``positions[order[i]]``.

        The background dataset is relit through the object's triangulation
        this way (its lights matched to the object's), so that the two
        interpolate alike and their ratio has no seams where two
        triangulations would differ.  The facets' planes stay the object's.
        """
        rel = np.asarray(positions, np.float64) - self.center
        geo = self.geometry._replace(tris=np.ascontiguousarray(np.asarray(order)[self.tris].astype(np.int32)),
                                     rel=rel, dirs=rel / np.linalg.norm(rel, axis=1, keepdims=True))
        return dataclasses.replace(self, geometry=geo)


def tangent_basis(q):
    """Two unit vectors spanning the tangent plane at unit direction ``q``: (e1, e2), right-handed with ``q``."""
    e1 = np.cross(q, (1.0, 0.0, 0.0) if abs(q[0]) < 0.9 else (0.0, 1.0, 0.0))
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(q, e1)


def triangulate_lights(positions, center, radius, *, max_circumradius_factor: float = 2.5):
    """Triangulate light positions on their sphere.

    Parameters
    ----------
    positions : (N, 3) float, metres, N >= 3
    center : (3,) float, metres; radius : float, metres
    max_circumradius_factor : float
        Hull facets whose angular circumradius exceeds this multiple of the
        median are not on the sampled surface (the open side, holes) and are
        removed.  2.5 keeps every triangle of a regular or jittered grid
        (circumradii within ~1.5x of each other) and drops a hole of two
        missing samples and more.

    Raises
    ------
    ValueError
        When the positions do not span a surface (all on one great circle, a
        light at the centre).
    """
    positions = np.asarray(positions, dtype=np.float64)
    center = np.asarray(center, dtype=np.float64)
    rel = positions - center
    norms = np.linalg.norm(rel, axis=1)
    if np.any(norms < 1e-9 * max(radius, 1e-9)):
        raise ValueError("a light position coincides with the light-surface centre")
    dirs = rel / norms[:, None]
    n = len(dirs)
    if n < 3:
        raise ValueError(f"at least 3 lights are needed, got {n}")
    tris = _hull_triangles(dirs)
    tris = _orient(tris, dirs)
    det = np.linalg.det(rel[tris].transpose(0, 2, 1))
    tris = tris[np.abs(det) > 1e-12 * np.max(norms) ** 3]
    if len(tris) == 0:
        raise ValueError("the light positions are degenerate (all on one great circle)")
    # circumradius of each facet on the unit sphere: arccos(plane offset)
    a, b, c = dirs[tris[:, 0]], dirs[tris[:, 1]], dirs[tris[:, 2]]
    nrm = np.cross(b - a, c - a)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    off = np.einsum("ij,ij->i", nrm, a)
    circ = np.arccos(np.clip(off, -1.0, 1.0))
    if len(tris) > 1:
        ok = off > 1e-9
        ref = np.median(circ[ok]) if np.any(ok) else np.min(circ)
        keep = ok & (circ <= max_circumradius_factor * ref + 1e-12)
        if not np.any(keep):
            keep = circ == np.min(circ)
        tris = tris[keep]
    tris = np.ascontiguousarray(tris, dtype=np.int32)

    m = rel[tris].transpose(0, 2, 1)  # columns are the corners
    minv = np.ascontiguousarray(np.linalg.inv(m))
    pa, pb, pc = rel[tris[:, 0]], rel[tris[:, 1]], rel[tris[:, 2]]
    normal = np.cross(pb - pa, pc - pa)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    offset = np.einsum("ij,ij->i", normal, pa)
    flip = offset < 0
    normal[flip] *= -1
    offset[flip] *= -1
    nbr = _neighbours(tris)

    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    edge_ang = np.arccos(np.clip(np.einsum("ij,ij->i", dirs[edges[:, 0]], dirs[edges[:, 1]]), -1, 1))
    spacing = float(np.median(edge_ang))
    cube_n = int(np.clip(math.ceil((math.pi / 2) / max(spacing / 2, 1e-4)), 8, 256))
    seed = _build_seeds(dirs, tris, minv, cube_n)
    boundary = _boundary_tables(rel, dirs, tris, minv, nbr, offset, float(radius), cube_n)
    return LightTriangulation(Geometry(center, float(radius), rel, dirs, tris, minv, np.ascontiguousarray(normal),
                                       np.ascontiguousarray(offset), nbr, seed, cube_n, boundary), spacing)


def _hull_triangles(dirs):
    if len(dirs) >= 4:
        try:
            return ConvexHull(dirs).simplices.astype(np.int64)
        except QhullError:
            pass  # flat set (e.g. lights on one small circle): triangulate in a tangent plane
    mean = dirs.mean(axis=0)
    if np.linalg.norm(mean) < 1e-9:
        raise ValueError("the light positions are degenerate (all on one great circle)")
    mean /= np.linalg.norm(mean)
    if np.min(dirs @ mean) <= 1e-6:
        raise ValueError("the light positions are degenerate (all on one great circle)")
    # gnomonic projection keeps great circles straight, so planar Delaunay is spherical here
    e1, e2 = tangent_basis(mean)
    proj = dirs / (dirs @ mean)[:, None]
    xy = np.stack([proj @ e1, proj @ e2], axis=1)
    if len(dirs) == 3:
        return np.array([[0, 1, 2]])
    try:
        return Delaunay(xy).simplices.astype(np.int64)
    except QhullError:
        raise ValueError("the light positions are degenerate (all on one great circle)") from None


def _orient(tris, dirs):
    a, b, c = dirs[tris[:, 0]], dirs[tris[:, 1]], dirs[tris[:, 2]]
    s = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c)
    tris = tris.copy()
    tris[s < 0] = tris[s < 0][:, [0, 2, 1]]
    return tris


def _neighbours(tris):
    nbr = np.full(tris.shape, -1, dtype=np.int32)
    owner = {}
    for t, (a, b, c) in enumerate(tris.tolist()):
        for slot, (u, v) in enumerate(((b, c), (c, a), (a, b))):
            key = (u, v) if u < v else (v, u)
            if key in owner:
                t2, s2 = owner.pop(key)
                nbr[t, slot] = t2
                nbr[t2, s2] = t
            else:
                owner[key] = (t, slot)
    return nbr


def _cube_cell_centres(n, fu=0.5, fv=0.5):
    """A unit direction in each cube-map cell, at fractions (fu, fv) across it: (0.5, 0.5) is its
    centre, 0 and 1 its corners.  Face by face, as :func:`_build_seeds` lays them out."""
    u, v = np.meshgrid((np.arange(n) + fu) / n * 2 - 1, (np.arange(n) + fv) / n * 2 - 1, indexing="ij")
    u, v = u.ravel(), v.ravel()
    one = np.ones_like(u)
    faces = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            d = np.empty((u.size, 3))
            d[:, axis] = sign * one
            d[:, (axis + 1) % 3] = u
            d[:, (axis + 2) % 3] = v
            faces.append(d)
    d = np.concatenate(faces)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _build_seeds(dirs, tris, minv, n):
    """For each cube-map cell, a triangle containing its centre, else the nearest one."""
    centres = _cube_cell_centres(n)
    cent = dirs[tris].mean(axis=1)
    cent /= np.linalg.norm(cent, axis=1, keepdims=True)
    k = min(8, len(tris))
    _, cand = cKDTree(cent).query(centres, k=k)
    cand = cand.reshape(len(centres), k)
    seed = cand[:, 0].astype(np.int32)
    w = np.einsum("tij,tj->ti", minv[cand.reshape(-1)], np.repeat(centres, k, axis=0)).reshape(len(centres), k, 3)
    inside = np.all(w >= -1e-12, axis=2)
    has = inside.any(axis=1)
    first = np.argmax(inside, axis=1)
    seed[has] = cand[has, first[has]]
    # cells are laid out face by face exactly as the kernels' cell_index computes them
    order = cell_index_many(centres, n)
    out = np.empty(len(centres), np.int32)
    out[order] = seed
    return out


def _cube_cell_radii(n):
    """Angular radius of each cube-map cell (the largest angle from its centre to a corner), in the
    order of :func:`_cube_cell_centres`."""
    centres = _cube_cell_centres(n)
    rho = np.zeros(len(centres))
    for fu in (0.0, 1.0):
        for fv in (0.0, 1.0):
            corner = _cube_cell_centres(n, fu, fv)
            rho = np.maximum(rho, np.arccos(np.clip(np.einsum("ij,ij->i", corner, centres), -1.0, 1.0)))
    return rho



def _boundary_tables(rel, dirs, tris, minv, nbr, offset, radius, n):
    """What the kernels' projection onto the boundary and the ray walk's outside shortcut read.

    Returns a :class:`Boundary` ``(edges, cstart, cedge, cm2, frame)``:

    - ``bnd`` (B, 2) int32: each boundary edge as (triangle, slot of the opposite corner);
    - ``cstart`` (C + 1,), ``cedge``: for cube-map cell ``c``, ``cedge[cstart[c]:cstart[c + 1]]``
      are the boundary edges its directions can be nearest to;
    - ``cm2`` (C,) float64: a ray from a surface point ``m`` (relative to the centre) whose sphere
      point falls in cell ``c`` surely meets no facet when ``|m|^2 < cm2[c]`` (-1: never);
    - ``frame`` (B, 5, 3) float64: each edge's unit ends a, b, the unit normal n of their great
      circle, ``n x a`` and ``b x n`` (a direction c lies in the arc's wedge when both dot c >= 0).

    Why ``cm2`` is safe: a facet point X hit by the ray has a direction in the
    region, and X and the sphere point q lie on one line whose distance p from
    the centre is at most ``|m|``.  When ``|m| < R1`` (R1 the smaller of the
    facets' least distance from the centre and the sphere radius; R2 the
    larger of the lights' greatest distance and the radius), X and q lie beyond
    the line's nearest point, so the angle between them is at most
    ``acos(p / R2) - acos(p / R1)``, which grows with p.  A cell whose every
    direction lies farther than that from the region cannot see a hit.
    """
    bt, bs = np.nonzero(nbr < 0)
    bnd = np.ascontiguousarray(np.stack([bt, bs], axis=1).astype(np.int32))
    ncell = 6 * n * n
    if len(bnd) == 0:
        return Boundary(bnd, np.zeros(ncell + 1, np.int32), np.zeros(0, np.int32), np.full(ncell, -1.0),
                        np.zeros((0, 5, 3)))
    centres = _cube_cell_centres(n)
    rho = _cube_cell_radii(n)
    ea = np.ascontiguousarray(dirs[tris[bt, (bs + 1) % 3]])
    eb = np.ascontiguousarray(dirs[tris[bt, (bs + 2) % 3]])
    nrm = np.cross(ea, eb)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    frame = np.ascontiguousarray(np.stack([ea, eb, nrm, np.cross(nrm, ea), np.cross(eb, nrm)], axis=1))
    counts = np.zeros(ncell, np.int64)
    dist = cell_candidates(centres, rho, frame, True, counts, counts)
    start = np.concatenate([[0], np.cumsum(counts)])
    edges = np.empty(start[-1], np.int64)
    cell_candidates(centres, rho, frame, False, start, edges)

    # which centres lie in the region: test the triangles whose centroid is near enough to contain them
    cent = dirs[tris].mean(axis=1)
    cent /= np.linalg.norm(cent, axis=1, keepdims=True)
    reach = np.max(np.linalg.norm(dirs[tris] - cent[:, None, :], axis=2))
    inside = np.zeros(ncell, bool)
    far = dist > rho  # only cells clear of the boundary can be surely outside
    cells = np.nonzero(far)[0]
    near = cKDTree(cent).query_ball_point(centres[cells], reach * (1 + 1e-9))
    lens = np.fromiter(map(len, near), np.int64, len(near))
    pair_t = np.fromiter(itertools.chain.from_iterable(near), np.int64, int(lens.sum()))
    pair_c = np.repeat(cells, lens)
    hit = np.all(np.einsum("pij,pj->pi", minv[pair_t], centres[pair_c]) >= 0.0, axis=1)
    inside[pair_c[hit]] = True
    margin = np.where(far & ~inside, dist - rho - 1e-9, -1.0)

    r1 = min(float(np.min(offset)), radius)
    r2 = max(float(np.max(np.linalg.norm(rel, axis=1))), radius)
    lo, hi = np.zeros(ncell), np.full(ncell, r1)
    for _ in range(60):  # the largest |m| whose bound acos(m / r2) - acos(m / r1) stays below the margin
        mid = (lo + hi) / 2
        ok = np.arccos(mid / r2) - np.arccos(mid / r1) < margin
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    cm2 = np.where(margin > 0.0, (lo * (1 - 1e-9)) ** 2, -1.0)

    order = cell_index_many(centres, n)  # cells are laid out as the kernels' cell_index computes them
    cstart = np.zeros(ncell + 1, np.int64)
    cstart[1:][order] = counts
    cstart = np.cumsum(cstart)
    cedge = edges[np.argsort(order[np.repeat(np.arange(ncell), counts)], kind="stable")].astype(np.int32)
    out_cm2 = np.empty(ncell)
    out_cm2[order] = cm2
    return Boundary(bnd, cstart.astype(np.int32), cedge, out_cm2, frame)


