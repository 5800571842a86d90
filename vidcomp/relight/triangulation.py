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

import itertools
import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

__all__ = ["LightTriangulation", "triangulate_lights", "locate", "OUTSIDE"]

OUTSIDE = 1  # flag: the direction lies outside the sampled region and was projected onto it


@dataclass
class LightTriangulation:
    """Triangulated light surface.

    Attributes
    ----------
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
    spacing : float, radians              median edge length (the angular sampling step)
    boundary : tuple, see :func:`_boundary_tables`: the region's boundary edges and, per cube-map
                                          cell, the edges nearest to it and how far it lies outside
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
    spacing: float
    boundary: tuple

    @property
    def arrays(self):
        """The arrays :func:`locate` takes, in its order."""
        return self.minv, self.nbr, self.tris, self.dirs, self.seed, self.cube_n, self.boundary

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
        return _locate_many(q, *self.arrays)

    def boundary_edges(self):
        """(B, 2) vertex indices of edges with a triangle on one side only."""
        t, i = np.nonzero(self.nbr < 0)
        return np.stack([self.tris[t, (i + 1) % 3], self.tris[t, (i + 2) % 3]], axis=1)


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
    return LightTriangulation(center, float(radius), rel, dirs, tris, minv, np.ascontiguousarray(normal),
                              np.ascontiguousarray(offset), nbr, seed, cube_n, spacing, boundary)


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
    e1 = np.cross(mean, [1.0, 0, 0] if abs(mean[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(mean, e1)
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
    # cells are laid out face by face exactly as _cell_index computes them
    order = _cell_index_many(centres, n)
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


@nb.njit(cache=True)
def _cell_candidates(centres, rho, frame, count_only, start, out):
    """Per cell, the boundary edges that can hold the nearest boundary point of a direction in the cell.

    A direction within ``rho`` of the centre is within ``rho`` of the centre's
    distances to every edge, so its nearest edge is among those no farther
    from the centre than the nearest plus ``2 rho``.  Returns the centres'
    distances to the boundary (radians).
    """
    nc, ne = centres.shape[0], frame.shape[0]
    dist = np.empty(nc)
    for c in range(nc):
        x0, x1, x2 = centres[c, 0], centres[c, 1], centres[c, 2]
        best = -2.0
        for e in range(ne):
            best = max(best, _frame_cos(x0, x1, x2, frame, e))
        dist[c] = math.acos(min(1.0, best))
        limit = math.cos(min(math.pi, dist[c] + 2.0 * rho[c] + 1e-9))
        k = 0
        for e in range(ne):
            if _frame_cos(x0, x1, x2, frame, e) >= limit:
                if not count_only:
                    out[start[c] + k] = e
                k += 1
        if count_only:
            out[c] = k
    return dist


def _boundary_tables(rel, dirs, tris, minv, nbr, offset, radius, n):
    """What :func:`_project_nearest` and the outside shortcut of :func:`locate_ray` read.

    Returns ``(bnd, cstart, cedge, cm2, frame)``:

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
        return (bnd, np.zeros(ncell + 1, np.int32), np.zeros(0, np.int32), np.full(ncell, -1.0),
                np.zeros((0, 5, 3)))
    centres = _cube_cell_centres(n)
    rho = _cube_cell_radii(n)
    ea = np.ascontiguousarray(dirs[tris[bt, (bs + 1) % 3]])
    eb = np.ascontiguousarray(dirs[tris[bt, (bs + 2) % 3]])
    nrm = np.cross(ea, eb)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    frame = np.ascontiguousarray(np.stack([ea, eb, nrm, np.cross(nrm, ea), np.cross(eb, nrm)], axis=1))
    counts = np.zeros(ncell, np.int64)
    dist = _cell_candidates(centres, rho, frame, True, counts, counts)
    start = np.concatenate([[0], np.cumsum(counts)])
    edges = np.empty(start[-1], np.int64)
    _cell_candidates(centres, rho, frame, False, start, edges)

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

    order = _cell_index_many(centres, n)  # cells are laid out as _cell_index computes them
    cstart = np.zeros(ncell + 1, np.int64)
    cstart[1:][order] = counts
    cstart = np.cumsum(cstart)
    cedge = edges[np.argsort(order[np.repeat(np.arange(ncell), counts)], kind="stable")].astype(np.int32)
    out_cm2 = np.empty(ncell)
    out_cm2[order] = cm2
    return bnd, cstart.astype(np.int32), cedge, out_cm2, frame


