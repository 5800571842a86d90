"""Compiled inner loops (numba): superposition and the per-pixel depth method.

Stacks are (N, H, W, C) arrays of float32, or of float16 bits as uint16
(packed stores; numba has no float16, so a 65536-entry table decodes them),
or 8-bit stores (:class:`vidcomp.dataset.store.Stack8`: uint8 codes, decoded
by a 256-entry table per image that holds the image's scale).
Outputs are float32, linear.  Geometry is float64 (lights at 1e6 m and at
1e-3 m from a surface point must both stay finite and accurate), except the
depth kernel's test of a row's held triangle, in float32 to fill twice the
vector lanes: it is affine in the surface point and scales with the light's
distance, so float32 keeps ~1e-7 relative precision at any distance a
float32 output can show, and a pixel it does not hold (within rounding of
an edge, clamped, outside) goes to the float64 walk.
"""

from __future__ import annotations

import math

import llvmlite.binding as llvm
import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.cpython.unsafe.numbers import trailing_zeros
from numba.extending import intrinsic, overload

from .triangulation import OUTSIDE, _cell_index, _project_edge, _weakest, locate_ray

__all__ = ["F16_TABLE", "superpose", "superpose_sub", "depth_relight", "NO_DEPTH", "CLAMPED", "MISSED", "OUTSIDE"]

NO_DEPTH = 2  # pixel without geometry: fixed-distance weights used
CLAMPED = 4   # light closer to the surface point than the minimum distance
MISSED = 8    # the ray from the surface point does not meet the light surface (point outside it)

F16_TABLE = np.arange(65536, dtype=np.uint32).astype(np.uint16).view(np.float16).astype(np.float32)
F16_TABLE = np.where(np.isfinite(F16_TABLE), F16_TABLE, 0.0).astype(np.float32)
_IDENTITY = np.zeros(1, np.float32)


# x86 with F16C (and every AArch64) converts float16 to float32 in hardware, vectorised; elsewhere the
# conversion would be a libgcc call the JIT may not link, so the 65536-entry table decodes instead.
HARDWARE_F16 = any(f in llvm.get_host_cpu_features().flatten().split(",") for f in ("+f16c", "+fp-armv8"))


@intrinsic
def _half_to_float(typingctx, bits):
    """float16 bits (uint16) -> float32 by LLVM's ``fpext half``: vcvtph2ps on x86."""
    if bits != types.uint16:
        return None

    def codegen(context, builder, sig, args):
        return builder.fpext(builder.bitcast(args[0], ir.HalfType()), ir.FloatType())
    return types.float32(types.uint16), codegen