@nb.njit(cache=True, inline="always")
def _cell_index(x, y, z, n):
    ax, ay, az = abs(x), abs(y), abs(z)
    if ax >= ay and ax >= az:
        face, m, a, b = (0 if x >= 0 else 1), ax, y, z
    elif ay >= az:
        face, m, a, b = (2 if y >= 0 else 3), ay, z, x
    else:
        face, m, a, b = (4 if z >= 0 else 5), az, x, y
    if m <= 0.0:
        return 0
    i = int((a / m + 1.0) * 0.5 * n)
    j = int((b / m + 1.0) * 0.5 * n)
    i = min(max(i, 0), n - 1)
    j = min(max(j, 0), n - 1)
    return (face * n + i) * n + j


@nb.njit(cache=True)
def _cell_index_many(d, n):
    out = np.empty(d.shape[0], np.int64)
    for k in range(d.shape[0]):
        out[k] = _cell_index(d[k, 0], d[k, 1], d[k, 2], n)
    return out


@nb.njit(cache=True, inline="always")
def _weakest(w0, w1, w2):
    """Slot of the most negative weight: the edge a walk leaves through."""
    if w1 < w0 and w1 <= w2:
        return 1
    if w2 < w0 and w2 < w1:
        return 2
    return 0


@nb.njit(cache=True, inline="always")
def _project_edge(q0, q1, q2, a0, a1, a2, b0, b1, b2):
    """Closest point of the great-circle arc a-b to q: coefficients (s, t) of a and b.

    Written with selects, no branches, so that the outside runs' loop over
    many q vectorises (the arc's terms are loop-invariant there and hoisted).
    """
    aa = a0 * a0 + a1 * a1 + a2 * a2
    bb = b0 * b0 + b1 * b1 + b2 * b2
    ab = a0 * b0 + a1 * b1 + a2 * b2
    qa = q0 * a0 + q1 * a1 + q2 * a2
    qb = q0 * b0 + q1 * b1 + q2 * b2
    det = aa * bb - ab * ab
    flat = det <= 1e-300  # a degenerate arc: its end a (no division by zero: det > 0 implies aa, bb > 0)
    ds, ra, rb = (1.0, 1.0, 1.0) if flat else (det, math.sqrt(aa), math.sqrt(bb))
    s = (qa * bb - qb * ab) / ds
    t = (qb * aa - qa * ab) / ds
    end = (s < 0.0) | (t < 0.0)  # the nearest point is an end of the arc
    at_a = flat | (end & (qa / ra >= qb / rb))
    return (1.0 if at_a else (0.0 if end else s)), (0.0 if at_a else (1.0 if end else t))


@nb.njit(cache=True)
def locate(q0, q1, q2, minv, nbr, tris, dirs, seed, cube_n, boundary):
    """Locate direction q in the triangulation.

    Returns ``(t, w0, w1, w2, flag)``: triangle, barycentric weights of its
    corners (>= 0, sum 1) and :data:`OUTSIDE` when q lay outside the sampled
    region and was projected onto the nearest point of its boundary.
    """
    cell = _cell_index(q0, q1, q2, cube_n)
    t = seed[cell]
    w0 = w1 = w2 = 0.0
    for _ in range(4 * tris.shape[0] + 8 if tris.shape[0] < 64 else 256):
        w0 = minv[t, 0, 0] * q0 + minv[t, 0, 1] * q1 + minv[t, 0, 2] * q2
        w1 = minv[t, 1, 0] * q0 + minv[t, 1, 1] * q1 + minv[t, 1, 2] * q2
        w2 = minv[t, 2, 0] * q0 + minv[t, 2, 1] * q1 + minv[t, 2, 2] * q2
        s = w0 + w1 + w2
        tol = -1e-12 * (abs(w0) + abs(w1) + abs(w2))
        if s > 0.0 and w0 >= tol and w1 >= tol and w2 >= tol:
            w0 = max(w0, 0.0)
            w1 = max(w1, 0.0)
            w2 = max(w2, 0.0)
            s = w0 + w1 + w2
            return t, w0 / s, w1 / s, w2 / s, 0
        # leave through the edge opposite the most negative weight
        slot = _weakest(w0, w1, w2)
        nxt = nbr[t, slot]
        if nxt < 0:
            return _project_nearest(t, slot, q0, q1, q2, cell, minv, tris, dirs, boundary)
        t = nxt
    # no convergence (degenerate walk): project
    return _project_nearest(t, _weakest(w0, w1, w2), q0, q1, q2, cell, minv, tris, dirs, boundary)