@intrinsic
def _prefetch(typingctx, arr, idx):
    """Ask for the cache line holding ``arr[idx]`` (LLVM's ``prefetch``, read, kept in every level: prefetcht0
    on x86).  A hint: it never faults, and a line already cached costs one instruction."""
    if not isinstance(arr, types.Array) or not isinstance(idx, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        builder.call(fn, [builder.bitcast(builder.gep(ary.data, [args[1]]), i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()
    return types.void(arr, idx), codegen


@intrinsic
def _fetch_add(typingctx, counter):
    """Add one to ``counter[0]`` atomically and return its value before (LLVM's ``atomicrmw add``, monotonic:
    the threads only need to agree on who took which value)."""
    if not isinstance(counter, types.Array) or counter.dtype != types.int64:
        return None

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.atomic_rmw("add", ary.data, ir.Constant(ir.IntType(64), 1), "monotonic")
    return types.int64(counter), codegen


def _raw(stack):
    """(the array the kernels index, its decode table) for any stack."""
    if hasattr(stack, "lut"):  # Stack8
        return stack.codes, stack.lut
    return stack, (F16_TABLE if stack.dtype == np.uint16 else _IDENTITY)


def _decode(v, table, i):  # pragma: no cover - replaced by the overload below inside numba
    return np.float32(v)


@overload(_decode, inline="always")
def _decode_impl(v, table, i):
    # chosen at compile time: 8-bit codes through image i's table, float16 bits through the one table,
    # floats pass through
    if isinstance(v, types.Integer) and v.bitwidth == 8:
        return lambda v, table, i: table[i, v]
    if isinstance(v, types.Integer) and HARDWARE_F16:
        return lambda v, table, i: _half_to_float(v)
    if isinstance(v, types.Integer):
        return lambda v, table, i: table[v]
    return lambda v, table, i: np.float32(v)


@nb.njit(inline="always")
def _get(stack, table, i, y, x, c):
    return _decode(stack[i, y, x, c], table, i)


@nb.njit(inline="always")
def _f16_row(bits, buf):
    """float16 bits -> float32 values, vectorisable: the exponent rebias is a multiply by 2^112."""
    u = buf.view(np.uint32)
    for i in range(bits.shape[0]):
        h = np.uint32(bits[i])
        u[i] = (h & np.uint32(0x7FFF)) << np.uint32(13)
    f = buf
    for i in range(bits.shape[0]):
        v = f[i] * np.float32(5.192296858534828e33)  # 2^112
        f[i] = -v if bits[i] & 0x8000 else v
    return f


@nb.njit(inline="always")
def _f16_row_hw(bits, buf):
    for i in range(bits.shape[0]):
        buf[i] = _half_to_float(bits[i])
    return buf


@nb.njit(inline="always")
def _u8_row(codes, lut, buf):
    for i in range(codes.shape[0]):
        buf[i] = lut[codes[i]]
    return buf


def _row_values(row, buf, table, i):  # pragma: no cover - replaced by the overload below inside numba
    return row


@overload(_row_values, inline="always")
def _row_values_impl(row, buf, table, i):
    # chosen at compile time: 8-bit codes and float16 bits are decoded into buf, floats are used as they are
    if isinstance(row.dtype, types.Integer) and row.dtype.bitwidth == 8:
        return lambda row, buf, table, i: _u8_row(row, table[i], buf)
    if isinstance(row.dtype, types.Integer) and HARDWARE_F16:
        return lambda row, buf, table, i: _f16_row_hw(row, buf)
    if isinstance(row.dtype, types.Integer):
        return lambda row, buf, table, i: _f16_row(row, buf)
    return lambda row, buf, table, i: row


@nb.njit(parallel=True, cache=True)
def _superpose(stack, table, idx, ctile, out):
    """``ctile`` (K, W * C): each image's coefficients tiled along a row, so the inner loop is a plain FMA."""
    h, w, c = out.shape
    k = idx.shape[0]
    n = w * c
    for y in nb.prange(h):
        buf = np.empty(n, np.float32)
        acc = np.zeros(n, np.float32)
        for j in range(k):
            vals = _row_values(stack[idx[j], y].reshape(n), buf, table, idx[j])
            cj = ctile[j]
            for i in range(n):
                acc[i] += cj[i] * vals[i]
        out[y] = acc.reshape(w, c)


@nb.njit(parallel=True, cache=True)
def _superpose_sub(stack, idx, coef, step, table, out):
    ho, wo, cout = out.shape
    cin = stack.shape[3]
    for yo in nb.prange(ho):
        for xo in range(wo):
            for c in range(cout):
                ci = c if cin > 1 else 0
                acc = np.float32(0.0)
                for j in range(idx.shape[0]):
                    acc += coef[j, c] * _get(stack, table, idx[j], yo * step, xo * step, ci)
                out[yo, xo, c] = acc


def superpose_sub(stack, idx, coef, step):
    """:func:`superpose` on every ``step``-th pixel in each direction (auto's sub-sampled evaluation).

    Returns (ceil(H/step), ceil(W/step), Cout) float32; reads only those pixels.
    """
    n, h, w, _ = stack.shape
    coef = np.ascontiguousarray(coef, dtype=np.float32)
    out = np.empty((-(-h // step), -(-w // step), coef.shape[1]), np.float32)
    arr, table = _raw(stack)
    _superpose_sub(arr, np.ascontiguousarray(idx, dtype=np.int64), coef, step, table, out)
    return out


def superpose(stack, idx, coef, out=None):
    """``out = sum_j coef[j] * stack[idx[j]]``.

    Parameters
    ----------
    stack : (N, H, W, Cin) float32 or uint16 (float16 bits), or a Stack8
    idx : (K,) int, images used;  coef : (K, Cout) float32, their weights
    out : (H, W, Cout) float32, optional, written in place

    Returns
    -------
    out : (H, W, Cout) float32, linear
    """
    idx = np.ascontiguousarray(idx, dtype=np.int64)
    coef = np.ascontiguousarray(coef, dtype=np.float32)
    n, h, w, _ = stack.shape
    if out is None:
        out = np.empty((h, w, coef.shape[1]), np.float32)
    if len(idx) == 0:
        out[...] = 0.0
        return out
    cin, cout = stack.shape[3], coef.shape[1]
    if cin != cout:  # a grey dataset under coloured light: one pass per output channel
        for c in range(cout):
            out[..., c:c + 1] = superpose(stack, idx, coef[:, c:c + 1])
        return out
    ctile = np.ascontiguousarray(np.tile(coef, (1, w)))
    _superpose(*_raw(stack), idx, ctile, out)
    return out


@nb.njit(inline="always", error_model="numpy")
def depth_sample(m0, m1, m2, kind, l0, l1, l2, n0, n1, n2, rd, radius, dmin, t0,
                 minv, nbr, tris, dirs, rel, normal, offset, seed, cube_n, boundary):
    """Depth-method weights of one light at one surface point.

    ``m`` is the surface point relative to the sphere centre; ``l`` the light
    position relative to it (kind 0) or its unit direction (kind 1); ``n`` the
    emission normal (zero: isotropic); ``rd`` for directional lights the
    distance from the centre to the light surface along ``l``; ``t0`` a
    triangle to start the walk from (the previous pixel's) or -1.

    Returns ``(t, i0, i1, i2, w0, w1, w2, flag)``: the triangle, the corners of the triangle
    the ray from P through the light meets, and their barycentric weights at
    the meeting point L_s, each already multiplied by its own inverse-square
    factor ``|P - L_i|^2 / |P - L|^2`` (directional: ``/ rd^2``) and by the
    emission factor.

    Notes
    -----
    The paper scales the interpolated image by ``|P - L_s|^2 / |P - L|^2``.
    We remove each corner's own distance instead (interpolate the images
    normalised to unit distance, then apply the novel light's inverse square):
    identical at the corners, and free of the flat facet's sagitta, which
    darkens the paper's form by up to ``1 - cos(spacing / 2)`` squared
    (1% at 12-degree sampling) and more for lights off the sphere.
    """
    flag = 0
    if kind == 0:
        d0 = l0 - m0
        d1 = l1 - m1
        d2 = l2 - m2
        d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if d < dmin:
            flag |= CLAMPED
            if d < 1e-12 * radius:
                # light at the point itself: no direction; take the centre's
                ln = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
                if ln > 0.0:
                    d0, d1, d2, d = l0, l1, l2, ln
                else:
                    d0, d1, d2, d = 0.0, 0.0, -1.0, 1.0
        u0, u1, u2 = d0 / d, d1 / d, d2 / d
        dist_l = max(d, dmin)
        denom = dist_l * dist_l
    else:
        u0, u1, u2 = l0, l1, l2
        denom = rd * rd
    emit = 1.0
    if n0 != 0.0 or n1 != 0.0 or n2 != 0.0:
        emit = 4.0 * max(0.0, -(n0 * u0 + n1 * u1 + n2 * u2))
    b = m0 * u0 + m1 * u1 + m2 * u2
    c = m0 * m0 + m1 * m1 + m2 * m2 - radius * radius
    disc = b * b - c
    if disc < 0.0:
        return -1, -1, -1, -1, 0.0, 0.0, 0.0, flag | MISSED
    s = -b + math.sqrt(disc)
    if s <= 0.0:
        return -1, -1, -1, -1, 0.0, 0.0, 0.0, flag | MISSED
    q0, q1, q2 = m0 + s * u0, m1 + s * u1, m2 + s * u2
    t, w0, w1, w2, f = locate_ray(m0, m1, m2, u0, u1, u2, q0, q1, q2, t0, minv, nbr, tris, dirs, normal,
                                  offset, seed, cube_n, boundary)
    i0, i1, i2 = tris[t, 0], tris[t, 1], tris[t, 2]
    flag |= f
    k = emit / denom
    return (t, i0, i1, i2, w0 * k * _dist2(rel, i0, m0, m1, m2), w1 * k * _dist2(rel, i1, m0, m1, m2),
            w2 * k * _dist2(rel, i2, m0, m1, m2), flag)


@nb.njit(inline="always")
def _dist2(rel, i, m0, m1, m2):
    e0 = rel[i, 0] - m0
    e1 = rel[i, 1] - m1
    e2 = rel[i, 2] - m2
    return e0 * e0 + e1 * e1 + e2 * e2


# LLVM may contract a*b+c into FMAs and take reciprocals; it may not assume
# the absence of NaN or inf (the kernels test for NaN depth).
FASTMATH = {"contract", "arcp", "nsz", "afn"}
FAST_STEPS = 4  # walk steps the affine fast path takes before handing the pixel to the general walk


def ray_planes(tri, lights):
    """Per light and triangle, the depth method's ray test as four affine functions of the surface point.

    For a surface point ``m`` (relative to the centre) and a light at ``L``
    (relative to the centre), the ray ``m + s (L - m)`` meets the plane
    ``n . x = o`` of a facet at ``X = h / (n . (L - m))`` with
    ``h = (n . L - o) m + (o - n . m) L``: linear in ``m``.  So the facet's
    barycentric coordinates, unnormalised (``M^-1 h``, summing to
    ``n . (L - m)``), are ``A m + b`` with ``A = M^-1 ((n . L - o) I - L n^T)``
    and ``b = o M^-1 L``.  A directional light (unit direction ``u``) is the
    same with ``n . u`` for ``n . L - o`` and ``u`` for ``L``.  The fourth row
    is ``o - n . m``, positive when ``m`` lies inside the facet's plane.

    Returns
    -------
    planes : (L, T, 4, 4) float64, rows ``(a0, a1, a2, c)``: ``value = a . m + c``
    """
    kinds, vec = lights["kinds"], lights["vec"]
    n, off, minv = tri.normal, tri.offset, tri.minv
    planes = np.empty((len(kinds), len(off), 4, 4))
    eye = np.eye(3)
    for li in range(len(kinds)):
        v = vec[li]
        g = n @ v - (off if kinds[li] == 0 else 0.0)
        b = g[:, None, None] * eye - v[None, :, None] * n[:, None, :]
        planes[li, :, :3, :3] = minv @ b
        planes[li, :, :3, 3] = off[:, None] * (minv @ v)
        planes[li, :, 3, :3] = -n
        planes[li, :, 3, 3] = off
    return planes


@nb.njit(inline="always")
def _ray_test(planes, li, t, m0, m1, m2):
    """:func:`ray_planes` at ``m``: ``(o - n . m, w0, w1, w2)``.  Indexed, not sliced: a slice is a
    reference-counted view, and two threads counting references to one array contend for it."""
    return (planes[li, t, 3, 0] * m0 + planes[li, t, 3, 1] * m1 + planes[li, t, 3, 2] * m2 + planes[li, t, 3, 3],
            planes[li, t, 0, 0] * m0 + planes[li, t, 0, 1] * m1 + planes[li, t, 0, 2] * m2 + planes[li, t, 0, 3],
            planes[li, t, 1, 0] * m0 + planes[li, t, 1, 1] * m1 + planes[li, t, 1, 2] * m2 + planes[li, t, 1, 3],
            planes[li, t, 2, 0] * m0 + planes[li, t, 2, 1] * m1 + planes[li, t, 2, 2] * m2 + planes[li, t, 2, 3])


@nb.njit(inline="always", error_model="numpy")
def _fast_walk(planes, li, t, nbr, m0, m1, m2, dd):
    """Walk from triangle ``t`` by the affine ray test; ``t = -1`` when the general walk must decide."""
    for _ in range(FAST_STEPS):
        k, w0, w1, w2 = _ray_test(planes, li, t, m0, m1, m2)
        s = w0 + w1 + w2
        if k <= 0.0 or s <= 0.0 or s * s <= 1e-18 * dd:
            break  # as locate_ray: parallel or beyond the facet
        tol = -1e-12 * (abs(w0) + abs(w1) + abs(w2))
        if w0 >= tol and w1 >= tol and w2 >= tol:
            return t, max(w0, 0.0), max(w1, 0.0), max(w2, 0.0)
        t = nbr[t, _weakest(w0, w1, w2)]
        if t < 0:
            break
    return -1, 0.0, 0.0, 0.0


@nb.njit(inline="always", error_model="numpy")
def _pixel_light(valid, m0, m1, m2, li, kinds, lvec, lnrm, lrd, fb_idx, fb_w, radius, dmin, tprev, planes,
                 minv, nbr, tris, dirs, rel, normal, offset, seed, cube_n, boundary):
    """Light ``li`` at one pixel: corners and weights, the fixed-distance ones where depth cannot serve.

    Most pixels take the fast path: the walk starts at the previous pixel's
    triangle and tests it with :func:`ray_planes` (no square root, no
    division).  Pixels it cannot settle (first of a row, clamped or missed
    lights, the region's edge, long walks) go through :func:`depth_sample`;
    both give the same triangle and weights.
    """
    if valid and tprev[li] >= 0:
        if kinds[li] == 0:
            d0, d1, d2 = lvec[li, 0] - m0, lvec[li, 1] - m1, lvec[li, 2] - m2
            dd = d0 * d0 + d1 * d1 + d2 * d2
            denom = dd
        else:
            d0, d1, d2 = lvec[li, 0], lvec[li, 1], lvec[li, 2]
            dd = 1.0
            denom = lrd[li] * lrd[li]
        if dd >= dmin * dmin:
            t, w0, w1, w2 = _fast_walk(planes, li, tprev[li], nbr, m0, m1, m2, dd)
            if t >= 0:
                tprev[li] = t
                scale = 1.0 / ((w0 + w1 + w2) * denom)
                if lnrm[li, 0] != 0.0 or lnrm[li, 1] != 0.0 or lnrm[li, 2] != 0.0:
                    scale *= 4.0 * max(0.0, -(lnrm[li, 0] * d0 + lnrm[li, 1] * d1 + lnrm[li, 2] * d2)) / math.sqrt(dd)
                i0, i1, i2 = tris[t, 0], tris[t, 1], tris[t, 2]
                return (i0, i1, i2, w0 * scale * _dist2(rel, i0, m0, m1, m2),
                        w1 * scale * _dist2(rel, i1, m0, m1, m2), w2 * scale * _dist2(rel, i2, m0, m1, m2), 0)
    flag = NO_DEPTH
    i0, i1, i2 = -1, -1, -1
    w0 = w1 = w2 = 0.0
    if valid:
        t, i0, i1, i2, w0, w1, w2, flag = depth_sample(
            m0, m1, m2, kinds[li], lvec[li, 0], lvec[li, 1], lvec[li, 2], lnrm[li, 0], lnrm[li, 1], lnrm[li, 2],
            lrd[li], radius, dmin, tprev[li], minv, nbr, tris, dirs, rel, normal, offset, seed, cube_n, boundary)
        tprev[li] = t
    if i0 < 0:
        i0, i1, i2 = fb_idx[li, 0], fb_idx[li, 1], fb_idx[li, 2]
        w0, w1, w2 = fb_w[li, 0], fb_w[li, 1], fb_w[li, 2]
    return i0, i1, i2, w0, w1, w2, flag


# pixels tested at once against the held triangle (one vectorised loop): the chunk
# doubles while the triangle holds all of it; a newly held triangle's first chunk
# reaches to where its run ended in the row above (_chunk_for), else CHUNK_MIN, so
# short runs (small images, a near light's many edges) waste little
CHUNK_MIN, CHUNK = 16, 64
CHUNK_MARGIN = 2  # pixels a run may reach beyond where the row above's ended
ALL_HELD = np.uint64(0x0101010101010101)  # eight held flags (bytes of 1) read as one word
OUTSIDE_STEPS = 16  # the longest walk from a seed to the boundary an outside run repeats


@nb.njit(inline="always")
def _chunk_for(tend, trow, li, t, yo, xo):
    """How many pixels to test against triangle ``t`` from pixel ``xo`` on: to where the row above's run of
    ``t`` ended, and :data:`CHUNK_MARGIN` more, in whole vectors; :data:`CHUNK_MIN` without a guess."""
    if trow[li, t] == yo - 1 and tend[li, t] > xo:
        return min(CHUNK, (tend[li, t] - xo + CHUNK_MARGIN + 7) // 8 * 8)
    return CHUNK_MIN


@nb.njit(inline="always")
def _gather_add(stack, table, out, inten, li, yo, xo, y, x, i0, i1, i2, w0, w1, w2, cin, cout):
    """Add light ``li``'s share at one pixel (the first light writes: no zeroing pass)."""
    for c in range(cout):
        ci = c if cin > 1 else 0
        v = np.float32(w0 * _get(stack, table, i0, y, x, ci) + w1 * _get(stack, table, i1, y, x, ci)
                       + w2 * _get(stack, table, i2, y, x, ci)) * inten[li, c]
        if li == 0:
            out[yo, xo, c] = v
        else:
            out[yo, xo, c] += v


@nb.njit(inline="always")
def _run_flat(sflat, table, oflat, li, i0, i1, i2, b0, b1, b2, ob, cw3, n):
    """Light ``li``'s share over a run of ``n`` values (pixels x channels) that share their corners.

    The run is contiguous in the three images and in the output, and ``cw3``
    holds each corner's weight per value (the pixel's weight times the
    channel's intensity), so this is a plain vectorised loop: float16 decoded
    in hardware where there is F16C.
    """
    for j in range(n):
        ju = np.uint64(j)
        v = (cw3[0, ju] * _decode(sflat[b0 + ju], table, i0) + cw3[1, ju] * _decode(sflat[b1 + ju], table, i1)
             + cw3[2, ju] * _decode(sflat[b2 + ju], table, i2))
        if li == 0:
            oflat[ob + ju] = v
        else:
            oflat[ob + ju] += v


@nb.njit(inline="always")
def _fill_cw3(cw, cw3, g0, g1, g2, k):
    """Each value's weight for :func:`_run_flat` over ``k`` pixels: the pixel's weight (``cw``) times its
    channel's intensity.  Filled for the pixels a run takes only, once it is known how many."""
    for j in range(k):
        ju = np.uint64(j)
        v0, v1, v2 = cw[0, ju], cw[1, ju], cw[2, ju]
        j3 = np.uint64(3) * ju
        cw3[0, j3], cw3[0, j3 + np.uint64(1)], cw3[0, j3 + np.uint64(2)] = v0 * g0, v0 * g1, v0 * g2
        cw3[1, j3], cw3[1, j3 + np.uint64(1)], cw3[1, j3 + np.uint64(2)] = v1 * g0, v1 * g1, v1 * g2
        cw3[2, j3], cw3[2, j3 + np.uint64(1)], cw3[2, j3 + np.uint64(2)] = v2 * g0, v2 * g1, v2 * g2


@nb.njit(inline="always")
def _gather_run(fused, stack, table, out, sflat, oflat, inten, li, yo, xo, y, step, i0, i1, i2, cw, cw3, k):
    """Light ``li``'s share over ``k`` pixels from ``xo`` on that share their corners: one flat loop over
    the contiguous pixel x channel values where it can (:func:`_run_flat`), else pixel by pixel.

    The run's start in the row below is prefetched from the same three
    images: the next row's rays mostly meet the same triangles over nearly
    the same pixels, but a near light changes triangle every ~28 pixels (median), and
    so many short runs, each in three images' separate pages, are too short
    for the hardware's stream prefetcher to pick up on its own until they
    are half read.  Four lines (a line before the start to three after)
    start it; it follows from there.  (A near light at 1080p: 1.2x faster.)
    """
    hs, ws, cs, wo = stack.shape[1], stack.shape[2], stack.shape[3], out.shape[1]
    # where the run starts in each image, flat
    b0, b1, b2 = ((i0 * hs + y) * ws + xo) * cs, ((i1 * hs + y) * ws + xo) * cs, ((i2 * hs + y) * ws + xo) * cs
    if step == 1 and y + 1 < hs and k > 0:
        line = 64 // sflat.itemsize
        for b in (b0, b1, b2):
            a = max(b + ws * cs - line, 0)  # a line before the start, one row down
            for j in range(4):
                _prefetch(sflat, np.uint64(min(a + j * line, sflat.size - 1)))  # within the array
    if fused:
        _run_flat(sflat, table, oflat, li, i0, i1, i2, np.uint64(b0), np.uint64(b1), np.uint64(b2),
                  np.uint64((yo * wo + xo) * 3), cw3, 3 * k)
    else:
        for j in range(k):
            _gather_add(stack, table, out, inten, li, yo, xo + j, y, (xo + j) * step, i0, i1, i2,
                        cw[0, j], cw[1, j], cw[2, j], stack.shape[3], out.shape[2])


@nb.njit(inline="always", error_model="numpy", fastmath=FASTMATH)
def _outside_cell(s0, s1, cell, li, planes, nbr, seed, cm2, path, obuf, ok):
    """Whether pixels ``s0:s1`` of an outside run (their sphere points in cube-map ``cell``) leave the region
    as :func:`locate_ray` decides there; clears ``ok`` of those that do not.  False when pixel ``s0`` itself
    cannot be shown to: then none of them is taken.

    Either the cell is surely outside for pixel ``s0`` (``cm2``), and then for each pixel that it is too, or
    pixel ``s0``'s walk from the cell's seed ends at the boundary, and then each pixel whose walk takes the
    same steps, tested step by step with :func:`ray_planes` as the fast walk tests.
    """
    bound = cm2[cell]
    if obuf[9, s0] < bound:
        for k in range(s0, s1):
            ok[k] = ok[k] & (obuf[9, k] < bound)
        return True
    t = seed[cell]
    steps = 0
    m0, m1, m2, dd = obuf[0, s0], obuf[1, s0], obuf[2, s0], obuf[8, s0]
    while t >= 0:
        if steps == path.shape[0]:
            return False
        kk, w0, w1, w2 = _ray_test(planes, li, t, m0, m1, m2)
        sw = w0 + w1 + w2
        if kk <= 0.0 or sw <= 0.0 or sw * sw <= 1e-18 * dd:
            return False
        tol = -1e-12 * (abs(w0) + abs(w1) + abs(w2))
        if w0 >= tol and w1 >= tol and w2 >= tol:
            return False  # it meets a facet
        slot = _weakest(w0, w1, w2)
        path[steps, 0], path[steps, 1] = t, slot
        steps += 1
        t = nbr[t, slot]
    for i in range(steps):
        t, slot = path[i, 0], path[i, 1]
        for k in range(s0, s1):
            ku = np.uint64(k)
            kk, w0, w1, w2 = _ray_test(planes, li, t, obuf[0, ku], obuf[1, ku], obuf[2, ku])
            sw = w0 + w1 + w2
            tol = -1e-12 * (abs(w0) + abs(w1) + abs(w2))
            one = (w1 < w0) & (w1 <= w2)  # _weakest, as selects
            two = (w2 < w0) & (w2 < w1)
            same = one if slot == 1 else (two if slot == 2 else ~(one | two))
            ws = w1 if slot == 1 else (w2 if slot == 2 else w0)
            ok[ku] = ok[ku] & (kk > 0.0) & (sw > 0.0) & (sw * sw > 1e-18 * obuf[8, ku]) & same & (ws < tol)
    return True


@nb.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def _outside_run(pp, y, xo, n, step, c0, c1, c2, radius, d2min, pf, l0, l1, l2, e0, e1, e2, lambertian, rd2,
                 g0, g1, g2, li, planes, nbr, seed, tris, dirs, rel, cube_n, boundary, obuf, ok, oarg, path, cw, cw3):
    """How many of the ``n`` pixels from ``xo`` on leave the sampled region and project onto one boundary edge.

    The vectorised form of what :func:`locate_ray` and :func:`_project_nearest`
    decide for such pixels, for the runs of them a near light behind the
    sampled directions sends along rows.  The run's pixels are taken cube-map
    cell by cell, as their sphere points fall (:func:`_outside_cell`): a
    pixel belongs to the run when its cell is surely outside for it, or its
    walk from the cell's seed takes the steps to the boundary that the
    cell's first pixel takes, and its nearest candidate edge in that cell is
    the run's first pixel's (compared by the signed square of the cosine:
    the order of the scalar path's cosine, without its square root).  A
    near light's outside pixels lie in row segments of ~1,200 pixels that
    cross a cell every ~30 pixels, so the run goes on across cells rather
    than end at each.  For the run, ``cw`` and ``cw3`` get the weights of the edge's two
    ends (corners 0 and 1; corner 2's weight is 0), as the held path writes
    them.  Returns ``(run length, end a, end b)``; 0 when the first pixel is
    not such a pixel.
    """
    bnd, cstart, cedge, cm2, frame = boundary[0], boundary[1], boundary[2], boundary[3], boundary[4]
    rinv = 1.0 / radius
    for k in range(n):
        x = np.uint64((xo + k) * step)
        ku = np.uint64(k)
        m0 = pp[0, y, x] - c0
        m1 = pp[1, y, x] - c1
        m2 = pp[2, y, x] - c2
        d0, d1, d2 = l0 - pf * m0, l1 - pf * m1, l2 - pf * m2
        dd = pf * (d0 * d0 + d1 * d1 + d2 * d2) + (1.0 - pf)  # |L - m|^2; 1 for a directional light
        inv = 1.0 / math.sqrt(dd)
        u0, u1, u2 = d0 * inv, d1 * inv, d2 * inv
        mm = m0 * m0 + m1 * m1 + m2 * m2
        b = m0 * u0 + m1 * u1 + m2 * u2
        disc = b * b - (mm - radius * radius)
        s = -b + math.sqrt(disc if disc > 0.0 else 0.0)
        q0, q1, q2 = m0 + s * u0, m1 + s * u1, m2 + s * u2  # where the ray meets the light sphere
        # the ray must meet the sphere ahead, as depth_sample tests (a point beyond the sphere may miss it)
        ok[ku] = (pp[2, y, x] > 0.0) & (dd >= d2min) & (disc >= 0.0) & (s > 0.0)
        sc = 1.0 / (pf * dd + (1.0 - pf) * rd2)
        if lambertian:
            cosine = -(e0 * u0 + e1 * u1 + e2 * u2)
            sc *= 4.0 * (cosine if cosine > 0.0 else 0.0)
        obuf[0, ku], obuf[1, ku], obuf[2, ku] = m0, m1, m2
        obuf[3, ku], obuf[4, ku], obuf[5, ku] = q0 * rinv, q1 * rinv, q2 * rinv
        obuf[6, ku], obuf[7, ku], obuf[8, ku], obuf[9, ku] = sc, -2.0, dd, mm
    if not ok[0]:
        return 0, 0, 0
    for k in range(1, n):
        if not ok[k]:
            n = k
            break
    cells = oarg[1]
    for k in range(n):
        ku = np.uint64(k)
        cells[ku] = _cell_index(obuf[3, ku], obuf[4, ku], obuf[5, ku], cube_n)
    edges = oarg[0]
    # the run may cross cube-map cells: each cell's pixels are tested as locate_ray tests them there
    # (that cell's bound or its seed's walk, its candidate edges), and the run holds while every pixel's
    # nearest edge is the first pixel's
    edge = -1
    s0 = 0
    while s0 < n:
        cell = cells[s0]
        s1 = s0 + 1
        while s1 < n and cells[s1] == cell:
            s1 += 1
        if cstart[cell + 1] == cstart[cell] or not _outside_cell(s0, s1, cell, li, planes, nbr, seed, cm2, path,
                                                                  obuf, ok):
            n = s0  # (a cell without candidate edges: the scalar path projects onto its walk's last edge)
            break
        best = obuf[7]
        for j in range(cstart[cell], cstart[cell + 1]):
            e = cedge[j]
            a0, a1, a2 = frame[e, 0, 0], frame[e, 0, 1], frame[e, 0, 2]
            b0, b1, b2 = frame[e, 1, 0], frame[e, 1, 1], frame[e, 1, 2]
            n0, n1, n2 = frame[e, 2, 0], frame[e, 2, 1], frame[e, 2, 2]
            f0, f1, f2 = frame[e, 3, 0], frame[e, 3, 1], frame[e, 3, 2]
            h0, h1, h2 = frame[e, 4, 0], frame[e, 4, 1], frame[e, 4, 2]
            for k in range(s0, s1):
                ku = np.uint64(k)
                v0, v1, v2 = obuf[3, ku], obuf[4, ku], obuf[5, ku]
                cn = v0 * n0 + v1 * n1 + v2 * n2
                ca = v0 * a0 + v1 * a1 + v2 * a2
                cb = v0 * b0 + v1 * b1 + v2 * b2
                ce = ca if ca > cb else cb
                wedge = (v0 * f0 + v1 * f1 + v2 * f2 >= 0.0) & (v0 * h0 + v1 * h1 + v2 * h2 >= 0.0)
                score = (1.0 - cn * cn) if wedge else ce * abs(ce)
                better = score > best[ku]
                best[ku] = score if better else best[ku]
                edges[ku] = np.int32(e) if better else edges[ku]
        if edge < 0:
            edge = edges[0]
        k = s0
        while k < s1 and ok[k] and edges[k] == edge:
            k += 1
        if k < s1:
            n = k
            break
        s0 = s1
    if n == 0:
        return 0, 0, 0
    t, slot = bnd[edge, 0], bnd[edge, 1]
    ia, ib = tris[t, (slot + 1) % 3], tris[t, (slot + 2) % 3]
    a0, a1, a2 = dirs[ia, 0], dirs[ia, 1], dirs[ia, 2]
    b0, b1, b2 = dirs[ib, 0], dirs[ib, 1], dirs[ib, 2]
    ra0, ra1, ra2 = rel[ia, 0], rel[ia, 1], rel[ia, 2]
    rb0, rb1, rb2 = rel[ib, 0], rel[ib, 1], rel[ib, 2]
    for k in range(n):
        ku = np.uint64(k)
        wa, wb = _project_edge(obuf[3, ku], obuf[4, ku], obuf[5, ku], a0, a1, a2, b0, b1, b2)  # (vectorises)
        m0, m1, m2 = obuf[0, ku], obuf[1, ku], obuf[2, ku]
        sc = obuf[6, ku] / (wa + wb)
        p0, p1, p2 = ra0 - m0, ra1 - m1, ra2 - m2
        va = np.float32(wa * sc * (p0 * p0 + p1 * p1 + p2 * p2))
        p0, p1, p2 = rb0 - m0, rb1 - m1, rb2 - m2
        vb = np.float32(wb * sc * (p0 * p0 + p1 * p1 + p2 * p2))
        cw[0, ku], cw[1, ku], cw[2, ku] = va, vb, np.float32(0.0)
    _fill_cw3(cw, cw3, g0, g1, g2, n)  # (a loop of its own: one with the float64 work above does not vectorise)
    return n, ia, ib


@nb.njit(parallel=True, cache=True, error_model="numpy", fastmath=FASTMATH)
def _depth_kernel(pp, step, y0, y1, center, radius, dmin, kinds, lvec, lnrm, lrd, inten, fb_idx, fb_w,
                  planes, minv, nbr, tris, dirs, rel, normal, offset, seed, cube_n, boundary, stack, table, out, flags,
                  sflat, oflat, planes32, rel32, band_rows, nthreads, next_band):
    """Rows ``y0:y1`` of the output, one light at a time along each row.

    Along a row the ray from each pixel mostly meets the previous pixel's
    triangle, so that triangle is held: the next :data:`CHUNK` pixels are
    tested against it and weighted in one branch-free loop the compiler
    vectorises (:func:`ray_planes`: no square root, one division; the
    surface points read from ``pp``, the (3, H, W) planes), and the run of
    pixels it holds is gathered.  At the first pixel it does not hold, the
    neighbour across the edge the ray left by is held instead and tested
    from that pixel on; a pixel neither holds goes to :func:`_pixel_light`,
    which walks on or takes the general path.  All give the same triangle
    and weights (the vectorised test runs in float32: within ~1e-6
    relative, and across an edge the two triangles' weights agree, so a
    pixel on an edge held by either gives the same picture).  After a pixel
    whose ray left the sampled region, the next pixels are tested together
    for the same decision and projection (:func:`_outside_run`).  RGB runs
    are gathered contiguously (:func:`_run_flat`).
    """
    wo, cout = out.shape[1], out.shape[2]
    cin = stack.shape[3]
    fused = step == 1 and cin == 3 and cout == 3  # held runs are contiguous: _run_flat
    nl = kinds.shape[0]
    d2min = dmin * dmin
    c0, c1, c2 = center[0], center[1], center[2]
    nband = -(-(y1 - y0) // band_rows)
    # the threads take bands in turn as they finish one (a near light's cost is far from even over the
    # image); the picture does not depend on which thread relights a band, or when
    for _ in nb.prange(nthreads):
        while True:
            band = _fetch_add(next_band)
            if band >= nband:
                break
            tprev = np.full(nl, -1, np.int64)
            held = np.empty(CHUNK, np.uint8)
            held64 = held.view(np.uint64)
            cw = np.empty((3, CHUNK), np.float32)
            cw3 = np.empty((3, 3 * CHUNK), np.float32)
            obuf = np.empty((10, CHUNK))
            path = np.empty((OUTSIDE_STEPS, 2), np.int64)
            ok = np.empty(CHUNK, np.bool_)
            oarg = np.empty((2, CHUNK), np.int32)  # per pixel: nearest candidate edge, cube-map cell
            zero, one = np.float32(0.0), np.float32(1.0)
            c0f, c1f, c2f = np.float32(c0), np.float32(c1), np.float32(c2)
            d2minf = np.float32(d2min)
            tend = np.empty((nl, tris.shape[0]), np.int64)  # where each triangle's last held run ended
            trow = np.full((nl, tris.shape[0]), -1, np.int64)  # and in which row
            for yo in range(y0 + band * band_rows, min(y1, y0 + (band + 1) * band_rows)):
                y = yo * step
                flags[yo, :] = 0
                for li in range(nl):
                    pf = 1.0 if kinds[li] == 0 else 0.0  # point light: d = L - m; directional: d = u, |d| = 1
                    lambertian = lnrm[li, 0] != 0.0 or lnrm[li, 1] != 0.0 or lnrm[li, 2] != 0.0
                    e0, e1, e2 = lnrm[li, 0], lnrm[li, 1], lnrm[li, 2]
                    l0, l1, l2 = lvec[li, 0], lvec[li, 1], lvec[li, 2]
                    rd2 = lrd[li] * lrd[li]
                    l0f, l1f, l2f, pff, rd2f = np.float32(l0), np.float32(l1), np.float32(l2), np.float32(pf), np.float32(rd2)
                    g0, g1, g2 = inten[li, 0], inten[li, 1 % cout], inten[li, 2 % cout]
                    t = -1  # the held triangle
                    switched = False  # t was taken from the previous one's neighbour and has not held a pixel yet
                    otry = False  # the last pixel was projected from outside the region: try an outside run
                    oskip = 0  # outside pixels left to take one by one after a failed try
                    i0 = i1 = i2 = 0
                    xo = 0
                    chunk = CHUNK_MIN
                    while xo < wo:
                        if t >= 0:
                            n = min(chunk, wo - xo)
                            p = planes32
                            k30, k31, k32, k33 = p[li, t, 3, 0], p[li, t, 3, 1], p[li, t, 3, 2], p[li, t, 3, 3]
                            a00, a01, a02, a03 = p[li, t, 0, 0], p[li, t, 0, 1], p[li, t, 0, 2], p[li, t, 0, 3]
                            a10, a11, a12, a13 = p[li, t, 1, 0], p[li, t, 1, 1], p[li, t, 1, 2], p[li, t, 1, 3]
                            a20, a21, a22, a23 = p[li, t, 2, 0], p[li, t, 2, 1], p[li, t, 2, 2], p[li, t, 2, 3]
                            r00, r01, r02 = rel32[i0, 0], rel32[i0, 1], rel32[i0, 2]
                            r10, r11, r12 = rel32[i1, 0], rel32[i1, 1], rel32[i1, 2]
                            r20, r21, r22 = rel32[i2, 0], rel32[i2, 1], rel32[i2, 2]
                            for k in range(n):
                                x = np.uint64((xo + k) * step)  # unsigned indices: no wraparound test, so it vectorises
                                ku = np.uint64(k)
                                m0 = pp[0, y, x] - c0f
                                m1 = pp[1, y, x] - c1f
                                m2 = pp[2, y, x] - c2f
                                d0, d1, d2 = l0f - pff * m0, l1f - pff * m1, l2f - pff * m2
                                dd = pff * (d0 * d0 + d1 * d1 + d2 * d2) + (one - pff)
                                kk = k30 * m0 + k31 * m1 + k32 * m2 + k33
                                w0 = a00 * m0 + a01 * m1 + a02 * m2 + a03
                                w1 = a10 * m0 + a11 * m1 + a12 * m2 + a13
                                w2 = a20 * m0 + a21 * m1 + a22 * m2 + a23
                                sw = w0 + w1 + w2
                                tol = np.float32(-1e-12) * (abs(w0) + abs(w1) + abs(w2))
                                # NaN depth fails every comparison, so it is never held
                                held[ku] = ((pp[2, y, x] > zero) & (dd >= d2minf) & (kk > zero) & (sw > zero)
                                            & (sw * sw > np.float32(1e-18) * dd) & (w0 >= tol) & (w1 >= tol) & (w2 >= tol))
                                w0 = w0 if w0 > zero else zero  # (a select; max() does not vectorise)
                                w1 = w1 if w1 > zero else zero
                                w2 = w2 if w2 > zero else zero
                                sc = one / ((w0 + w1 + w2) * (pff * dd + (one - pff) * rd2f))
                                if lambertian:
                                    cosine = -(np.float32(e0) * d0 + np.float32(e1) * d1 + np.float32(e2) * d2)
                                    sc *= np.float32(4.0) * (cosine if cosine > zero else zero) / math.sqrt(dd)
                                q0, q1, q2 = r00 - m0, r01 - m1, r02 - m2
                                v0 = w0 * sc * (q0 * q0 + q1 * q1 + q2 * q2)
                                q0, q1, q2 = r10 - m0, r11 - m1, r12 - m2
                                v1 = w1 * sc * (q0 * q0 + q1 * q1 + q2 * q2)
                                q0, q1, q2 = r20 - m0, r21 - m1, r22 - m2
                                v2 = w2 * sc * (q0 * q0 + q1 * q1 + q2 * q2)
                                cw[0, ku] = v0
                                cw[1, ku] = v1
                                cw[2, ku] = v2
                            k = 0  # the first pixel not held: eight flags at a time
                            while k < n:
                                word = held64[k // 8]
                                if word != ALL_HELD:
                                    k += trailing_zeros(~word & ALL_HELD) // 8
                                    break
                                k += 8
                            k = min(k, n)
                            if fused:
                                _fill_cw3(cw, cw3, g0, g1, g2, k)
                            _gather_run(fused, stack, table, out, sflat, oflat, inten, li, yo, xo, y, step, i0, i1, i2, cw,
                                        cw3, k)
                            xo += k
                            if k == n:
                                chunk = min(2 * chunk, CHUNK)
                                switched = False
                                continue
                            chunk = CHUNK_MIN
                            if k > 0 or not switched:
                                tend[li, t], trow[li, t] = xo, yo  # t's run ends here: the next row's guess
                                # pixel xo left the held triangle: hold the neighbour across the edge it left by
                                x = xo * step
                                kk, w0, w1, w2 = _ray_test(planes, li, t, pp[0, y, x] - c0, pp[1, y, x] - c1,
                                                           pp[2, y, x] - c2)
                                nxt = nbr[t, _weakest(w0, w1, w2)]
                                if kk > 0.0 and w0 + w1 + w2 > 0.0 and nxt >= 0:
                                    t, switched = nxt, True
                                    i0, i1, i2 = tris[t, 0], tris[t, 1], tris[t, 2]
                                    chunk = _chunk_for(tend, trow, li, t, yo, xo)
                                    continue
                        if otry:
                            n = min(chunk, wo - xo)
                            k, ja, jb = _outside_run(pp, y, xo, n, step, c0, c1, c2, radius, d2min, pf, l0, l1, l2, e0, e1,
                                                     e2, lambertian, rd2, g0, g1, g2, li, planes, nbr, seed, tris, dirs, rel,
                                                     cube_n, boundary, obuf, ok, oarg, path, cw, cw3)
                            if k > 0:
                                _gather_run(fused, stack, table, out, sflat, oflat, inten, li, yo, xo, y, step, ja, jb, ja,
                                            cw, cw3, k)
                                for j in range(k):
                                    flags[yo, xo + j] |= OUTSIDE
                                xo += k
                                chunk = min(2 * chunk, CHUNK) if k == n else CHUNK_MIN
                                continue
                            otry, oskip, chunk = False, 8, CHUNK_MIN
                        # pixel xo is not held: _pixel_light walks on from the held triangle, or takes the general path
                        switched = False
                        x = xo * step
                        m0 = pp[0, y, x] - c0
                        m1 = pp[1, y, x] - c1
                        m2 = pp[2, y, x] - c2
                        valid = m0 == m0 and pp[2, y, x] > 0.0
                        tprev[li] = t
                        j0, j1, j2, w0, w1, w2, f = _pixel_light(
                            valid, m0, m1, m2, li, kinds, lvec, lnrm, lrd, fb_idx, fb_w, radius, dmin, tprev, planes,
                            minv, nbr, tris, dirs, rel, normal, offset, seed, cube_n, boundary)
                        flags[yo, xo] |= f
                        _gather_add(stack, table, out, inten, li, yo, xo, y, x, j0, j1, j2, w0, w1, w2, cin, cout)
                        # hold the triangle the walk ended in; after a projection the next pixel is
                        # likely outside too, and its general walk then starts from the seed at once
                        t = tprev[li] if f & OUTSIDE == 0 else -1
                        if f & OUTSIDE:
                            otry, oskip = oskip == 0, max(oskip - 1, 0)
                        else:
                            oskip = 0  # back in the region: the next outside pixel may start a run at once
                        xo += 1
                        if t >= 0:
                            i0, i1, i2 = tris[t, 0], tris[t, 1], tris[t, 2]
                            chunk = _chunk_for(tend, trow, li, t, yo, xo)
                    if t >= 0:
                        tend[li, t], trow[li, t] = wo, yo


def depth_relight(stack, pts, tri, lights, *, step=1, dmin, planar=None):
    """Relight with the per-pixel depth method.

    Parameters
    ----------
    stack : (N, H, W, Cin) float32 or uint16 (float16 bits), or a Stack8
    pts : (H, W, 3) float32, metres; NaN where there is no depth
    tri : LightTriangulation
    lights : dict of arrays (see :func:`vidcomp.relight.methods._light_arrays`)
    step : int, evaluate every ``step``-th pixel in each direction
    dmin : float, metres; lights closer to a point count as this far
    planar : (3, H, W) float32, optional: ``pts`` as three planes (the vectorised test reads those);
        made here when not given (a dataset keeps one: ``Dataset.points_planar``)

    Returns
    -------
    out : (ceil(H/step), ceil(W/step), Cout) float32, linear;  flags : same (H, W) uint8
    """
    h, w = pts.shape[:2]
    ho, wo = -(-h // step), -(-w // step)
    cout = lights["inten"].shape[1]
    out = np.empty((ho, wo, cout), np.float32)
    flags = np.empty((ho, wo), np.uint8)  # the kernel zeroes each row
    if len(lights["kinds"]) == 0:  # the kernel's first light writes the output
        out[...] = 0.0
        flags[...] = 0
        return out, flags
    planes = ray_planes(tri, lights)
    planes32, rel32 = planes.astype(np.float32), tri.rel.astype(np.float32)  # for the held-triangle test, once
    if planar is None:
        planar = np.ascontiguousarray(pts.transpose(2, 0, 1))
    arr, table = _raw(stack)
    sflat, oflat = arr.reshape(-1), out.reshape(-1)  # flat views for the held runs (made once, outside the kernel)
    for y0, y1, release in _bands(stack, ho, step):
        _depth_kernel(planar, step, y0, y1, tri.center, tri.radius, float(dmin), lights["kinds"],
                      lights["vec"], lights["nrm"], lights["rd"], lights["inten"], lights["fb_idx"],
                      lights["fb_w"], planes, tri.minv, tri.nbr, tri.tris, tri.dirs, tri.rel, tri.normal, tri.offset,
                      tri.seed, tri.cube_n, tri.boundary, arr, table, out, flags, sflat, oflat, planes32, rel32,
                      _band_rows(y1 - y0), nb.get_num_threads(), np.zeros(1, np.int64))
        release()
    return out, flags


@nb.njit(parallel=True, cache=True)
def _flag_rows(flags, mask, masked, counts):
    h, w = flags.shape
    for y in nb.prange(h):
        acc = np.uint8(0)
        for x in range(w):
            acc |= flags[y, x]
        if acc == 0:  # most rows: nothing to count
            continue
        for j in range(2 if masked else 1):  # all pixels, then those in the mask
            c0 = c1 = c2 = c3 = 0  # one pass, four counters: it vectorises
            for x in range(w):
                f = np.int64(flags[y, x]) & (-np.int64(mask[y, x]) if j else np.int64(255))  # mask 0/1
                c0 += f & 1
                c1 += (f >> 1) & 1
                c2 += (f >> 2) & 1
                c3 += (f >> 3) & 1
            counts[y, 4 * j], counts[y, 4 * j + 1], counts[y, 4 * j + 2], counts[y, 4 * j + 3] = c0, c1, c2, c3


def flag_counts(flags, mask=None):
    """Pixels with each flag bit set, (4,) int64 for bits 1, 2, 4, 8, and of those inside ``mask`` (or 0s): one pass.

    Four ``np.count_nonzero(flags & bit)`` (and a masked ``np.any`` each)
    took ~1.6 ms at 1080p, ~15% of a depth relight's whole time.
    """
    counts = np.zeros((flags.shape[0], 8), np.int64)
    m = np.zeros((1, 1), np.uint8) if mask is None else mask.view(np.uint8)
    _flag_rows(flags, m, mask is not None, counts)
    total = counts.sum(axis=0)
    return total[:4], total[4:]


def _band_rows(rows):
    """Rows per band of the depth kernel: at most 32, and at least 8 bands per thread.

    A thread relights a band's rows in order, so that each row's held runs
    size the next row's chunks (:func:`_chunk_for`), and takes the next
    band when it is done (an atomic counter).  The threading layers share a
    prange out in contiguous blocks, and a near light's cost is far from
    even over the image (at 1080p the top half of the bench's near light
    takes 1.7x the bottom's): session 8's fixed shares, even when spread
    over the image, left the second thread idle ~25% of the time (perf).
    Taken in turns, 1080p near light 1.09-1.12x faster, three lights the
    same (same process); 16-row bands were 2% slower.
    """
    return max(1, min(32, rows // (8 * nb.get_num_threads())))


# A memory-mapped store is relit in bands of rows, and the band's pages are
# released after it (madvise DONTNEED: they stay in the page cache, not in this
# process): each pixel reads its own row of three images, so a band touches
# about (images in use) x (rows) pages, and a near light over a densely sampled
# dataset uses most images.  The band keeps that near this many bytes (the
# kernel maps up to 16 pages around each fault, so the resident figure is a
# few times larger: see bench/relight_memory.md).
BAND_BYTES = 32 * 2 ** 20


def _bands(stack, ho, step):
    stack = _raw(stack)[0]
    mm = getattr(stack, "_mmap", None)
    if mm is None or not hasattr(mm, "madvise"):
        yield 0, ho, lambda: None
        return
    import mmap
    n, h, w, c = stack.shape
    row_pages = -(-(w * c * stack.itemsize) // mmap.PAGESIZE) + 1
    rows = max(1, BAND_BYTES // (n * row_pages * mmap.PAGESIZE))

    def release():
        mm.madvise(mmap.MADV_DONTNEED)
    for y0 in range(0, ho, rows):
        yield y0, min(ho, y0 + rows), release


WEIGHT_SEGMENT = 1024  # pixels of a row per work item of the per-pixel kernel (the walk restarts at each)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _depth_weights_kernel(pts, center, radius, dmin, kinds, lvec, lnrm, lrd, fb_idx, fb_w, planes,
                          minv, nbr, tris, dirs, rel, normal, offset, seed, cube_n, boundary, idx, wts, flags,
                          nthreads, next_item):
    h, w = pts.shape[:2]
    nl = kinds.shape[0]
    nseg = -(-w // WEIGHT_SEGMENT)
    for _ in nb.prange(nthreads):
        tprev = np.empty(nl, np.int64)
        while True:  # row segments taken in turns: a (1, n) array of points (the GPU path's rest) is one row
            item = _fetch_add(next_item)
            if item >= h * nseg:
                break
            y, x0 = item // nseg, item % nseg * WEIGHT_SEGMENT
            tprev[:] = -1  # each segment walks from the seed: the result does not depend on who took it
            for x in range(x0, min(w, x0 + WEIGHT_SEGMENT)):
                m0 = pts[y, x, 0] - center[0]
                m1 = pts[y, x, 1] - center[1]
                m2 = pts[y, x, 2] - center[2]
                valid = pts[y, x, 0] == pts[y, x, 0] and pts[y, x, 2] > 0.0
                fl = 0
                for li in range(nl):
                    i0, i1, i2, w0, w1, w2, f = _pixel_light(
                        valid, m0, m1, m2, li, kinds, lvec, lnrm, lrd, fb_idx, fb_w, radius, dmin, tprev, planes,
                        minv, nbr, tris, dirs, rel, normal, offset, seed, cube_n, boundary)
                    fl |= f
                    idx[li, y, x, 0], idx[li, y, x, 1], idx[li, y, x, 2] = i0, i1, i2
                    wts[li, y, x, 0], wts[li, y, x, 1], wts[li, y, x, 2] = w0, w1, w2
                flags[y, x] = fl


def depth_weights(dataset, lights, pts=None):
    """Per-pixel depth-method corners and weights: idx (L, H, W, 3) int32, w (L, H, W, 3) float32.

    The same geometry as :func:`depth_relight`.  ``pts`` (H, W, 3), default the
    dataset's own surface points, may be any array of points (e.g. (1, n, 3)).
    """
    tri = dataset.triangulation
    pts = dataset.points if pts is None else np.ascontiguousarray(pts, dtype=np.float32)
    h, w = pts.shape[:2]
    nl = len(lights["kinds"])
    idx = np.empty((nl, h, w, 3), np.int32)
    wts = np.empty((nl, h, w, 3), np.float32)
    flags = np.zeros((h, w), np.uint8)
    from .methods import MIN_DISTANCE_FRACTION
    _depth_weights_kernel(pts, tri.center, tri.radius, MIN_DISTANCE_FRACTION * tri.radius, lights["kinds"],
                          lights["vec"], lights["nrm"], lights["rd"], lights["fb_idx"], lights["fb_w"],
                          ray_planes(tri, lights), tri.minv,
                          tri.nbr, tri.tris, tri.dirs, tri.rel, tri.normal, tri.offset, tri.seed, tri.cube_n,
                          tri.boundary, idx, wts, flags, nb.get_num_threads(), np.zeros(1, np.int64))
    return idx, wts