@nb.njit(cache=True, inline="always")
def _frame_cos(c0, c1, c2, frame, e):
    """Cosine of the angle from unit direction c to the nearest point of boundary edge ``e``'s arc.

    Within the arc's wedge (``c . (n x a) >= 0`` and ``c . (b x n) >= 0``) it is
    ``sqrt(1 - (c . n)^2)``, else the nearer end's (``frame``: see :func:`_boundary_tables`).
    """
    if (c0 * frame[e, 3, 0] + c1 * frame[e, 3, 1] + c2 * frame[e, 3, 2] >= 0.0
            and c0 * frame[e, 4, 0] + c1 * frame[e, 4, 1] + c2 * frame[e, 4, 2] >= 0.0):
        cn = c0 * frame[e, 2, 0] + c1 * frame[e, 2, 1] + c2 * frame[e, 2, 2]
        return math.sqrt(max(0.0, 1.0 - cn * cn))
    return max(c0 * frame[e, 0, 0] + c1 * frame[e, 0, 1] + c2 * frame[e, 0, 2],
               c0 * frame[e, 1, 0] + c1 * frame[e, 1, 1] + c2 * frame[e, 1, 2])


@nb.njit(cache=True, inline="always")
def _project_nearest(t, slot, q0, q1, q2, cell, minv, tris, dirs, boundary):
    """q (outside the region, in cube-map ``cell``) projected onto the nearest point of the region's boundary.

    The candidates are the cell's boundary edges (:func:`_boundary_tables`);
    without any (no boundary) the edge ``slot`` of triangle ``t`` is used.
    """
    bnd, cstart, cedge, frame = boundary[0], boundary[1], boundary[2], boundary[4]
    j0, j1 = cstart[cell], cstart[cell + 1]
    if j1 > j0:
        qn = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        c0, c1, c2 = q0 / qn, q1 / qn, q2 / qn
        best = -2.0
        for j in range(j0, j1):
            e = cedge[j]
            cs = _frame_cos(c0, c1, c2, frame, e)
            if cs > best:
                best, t, slot = cs, bnd[e, 0], bnd[e, 1]
    return _project_out(t, slot, q0, q1, q2, minv, tris, dirs)


@nb.njit(cache=True, inline="always")
def _project_out(t, slot, q0, q1, q2, minv, tris, dirs):
    ia = tris[t, (slot + 1) % 3]
    ib = tris[t, (slot + 2) % 3]
    s, u = _project_edge(q0, q1, q2, dirs[ia, 0], dirs[ia, 1], dirs[ia, 2], dirs[ib, 0], dirs[ib, 1], dirs[ib, 2])
    p0 = s * dirs[ia, 0] + u * dirs[ib, 0]
    p1 = s * dirs[ia, 1] + u * dirs[ib, 1]
    p2 = s * dirs[ia, 2] + u * dirs[ib, 2]
    w0 = max(minv[t, 0, 0] * p0 + minv[t, 0, 1] * p1 + minv[t, 0, 2] * p2, 0.0)
    w1 = max(minv[t, 1, 0] * p0 + minv[t, 1, 1] * p1 + minv[t, 1, 2] * p2, 0.0)
    w2 = max(minv[t, 2, 0] * p0 + minv[t, 2, 1] * p1 + minv[t, 2, 2] * p2, 0.0)
    if slot == 0:
        w0 = 0.0
    elif slot == 1:
        w1 = 0.0
    else:
        w2 = 0.0
    tot = w0 + w1 + w2
    if tot <= 0.0:  # degenerate projection: the nearer end of the edge
        w0 = 1.0 if slot == 2 else 0.0
        w1 = 1.0 if slot == 0 else 0.0
        w2 = 1.0 if slot == 1 else 0.0
        tot = 1.0
    return t, w0 / tot, w1 / tot, w2 / tot, OUTSIDE


@nb.njit(cache=True)
def _locate_many(q, minv, nbr, tris, dirs, seed, cube_n, boundary):
    m = q.shape[0]
    idx = np.empty((m, 3), np.int32)
    w = np.empty((m, 3))
    flags = np.zeros(m, np.uint8)
    for k in range(m):
        t, a, b, c, f = locate(q[k, 0], q[k, 1], q[k, 2], minv, nbr, tris, dirs, seed, cube_n, boundary)
        idx[k, 0] = tris[t, 0]
        idx[k, 1] = tris[t, 1]
        idx[k, 2] = tris[t, 2]
        w[k, 0] = a
        w[k, 1] = b
        w[k, 2] = c
        flags[k] = f
    return idx, w, flags


@nb.njit(cache=True, inline="always", error_model="numpy")
def locate_ray(m0, m1, m2, u0, u1, u2, q0, q1, q2, t0, minv, nbr, tris, dirs, normal, offset, seed, cube_n,
               boundary):
    """Where the ray ``m + s u`` (m relative to the centre, s > 0) meets the flat triangulated surface.

    ``q`` is where the ray meets the sphere: it seeds the walk (unless ``t0``,
    a triangle to start from, e.g. the previous pixel's, is >= 0) and is
    projected when the ray leaves the sampled region.  Walking over the flat
    facets themselves keeps the weights continuous across every edge
    (neighbouring facets share their edges), which locating by the sphere
    point would not.

    The inside test needs no division: with ``nu = n.u > 0`` and
    ``k = offset - n.m``, the hit is ``m + (k / nu) u``, so its barycentric
    coordinates times ``nu`` are ``M^-1 (nu m + k u)``; one division
    normalises them at the end.

    A ray whose sphere point lies in a cube-map cell surely outside the
    region for a surface point this near the centre (``boundary[3]``, see
    :func:`_boundary_tables`) meets no facet: it is projected at once, as
    the walk would have projected it.

    Returns ``(t, w0, w1, w2, flag)`` as :func:`locate`.
    """
    cell = _cell_index(q0, q1, q2, cube_n)
    if m0 * m0 + m1 * m1 + m2 * m2 < boundary[3][cell]:
        return _project_nearest(0, 0, q0, q1, q2, cell, minv, tris, dirs, boundary)
    t = t0
    from_seed = t0 < 0
    budget = 6  # steps allowed from t0 before restarting from the cube-map seed
    if from_seed:
        t = seed[cell]
        budget = 256
    for _ in range(256 + 6):
        nu = normal[t, 0] * u0 + normal[t, 1] * u1 + normal[t, 2] * u2
        k = offset[t] - (normal[t, 0] * m0 + normal[t, 1] * m1 + normal[t, 2] * m2)
        if nu <= 1e-9 or k <= 0.0:
            # the ray is (nearly) parallel to this facet or starts beyond its plane, as it may for a
            # facet far from the hit: walk on toward the sphere point instead
            w0 = minv[t, 0, 0] * q0 + minv[t, 0, 1] * q1 + minv[t, 0, 2] * q2
            w1 = minv[t, 1, 0] * q0 + minv[t, 1, 1] * q1 + minv[t, 1, 2] * q2
            w2 = minv[t, 2, 0] * q0 + minv[t, 2, 1] * q1 + minv[t, 2, 2] * q2
            if min(w0, w1, w2) >= -1e-12 * (abs(w0) + abs(w1) + abs(w2)):
                break  # the sphere point is in this very facet: decide on it
        else:
            h0, h1, h2 = nu * m0 + k * u0, nu * m1 + k * u1, nu * m2 + k * u2
            w0 = minv[t, 0, 0] * h0 + minv[t, 0, 1] * h1 + minv[t, 0, 2] * h2
            w1 = minv[t, 1, 0] * h0 + minv[t, 1, 1] * h1 + minv[t, 1, 2] * h2
            w2 = minv[t, 2, 0] * h0 + minv[t, 2, 1] * h1 + minv[t, 2, 2] * h2
            tol = -1e-12 * (abs(w0) + abs(w1) + abs(w2))
            if w0 >= tol and w1 >= tol and w2 >= tol:
                w0 = max(w0, 0.0)
                w1 = max(w1, 0.0)
                w2 = max(w2, 0.0)
                tot = w0 + w1 + w2
                return t, w0 / tot, w1 / tot, w2 / tot, 0
        slot = _weakest(w0, w1, w2)
        nxt = nbr[t, slot]
        if nxt < 0:
            if from_seed:  # decided by the seed's walk, so the result does not depend on t0
                return _project_nearest(t, slot, q0, q1, q2, cell, minv, tris, dirs, boundary)
            nxt, budget = -1, 1
        t = nxt
        budget -= 1
        if budget == 0:
            if from_seed:
                break
            t = seed[cell]
            from_seed = True
            budget = 256
    return locate(q0, q1, q2, minv, nbr, tris, dirs, seed, cube_n, boundary)
