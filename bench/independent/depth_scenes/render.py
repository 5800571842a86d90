#!/usr/bin/env python3
"""Independent Mitsuba 3 renderer of test scenes for the two-sphere depth method.

    python render.py --scene H --out OUT [--spp 64] [--variant auto|llvm_ad_rgb|scalar_rgb]

Writes (docs/formats.md sections 1-3):
    OUT/outer/dataset.json, OUT/outer/img/light_XXX.exr, OUT/outer/mask.png   (281 lights, R = 0.60 m)
    OUT/inner/dataset.json, OUT/inner/img/light_XXX.exr, OUT/inner/mask.png   ( 79 lights, R = 0.35 m)
    OUT/depth_true.exr                 z-depth (metres) of every pixel, exact, pixel-centre rays
    OUT/truth/near_k.json, near_k.exr  k = 0..3, one point light ~0.2 m from the object centre
    OUT/scene_info.json                world layout, camera pose, analytic object list (for checks)

World frame of the Mitsuba scene: y up, table top is the plane y = 0, wall is the plane
z = C_z - WALL_DIST, camera on the +z side.  Every position written to the json files is in
the OpenCV camera frame (x right, y down, z forward, metres), as formats.md section 1 asks.
"""
import argparse
import glob
import json
import math
import os
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ASSETS = os.path.join(HERE, 'assets')

# ----------------------------------------------------------------------------- constants
W, H = 160, 120
HFOV_DEG = 32.0
CAM_DIST = 1.0
CAM_ELEV_DEG = 10.0
WALL_DIST = 0.80          # wall plane this far behind the object centre (along -z world)
R_OUTER, N_OUTER = 0.60, 281
R_INNER, N_INNER = 0.35, 79
LIGHT_MIN_HEIGHT = 0.05   # lights at least 5 cm above the table top
MAX_DEPTH = 8             # path tracer max depth (interreflections on)
LIFT = 3e-4               # objects float 0.3 mm above the table (avoid coplanar faces)


def pick_variant(requested):
    """llvm_ad_rgb is ~4x faster than scalar_rgb here, but drjit's LLVM backend needs an
    LLVM >= 16 shared library; the system's libLLVM-14/15 abort with 'Cannot select
    fminimum'.  The Rust toolchain on this machine ships a full libLLVM 22, which works."""
    if requested != 'auto' and requested != 'llvm_ad_rgb':
        return requested
    if 'DRJIT_LIBLLVM_PATH' not in os.environ:
        cands = sorted(glob.glob('/root/.rustup/toolchains/*/lib/libLLVM.so.*'))
        cands = [c for c in cands if os.path.getsize(c) > 10_000_000]
        if cands:
            os.environ['DRJIT_LIBLLVM_PATH'] = cands[0]
    if 'DRJIT_LIBLLVM_PATH' in os.environ:
        return 'llvm_ad_rgb'
    if requested == 'llvm_ad_rgb':
        return 'llvm_ad_rgb'
    return 'scalar_rgb'


# ----------------------------------------------------------------------------- geometry
def rot_y(deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def orient(V, N, F):
    """Make every triangle wind counter-clockwise as seen from the side its normals face."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    fn = np.cross(b - a, c - a)
    vn = N[F[:, 0]] + N[F[:, 1]] + N[F[:, 2]]
    flip = (fn * vn).sum(1) < 0
    F = F.copy()
    F[flip] = F[flip][:, [0, 2, 1]]
    return F


def lathe_mesh(ys_ctrl, rs_ctrl, n_seg=160, n_prof=200):
    """Closed solid of revolution about the local y axis, base at y = 0, smooth side."""
    from scipy.interpolate import PchipInterpolator
    prof = PchipInterpolator(ys_ctrl, rs_ctrl)
    dprof = prof.derivative()
    Ht = ys_ctrl[-1]
    ys = np.linspace(0.0, Ht, n_prof)
    rs = prof(ys)
    dr = dprof(ys)
    th = np.arange(n_seg) * 2 * np.pi / n_seg
    ct, st = np.cos(th), np.sin(th)
    V, N, F = [], [], []
    # side rings
    for j in range(n_prof):
        nr, ny = 1.0 / math.hypot(1, dr[j]), -dr[j] / math.hypot(1, dr[j])
        for i in range(n_seg):
            V.append((rs[j] * ct[i], ys[j], rs[j] * st[i]))
            N.append((nr * ct[i], ny, nr * st[i]))
    for j in range(n_prof - 1):
        for i in range(n_seg):
            a = j * n_seg + i
            b = (j + 1) * n_seg + i
            c = j * n_seg + (i + 1) % n_seg
            d = (j + 1) * n_seg + (i + 1) % n_seg
            F += [(a, b, c), (c, b, d)]
    # caps (flat normals, separate vertices -> sharp rim)
    for y, r, ny in ((Ht, rs[-1], 1.0), (0.0, rs[0], -1.0)):
        base = len(V)
        V.append((0.0, y, 0.0)); N.append((0.0, ny, 0.0))
        for i in range(n_seg):
            V.append((r * ct[i], y, r * st[i])); N.append((0.0, ny, 0.0))
        for i in range(n_seg):
            F.append((base, base + 1 + i, base + 1 + (i + 1) % n_seg))
    V, N, F = np.array(V), np.array(N), np.array(F, dtype=np.int64)
    return V, N, F, prof


def torus_mesh(R, r, n_u=160, n_v=64):
    V, N, F = [], [], []
    for i in range(n_u):
        t = 2 * np.pi * i / n_u
        for j in range(n_v):
            p = 2 * np.pi * j / n_v
            n = np.array([math.cos(p) * math.cos(t), math.sin(p), math.cos(p) * math.sin(t)])
            V.append((R * math.cos(t) + r * n[0], r * n[1], R * math.sin(t) + r * n[2]))
            N.append(tuple(n))
    for i in range(n_u):
        for j in range(n_v):
            a = i * n_v + j
            b = ((i + 1) % n_u) * n_v + j
            c = i * n_v + (j + 1) % n_v
            d = ((i + 1) % n_u) * n_v + (j + 1) % n_v
            F += [(a, b, c), (c, b, d)]
    return np.array(V), np.array(N), np.array(F, dtype=np.int64)


def box_mesh(size, uv_scale=1.0):
    """Axis-aligned box centred at the origin; per-face normals; UV = metres / uv_scale,
    u along x for the faces that contain x (wood grain along the long axis)."""
    sx, sy, sz = np.asarray(size) / 2
    V, N, UV, F = [], [], [], []
    faces = [  # normal, (axis_u, axis_v)
        ((1, 0, 0), (2, 1)), ((-1, 0, 0), (2, 1)),
        ((0, 1, 0), (0, 2)), ((0, -1, 0), (0, 2)),
        ((0, 0, 1), (0, 1)), ((0, 0, -1), (0, 1)),
    ]
    half = np.array([sx, sy, sz])
    for n, (au, av) in faces:
        n = np.array(n, float)
        base = len(V)
        for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            p = n * half
            p[au] = su * half[au]
            p[av] = sv * half[av]
            V.append(p.copy()); N.append(n)
            UV.append((p[au] / uv_scale + 0.5, p[av] / uv_scale + 0.5))
        F += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    V, N, F = np.array(V), np.array(N), np.array(F, dtype=np.int64)
    return V, N, np.array(UV), F


def write_obj(path, V, N, F, UV=None):
    F = orient(V, N, F)
    tmp = path + '.tmp'
    with open(tmp, 'w') as f:
        f.write('# written by indepG/render.py\n')
        for v in V:
            f.write('v %.9g %.9g %.9g\n' % tuple(v))
        for n in N:
            f.write('vn %.9g %.9g %.9g\n' % tuple(n))
        if UV is not None:
            for t in UV:
                f.write('vt %.9g %.9g\n' % tuple(t))
            for t in F + 1:
                f.write('f %d/%d/%d %d/%d/%d %d/%d/%d\n' % (t[0], t[0], t[0], t[1], t[1], t[1], t[2], t[2], t[2]))
        else:
            for t in F + 1:
                f.write('f %d//%d %d//%d %d//%d\n' % (t[0], t[0], t[1], t[1], t[2], t[2]))
    os.replace(tmp, path)


def place(V, N, R3, t):
    return V @ R3.T + np.asarray(t), N @ R3.T


# ----------------------------------------------------------------------------- textures
def smooth_noise(shape, scales, seed):
    rng = np.random.default_rng(seed)
    from scipy.ndimage import gaussian_filter
    out = np.zeros(shape)
    for s, amp in scales:
        n = gaussian_filter(rng.standard_normal(shape), s, mode='wrap')
        out += amp * n / (n.std() + 1e-12)
    return out


def write_exr(path, arr):
    import OpenImageIO as oiio
    arr = np.asarray(arr, dtype=np.float32)
    if arr.ndim == 2:        # OIIO's Python write_image misreads a 2-D array: give it (h, w, 1)
        arr = arr[:, :, None]
    arr = np.ascontiguousarray(arr)
    h, w, c = arr.shape
    spec = oiio.ImageSpec(w, h, c, oiio.FLOAT)
    spec.attribute('compression', 'zip')
    tmp = path[:-4] + '.tmp.exr'
    out = oiio.ImageOutput.create(tmp)
    if out is None or not out.open(tmp, spec):
        raise RuntimeError('cannot write ' + path)
    out.write_image(arr)
    out.close()
    inp = oiio.ImageInput.open(tmp)           # read back before it takes its name
    back = np.asarray(inp.read_image(oiio.FLOAT)).reshape(h, w, c)
    inp.close()
    if not np.array_equal(back, arr, equal_nan=True):
        raise RuntimeError('read-back mismatch writing ' + path)
    os.replace(tmp, path)


def make_textures():
    os.makedirs(ASSETS, exist_ok=True)
    # table: albedo 0.5 with a gentle +-8 % mottling (linear)
    p = os.path.join(ASSETS, 'table_albedo.exr')
    if not os.path.exists(p):
        n = smooth_noise((1024, 1024), [(2.0, 0.5), (8.0, 1.0), (30.0, 0.7)], 7)
        n = n / np.abs(n).max()
        a = 0.5 * (1 + 0.08 * n)
        tint = np.array([1.0, 0.97, 0.92])
        write_exr(p, a[..., None] * tint[None, None, :])
    # wood: growth rings + grain noise, warm brown (linear albedo about 0.15-0.45)
    p = os.path.join(ASSETS, 'wood_albedo.exr')
    if not os.path.exists(p):
        S = 512
        y, x = np.mgrid[0:S, 0:S] / S
        warp = smooth_noise((S, S), [(20.0, 1.0)], 11) * 0.03
        grain = smooth_noise((S, S), [(1.0, 1.0)], 12)
        from scipy.ndimage import gaussian_filter1d
        grain = gaussian_filter1d(grain, 12, axis=1)  # streaks along u (x)
        grain /= grain.std()
        d = np.hypot((y - 1.3) * 1.0, (x - 0.4) * 0.08) + warp
        rings = 0.5 + 0.5 * np.sin(2 * np.pi * d * 18.0)
        rings = rings ** 3
        t = np.clip(0.55 + 0.35 * rings + 0.08 * grain, 0, 1)
        light = np.array([0.50, 0.32, 0.16])
        dark = np.array([0.20, 0.10, 0.045])
        img = dark[None, None] + (light - dark)[None, None] * (1 - t)[..., None]
        write_exr(p, img)


def torus_segment_mesh(c, d, e, R, r, t_max, n_u=120, n_v=48):
    """Open tube: the part |t| <= t_max of the torus with centre c, in the plane spanned by the
    unit vectors d (t = 0) and e, centre line c + R (cos t d + sin t e), tube radius r.
    Its open ends are meant to be buried inside another solid (scene I: the mug body)."""
    c, d, e = (np.asarray(x, float) for x in (c, d, e))
    nv = np.cross(d, e)
    V, N, F = [], [], []
    for i in range(n_u + 1):
        t = -t_max + 2 * t_max * i / n_u
        rad = math.cos(t) * d + math.sin(t) * e
        for j in range(n_v):
            p = 2 * np.pi * j / n_v
            n = math.cos(p) * rad + math.sin(p) * nv
            V.append(c + R * rad + r * n); N.append(n)
    for i in range(n_u):
        for j in range(n_v):
            a = i * n_v + j
            b = (i + 1) * n_v + j
            cc = i * n_v + (j + 1) % n_v
            dd = (i + 1) * n_v + (j + 1) % n_v
            F += [(a, b, cc), (cc, b, dd)]
    return np.array(V), np.array(N), np.array(F, dtype=np.int64)


def make_stone_texture(path):
    """Grey granite-like albedo for Mitsuba's analytic sphere, whose uv is (phi / 2 pi, theta / pi)
    of the sphere's local frame (row v of the image = polar angle v pi).  The albedo is a 3-D
    function of the direction (random Fourier modes), so there is no seam and no pinching at
    the poles.  Linear albedo about 0.17-0.40."""
    if os.path.exists(path):
        return
    Ht, Wt = 512, 1024
    v, u = np.mgrid[0:Ht, 0:Wt]
    th = (v + 0.5) / Ht * np.pi
    ph = (u + 0.5) / Wt * 2 * np.pi
    P = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    rng = np.random.default_rng(31)

    def band(n, flo, fhi):
        dirs = rng.standard_normal((n, 3)); dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        f = dirs * rng.uniform(flo, fhi, (n, 1))
        ph0 = rng.uniform(0, 2 * np.pi, n)
        out = np.cos(2 * np.pi * P @ f.T + ph0).sum(1)
        return out / math.sqrt(n / 2)

    low = band(24, 0.6, 1.4)
    mid = band(64, 2.5, 5.0)
    high = band(160, 10.0, 22.0)
    a = 0.27 * (1 + 0.16 * low + 0.10 * mid)
    dark = 1 / (1 + np.exp(-(high - 1.7) * 6))      # dark flecks
    light = 1 / (1 + np.exp((high + 1.9) * 6))      # light flecks
    a = a * (1 - 0.45 * dark) * (1 + 0.45 * light)
    tint = np.array([1.0, 0.975, 0.94])
    write_exr(path, (a.reshape(Ht, Wt)[..., None] * tint[None, None, :]).clip(0.02, 0.9))


# ----------------------------------------------------------------------------- scenes J, K helpers
def rot_x(deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def revolve_profile(rho, y, nrho, ny, v, n_seg=160, u_repeat=1.0):
    """Closed surface of revolution about the local y axis from a profile polyline (rho_j, y_j)
    with 2-D normals (nrho_j, ny_j) and texture coordinate v_j.  A profile point with rho = 0
    becomes a single pole vertex (triangle fan).  The ring seam is duplicated so that
    u = u_repeat * theta / 2 pi runs continuously from 0 to u_repeat."""
    th = np.arange(n_seg + 1) * 2 * np.pi / n_seg
    ct, st = np.cos(th), np.sin(th)
    V, N, UV, F = [], [], [], []
    rings = []
    for j in range(len(rho)):
        if rho[j] == 0.0:
            rings.append([len(V)])
            V.append((0.0, y[j], 0.0)); N.append((0.0, np.sign(ny[j]) if ny[j] else 1.0, 0.0))
            UV.append((0.5 * u_repeat, v[j]))
        else:
            idx = []
            for i in range(n_seg + 1):
                idx.append(len(V))
                V.append((rho[j] * ct[i], y[j], rho[j] * st[i]))
                N.append((nrho[j] * ct[i], ny[j], nrho[j] * st[i]))
                UV.append((u_repeat * i / n_seg, v[j]))
            rings.append(idx)
    for a, b in zip(rings[:-1], rings[1:]):
        if len(a) == 1 and len(b) == 1:
            continue
        if len(a) == 1:
            F += [(a[0], b[i], b[i + 1]) for i in range(n_seg)]
        elif len(b) == 1:
            F += [(a[i], b[0], a[i + 1]) for i in range(n_seg)]
        else:
            for i in range(n_seg):
                F += [(a[i], b[i], a[i + 1]), (a[i + 1], b[i], b[i + 1])]
    return np.array(V), np.array(N), np.array(UV), np.array(F, dtype=np.int64)


def bowl_midline(o, n):
    """Mid-surface profile of the bowl shell: (a sin phi, b (1 - cos phi)), phi in [0, phi_max]."""
    ph = np.linspace(0.0, o['phi_max'], n)
    m = np.stack([o['a'] * np.sin(ph), o['b'] * (1 - np.cos(ph))], 1)
    t = np.stack([o['a'] * np.cos(ph), o['b'] * np.sin(ph)], 1)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    n_out = np.stack([t[:, 1], -t[:, 0]], 1)        # points to the outside (down at the bottom)
    return m, t, n_out


def bowl_mesh(o, n_mid=160, n_rim=24, n_seg=160):
    """Shell of constant thickness 2 hw around the revolved midline, rounded rim (a swept disc):
    outer surface from the bottom pole to the rim, a half-circle rim, inner surface back to the
    pole.  Local frame: axis y, lowest point of the midline at the origin."""
    hw = o['half_thickness']
    m, t, n_out = bowl_midline(o, n_mid)
    P, Nn = [], []
    for j in range(n_mid):                                 # outer
        P.append(m[j] + hw * n_out[j]); Nn.append(n_out[j])
    for k in range(1, n_rim):                              # rim
        ps = math.pi * k / n_rim
        nn = math.cos(ps) * n_out[-1] + math.sin(ps) * t[-1]
        P.append(m[-1] + hw * nn); Nn.append(nn)
    for j in range(n_mid - 1, -1, -1):                     # inner
        P.append(m[j] - hw * n_out[j]); Nn.append(-n_out[j])
    P, Nn = np.array(P), np.array(Nn)
    P[0, 0] = 0.0; P[-1, 0] = 0.0
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    return revolve_profile(P[:, 0], P[:, 1], Nn[:, 0], Nn[:, 1], s / s[-1], n_seg=n_seg, u_repeat=2.0)


_BOWL_TREES = {}


def _bowl_mid_dist(o, P):
    from scipy.spatial import cKDTree
    key = (o['a'], o['b'], o['phi_max'])
    if key not in _BOWL_TREES:
        m, _, _ = bowl_midline(o, 20000)
        _BOWL_TREES[key] = cKDTree(m)
    q = (np.atleast_2d(P) - np.array(o['origin'])) @ np.array(o['R'])
    d, _ = _BOWL_TREES[key].query(np.stack([np.hypot(q[:, 0], q[:, 2]), q[:, 1]], 1))
    return d


def roundbox_mesh(size, r, n_flat=24, n_band=10):
    """Box of the given size with all edges and corners rounded to radius r (exact surface:
    points at distance r from the inner box of half-size size/2 - r), smooth vertex normals.
    Built from a subdivided cube: p -> c + r (p - c) / |p - c|, c = p clamped to the inner box."""
    h = np.asarray(size, float) / 2
    inner = h - r
    band = inner[None, :] + r * np.tan(np.linspace(0, math.pi / 4, n_band + 1)[1:])[:, None]   # (n_band, 3)
    coords = [np.concatenate([-band[::-1, a], np.linspace(-inner[a], inner[a], n_flat), band[:, a]]) for a in range(3)]
    V, N, F = [], [], []
    for k in range(3):
        a1, a2 = [a for a in range(3) if a != k]
        for s in (-1.0, 1.0):
            g1, g2 = np.meshgrid(coords[a1], coords[a2], indexing='ij')
            p = np.zeros(g1.shape + (3,))
            p[..., k] = s * h[k]; p[..., a1] = g1; p[..., a2] = g2
            c = np.clip(p, -inner, inner)
            d = p - c
            nrm = d / np.linalg.norm(d, axis=-1, keepdims=True)
            q = c + r * nrm
            n1, n2 = g1.shape
            base = len(V)
            V += list(q.reshape(-1, 3)); N += list(nrm.reshape(-1, 3))
            for i in range(n1 - 1):
                for j in range(n2 - 1):
                    A = base + i * n2 + j
                    F += [(A, A + n2, A + 1), (A + 1, A + n2, A + n2 + 1)]
    return np.array(V), np.array(N), np.array(F, dtype=np.int64)


def _prim_sdf(p, Q):
    if p['type'] == 'ellipsoid':
        q = Q - np.array(p['c']); r = np.array(p['r'])
        k0 = np.linalg.norm(q / r, axis=1)
        k1 = np.maximum(np.linalg.norm(q / (r * r), axis=1), 1e-12)
        return k0 * (k0 - 1) / k1
    if p['type'] == 'capsule':
        a, b = np.array(p['a']), np.array(p['b'])
        pa, ba = Q - a, b - a
        hh = np.clip(pa @ ba / (ba @ ba), 0, 1)
        return np.linalg.norm(pa - hh[:, None] * ba, axis=1) - p['r']
    if p['type'] == 'rcyl':                      # vertical cylinder, radius ra, half-height hh, edge radius rb
        q = Q - np.array(p['c'])
        dx = np.hypot(q[:, 0], q[:, 2]) - p['ra'] + p['rb']
        dy = np.abs(q[:, 1]) - p['hh'] + p['rb']
        return (np.minimum(np.maximum(dx, dy), 0) + np.hypot(np.maximum(dx, 0), np.maximum(dy, 0)) - p['rb'])
    if p['type'] == 'torus':                     # ring: centre c, unit axis, centre-line radius R, tube radius r
        q = Q - np.array(p['c']); ax = np.array(p['axis'], float)
        h = q @ ax
        rho = np.linalg.norm(q - h[:, None] * ax[None], axis=1)
        return np.hypot(rho - p['R'], h) - p['r']
    raise ValueError(p['type'])


def implicit_field(prims, Q):
    """Smooth union (polynomial smooth minimum, blend width k of each primitive) of primitive
    distance functions, in the object's local frame.  Negative inside."""
    d = None
    for p in prims:
        di = _prim_sdf(p, Q)
        if d is None:
            d = di
            continue
        k = p['k']
        hm = np.clip(0.5 + 0.5 * (d - di) / k, 0, 1)
        d = d * (1 - hm) + di * hm - k * hm * (1 - hm)
    return d


def implicit_mesh(prims, lo, hi, step):
    from skimage.measure import marching_cubes
    xs = [np.arange(lo[a], hi[a] + step / 2, step) for a in range(3)]
    G = np.stack(np.meshgrid(*xs, indexing='ij'), -1)
    vol = implicit_field(prims, G.reshape(-1, 3)).reshape(G.shape[:3])
    assert vol[0].min() > 0 and vol[-1].min() > 0 and vol[:, 0].min() > 0 and vol[:, -1].min() > 0 \
        and vol[:, :, 0].min() > 0 and vol[:, :, -1].min() > 0, 'implicit surface touches the grid boundary'
    V, F, _, _ = marching_cubes(vol, level=0.0, spacing=(step, step, step))
    V = V + np.array([xs[0][0], xs[1][0], xs[2][0]])
    e = 1e-5
    gr = np.stack([(implicit_field(prims, V + e * np.eye(3)[a]) - implicit_field(prims, V - e * np.eye(3)[a])) / (2 * e)
                   for a in range(3)], 1)
    N = gr / np.linalg.norm(gr, axis=1, keepdims=True)
    return V, N, F.astype(np.int64)


def make_pale_wood_texture(path):
    """Pale (maple/birch-like) wood albedo for the turned bowl: growth stripes along v (the profile),
    wavy, with fine grain streaks along u (around the bowl).  Periodic in u (wrap-mode noise), so
    the seam of the revolved mesh does not show.  Linear albedo about 0.15-0.60."""
    if os.path.exists(path):
        return
    from scipy.ndimage import gaussian_filter1d
    Ht, Wt = 512, 1024
    v, u = np.mgrid[0:Ht, 0:Wt] / np.array([Ht, Wt])[:, None, None]
    warp = smooth_noise((Ht, Wt), [(40.0, 1.0), (12.0, 0.3)], 41) * 0.05
    grain = gaussian_filter1d(smooth_noise((Ht, Wt), [(1.0, 1.0)], 42), 14, axis=1, mode='wrap')
    grain /= grain.std()
    rings = (0.5 + 0.5 * np.sin(2 * np.pi * (v * 16.0 + warp))) ** 3
    t = np.clip(0.15 + 0.55 * rings + 0.10 * grain, 0, 1)
    light = np.array([0.60, 0.46, 0.30])
    dark = np.array([0.40, 0.27, 0.15])
    img = light[None, None] + (dark - light)[None, None] * t[..., None]
    write_exr(path, img.clip(0.1, 0.7))


# ----------------------------------------------------------------------------- scenes L, M helpers
def make_cork_texture(path):
    """Cork albedo for the cork drum of scene L: warm brown, mottled, with dark pores and a few
    pale granules.  Periodic in both directions (wrap-mode noise), so the seam of the revolved
    mesh does not show.  Linear albedo about 0.08-0.50."""
    if os.path.exists(path):
        return
    Ht, Wt = 512, 512
    mott = smooth_noise((Ht, Wt), [(14.0, 1.0), (4.0, 0.6)], 61)
    fine = smooth_noise((Ht, Wt), [(1.2, 1.0)], 62)
    pores = smooth_noise((Ht, Wt), [(2.0, 1.0)], 63)
    a = 0.30 * (1 + 0.14 * mott / np.abs(mott).max() * 2 + 0.06 * fine)
    dark = 1 / (1 + np.exp(-(pores - 1.9) * 5))       # dark pores
    pale = 1 / (1 + np.exp((pores + 2.1) * 5))        # pale granules
    a = a * (1 - 0.65 * dark) * (1 + 0.5 * pale)
    tint = np.array([1.0, 0.72, 0.45])
    write_exr(path, (a[..., None] * tint[None, None, :]).clip(0.03, 0.6))


def cylinder_uv_mesh(r, h, n_seg=160, n_cap=12, n_side=24, u_repeat=2.0):
    """Closed cylinder of radius r and height h about the local y axis, base at y = 0, with uv:
    u = u_repeat * theta / 2 pi, v = arc length along the profile (bottom pole, up the side,
    top pole) over its total length.  Sharp rims (duplicated profile points)."""
    rb = np.linspace(0.0, r, n_cap + 1)
    ys = np.linspace(0.0, h, n_side + 1)
    rho = np.concatenate([rb, np.full(n_side + 1, r), rb[::-1]])
    y = np.concatenate([np.zeros(n_cap + 1), ys, np.full(n_cap + 1, h)])
    nrho = np.concatenate([np.zeros(n_cap + 1), np.ones(n_side + 1), np.zeros(n_cap + 1)])
    ny = np.concatenate([-np.ones(n_cap + 1), np.zeros(n_side + 1), np.ones(n_cap + 1)])
    P = np.stack([rho, y], 1)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    return revolve_profile(rho, y, nrho, ny, s / s[-1], n_seg=n_seg, u_repeat=u_repeat)


def open_box_parts(size, t):
    """An open box (a cubby lying on its side): floor, ceiling, two side walls and a back wall
    of thickness t, the open face towards local +z.  Local frame: base centre at the origin.
    Returns [(centre, size)] of five boxes that touch but do not overlap (no coplanar faces
    outside)."""
    X, Y, Z = size
    return [
        ((0.0, t / 2, 0.0), [X, t, Z]),                              # floor
        ((0.0, Y - t / 2, 0.0), [X, t, Z]),                          # ceiling
        ((-X / 2 + t / 2, Y / 2, 0.0), [t, Y - 2 * t, Z]),           # left wall
        ((X / 2 - t / 2, Y / 2, 0.0), [t, Y - 2 * t, Z]),            # right wall
        ((0.0, Y / 2, -Z / 2 + t / 2), [X - 2 * t, Y - 2 * t, t]),   # back wall
    ]


# ----------------------------------------------------------------------------- scenes N, O helpers
def write_ply(path, V, N, F, weight):
    """Binary PLY with one float per-vertex attribute, written as the property 'glaze_x'.  Mitsuba's
    PLY loader reads it unchanged (floats are not sRGB-decoded) into the one-channel mesh
    attribute 'vertex_glaze', which a 'mesh_attribute' texture interpolates."""
    F = orient(V, N, F)
    hdr = ('ply\nformat binary_little_endian 1.0\ncomment written by depth_scenes/render.py\n'
           'element vertex %d\n' % len(V)
           + ''.join('property float %s\n' % c for c in ('x', 'y', 'z', 'nx', 'ny', 'nz', 'glaze_x'))
           + 'element face %d\nproperty list uchar int vertex_indices\nend_header\n' % len(F))
    vert = np.hstack([V, N, np.asarray(weight, float).reshape(-1, 1)]).astype('<f4')
    face = np.zeros(len(F), dtype=[('n', 'u1'), ('i', '<i4', (3,))])
    face['n'] = 3
    face['i'] = F
    tmp = path + '.tmp'
    with open(tmp, 'wb') as f:
        f.write(hdr.encode('ascii'))
        f.write(vert.tobytes())
        f.write(face.tobytes())
    os.replace(tmp, path)


STONEWARE_PALE = [0.46, 0.38, 0.28]       # linear albedo of the pale glaze
STONEWARE_IRON = [0.09, 0.06, 0.04]       # and of the iron speckles


def stoneware_weight(P):
    """Speckled stoneware glaze at the points P (n, 3, metres, the object's local frame), as the
    weight w in [0, 1] of the pale glaze against the iron colour (albedo (1 - w) iron + w pale):
    a soft mottle (wavelengths 3-10 cm) and a finer cloud (1-2 cm) around w = 0.82, dark iron
    speckles (3-7 mm, about 8 % of the surface) towards w = 0.  Sums of random 3-D Fourier
    modes: the pattern is seamless on any surface.  Mean linear albedo about 0.33 (red)."""
    rng = np.random.default_rng(71)

    def band(n, flo, fhi):
        dirs = rng.standard_normal((n, 3)); dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        f = dirs * rng.uniform(flo, fhi, (n, 1))
        ph0 = rng.uniform(0, 2 * np.pi, n)
        return np.cos(2 * np.pi * P @ f.T + ph0).sum(1) / math.sqrt(n / 2)

    low = band(24, 10.0, 33.0)        # cycles per metre
    mid = band(48, 50.0, 100.0)
    high = band(200, 140.0, 330.0)
    w = 0.82 + 0.09 * low + 0.04 * mid
    speck = 1 / (1 + np.exp(-(high - 1.5) * 5))
    return (w * (1 - 0.9 * speck)).clip(0.0, 1.0)


def _sd2_rbox(q, p):
    c, h = np.array(p['c']), np.array(p['h'])
    d = np.abs(q - c) - h + p['rb']
    return np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(1), 0) - p['rb']


def _sd2_trapezoid(q, p):
    """Exact distance to the symmetric trapezoid of half-widths r1 (bottom, y = y1) and r2 (top,
    y = y2) (Quilez's sdTrapezoid)."""
    he = (p['y2'] - p['y1']) / 2
    x = np.abs(q[:, 0]); y = q[:, 1] - (p['y1'] + p['y2']) / 2
    r1, r2 = p['r1'], p['r2']
    k1 = np.array([r2, he]); k2 = np.array([r2 - r1, 2 * he])
    ca = np.stack([x - np.minimum(x, np.where(y < 0, r1, r2)), np.abs(y) - he], 1)
    pp = np.stack([x, y], 1)
    t = np.clip((k1[None] - pp) @ k2 / (k2 @ k2), 0, 1)
    cb = pp - k1[None] + t[:, None] * k2[None]
    s = np.where((cb[:, 0] < 0) & (ca[:, 1] < 0), -1.0, 1.0)
    return s * np.sqrt(np.minimum((ca * ca).sum(1), (cb * cb).sum(1)))


def profile_field(prims, rho, y):
    """Signed distance (approximately: exact primitives, polynomial smooth union 'add' and smooth
    subtraction 'cut' of blend width k) of a 2-D profile in the (rho, y) half plane, evaluated
    at |rho|: revolved about the y axis it is a solid of revolution.  Negative inside."""
    q = np.stack([np.abs(np.asarray(rho, float)), np.asarray(y, float)], 1)
    d = None
    for p in prims:
        t = p['type']
        if t == 'rbox':
            di = _sd2_rbox(q, p)
        elif t == 'circle':
            di = np.linalg.norm(q - np.array(p['c']), axis=1) - p['r']
        elif t == 'ellipse':
            qq = q - np.array(p['c']); r = np.array(p['r'])
            k0 = np.linalg.norm(qq / r, axis=1)
            k1 = np.maximum(np.linalg.norm(qq / (r * r), axis=1), 1e-12)
            di = k0 * (k0 - 1) / k1
        elif t == 'trapezoid':
            di = _sd2_trapezoid(q, p)
        else:
            raise ValueError(t)
        if d is None:
            d = di
            continue
        k = p['k']
        if p['op'] == 'add':
            hm = np.clip(0.5 + 0.5 * (d - di) / k, 0, 1)
            d = d * (1 - hm) + di * hm - k * hm * (1 - hm)
        else:                                    # 'cut'
            hm = np.clip(0.5 - 0.5 * (d + di) / k, 0, 1)
            d = d * (1 - hm) - di * hm + k * hm * (1 - hm)
    return d


def profile_revolve_mesh(prims, rho_max, y_lo, y_hi, step=1e-4, spacing=5e-4, n_seg=160):
    """Mesh of the solid of revolution of a profile_field: the zero contour (marching squares on
    a grid of ``step``, over rho in [-rho_max, rho_max]) from the bottom pole to the top pole,
    resampled every ``spacing`` of arc length, each point pulled onto the zero set by Newton
    steps, its normal the field's gradient; then revolve_profile."""
    from skimage.measure import find_contours
    xs = np.arange(-rho_max, rho_max + step / 2, step)
    ys = np.arange(y_lo, y_hi + step / 2, step)
    X, Y = np.meshgrid(xs, ys, indexing='ij')
    vol = profile_field(prims, X.ravel(), Y.ravel()).reshape(X.shape)
    assert vol[0].min() > 0 and vol[-1].min() > 0 and vol[:, 0].min() > 0 and vol[:, -1].min() > 0, \
        'profile touches the grid boundary'
    cs = find_contours(vol, 0.0)
    assert len(cs) == 1, 'profile is not one closed curve (%d contours)' % len(cs)
    c = cs[0] * step + np.array([xs[0], ys[0]])
    # the half with rho > 0 (the contour is closed: its first point repeats as its last)
    c = c[:-1] if np.allclose(c[0], c[-1]) else c
    pos = c[:, 0] > 0
    starts = np.nonzero(pos & ~np.roll(pos, 1))[0]
    assert len(starts) == 1, 'profile leaves the axis %d times' % len(starts)
    c, pos = np.roll(c, -starts[0], axis=0), np.roll(pos, -starts[0])
    half = c[:np.argmin(pos)]
    if half[0, 1] > half[-1, 1]:
        half = half[::-1]
    ends = []
    for yy in (half[0, 1], half[-1, 1]):     # the two poles: the field's zero on the axis
        lo, hi = yy - 5 * step, yy + 5 * step
        f = lambda t: profile_field(prims, [0.0], [t])[0]
        inside_lo = f(lo) < 0
        for _ in range(60):
            m = 0.5 * (lo + hi)
            if (f(m) < 0) == inside_lo:
                lo = m
            else:
                hi = m
        ends.append(0.5 * (lo + hi))
    P = np.vstack([[0.0, ends[0]], half, [0.0, ends[1]]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    n = max(int(round(s[-1] / spacing)), 8)
    st = np.linspace(0, s[-1], n + 1)
    P = np.stack([np.interp(st, s, P[:, 0]), np.interp(st, s, P[:, 1])], 1)
    e = 1e-6

    def grad(Q):
        gx = (profile_field(prims, Q[:, 0] + e, Q[:, 1]) - profile_field(prims, Q[:, 0] - e, Q[:, 1])) / (2 * e)
        gy = (profile_field(prims, Q[:, 0], Q[:, 1] + e) - profile_field(prims, Q[:, 0], Q[:, 1] - e)) / (2 * e)
        return np.stack([gx, gy], 1)

    inner = P[1:-1]
    for _ in range(4):
        g = grad(inner)
        inner = inner - (profile_field(prims, inner[:, 0], inner[:, 1]) / (g * g).sum(1))[:, None] * g
    P[1:-1] = inner
    P[0, 0] = P[-1, 0] = 0.0
    assert np.all(P[1:-1, 0] > 0), 'profile points on the wrong side of the axis'
    g = grad(P)
    Nn = g / np.linalg.norm(g, axis=1, keepdims=True)
    Nn[0] = (0.0, -1.0); Nn[-1] = (0.0, 1.0)
    V, N, _, F = revolve_profile(P[:, 0], P[:, 1], Nn[:, 0], Nn[:, 1], st / st[-1], n_seg=n_seg)
    return V, N, F, P


# ----------------------------------------------------------------------------- scenes
def lathe_object(name, asset, ys, rs, base, bsdf, **lathe_kw):
    """A solid of revolution standing at ``base`` (world): its OBJ in ASSETS and its object dict."""
    V, N, F, _ = lathe_mesh(ys, rs, **lathe_kw)
    base = np.asarray(base, float)
    V, N = place(V, N, np.eye(3), base)
    f = os.path.join(ASSETS, asset)
    write_obj(f, V, N, F)
    return dict(name=name, kind='lathe', base=base.tolist(), ys=ys, rs=rs,
                verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': False, 'bsdf': bsdf})


def box_object(name, asset, size, turn_deg, center, bsdf, uv_scale=1.0):
    """A box of ``size`` turned ``turn_deg`` about the vertical, centred at ``center`` (world)."""
    Rb = rot_y(turn_deg)
    center = np.asarray(center, float)
    V, N, UV, F = box_mesh(size, uv_scale=uv_scale)
    V, N = place(V, N, Rb, center)
    f = os.path.join(ASSETS, asset)
    write_obj(f, V, N, F, UV)
    return dict(name=name, kind='box', center=center.tolist(), size=size, R=Rb.tolist(),
                verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': True, 'bsdf': bsdf})


def sphere_object(name, center, radius, bsdf):
    """An analytic sphere."""
    return dict(name=name, kind='sphere', center=center, radius=radius,
                mi={'type': 'sphere', 'center': center, 'radius': radius, 'bsdf': bsdf})


def build_scene_geometry(name):
    """Returns (objects, C). Each object: dict with mitsuba shape dict + analytic description
    (world coordinates, metres)."""
    os.makedirs(ASSETS, exist_ok=True)
    make_textures()
    objs = []
    if name == 'H':
        # aluminium vase, 0.25 m tall
        ys = [0.0, 0.02, 0.07, 0.11, 0.16, 0.20, 0.23, 0.25]
        rs = [0.040, 0.050, 0.064, 0.060, 0.038, 0.024, 0.026, 0.034]
        objs.append(lathe_object('vase_Al', 'H_vase.obj', ys, rs, [-0.010, LIFT, -0.030],
                                 {'type': 'roughconductor', 'material': 'Al', 'distribution': 'ggx', 'alpha': 0.2}))
        # chrome sphere, 0.08 m diameter
        objs.append(sphere_object('sphere_Cr', [0.095, 0.040 + LIFT, 0.050], 0.040,
                                  {'type': 'roughconductor', 'material': 'Cr', 'distribution': 'ggx', 'alpha': 0.1}))
        # copper box 0.07 m a side, turned 35 deg about the vertical
        objs.append(box_object('box_Cu', 'H_box.obj', [0.07, 0.07, 0.07], 35.0, [-0.090, 0.035 + LIFT, 0.050],
                               {'type': 'roughconductor', 'material': 'Cu', 'distribution': 'ggx', 'alpha': 0.3}))
    elif name == 'G':
        # glazed ceramic jug/vase, 0.20 m tall: blue glaze = rough dielectric coating over diffuse
        ys = [0.0, 0.015, 0.06, 0.11, 0.15, 0.18, 0.20]
        rs = [0.042, 0.052, 0.060, 0.054, 0.036, 0.032, 0.038]
        objs.append(lathe_object('vase_glaze', 'G_vase.obj', ys, rs, [0.045, LIFT, -0.040],
                                 {'type': 'roughplastic', 'distribution': 'ggx', 'alpha': 0.06, 'int_ior': 1.5,
                                  'diffuse_reflectance': {'type': 'rgb', 'value': [0.07, 0.22, 0.42]}}))
        # wooden block 0.12 x 0.05 x 0.07, procedural wood bitmap
        objs.append(box_object('block_wood', 'G_wood.obj', [0.12, 0.05, 0.07], -20.0, [-0.085, 0.025 + LIFT, -0.020],
                               {'type': 'diffuse', 'reflectance': {
                                   'type': 'bitmap', 'filename': os.path.join(ASSETS, 'wood_albedo.exr'),
                                   'filter_type': 'bilinear', 'wrap_mode': 'repeat'}}, uv_scale=0.15))
        # gold sphere, 0.07 m diameter
        objs.append(sphere_object('sphere_Au', [0.110, 0.035 + LIFT, 0.060], 0.035,
                                  {'type': 'roughconductor', 'material': 'Au', 'distribution': 'ggx', 'alpha': 0.25}))
        # dark red rubber torus lying flat
        Rt, rt = 0.036, 0.013
        tpos = np.array([-0.030, rt + LIFT, 0.085])
        V, N, F = torus_mesh(Rt, rt)
        V, N = place(V, N, np.eye(3), tpos)
        f = os.path.join(ASSETS, 'G_torus.obj')
        write_obj(f, V, N, F)
        objs.append(dict(name='torus_rubber', kind='torus', center=tpos.tolist(), R_major=Rt, r_minor=rt,
                         verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': False,
                                      'bsdf': {'type': 'roughplastic', 'distribution': 'ggx',
                                               'alpha': 0.4, 'int_ior': 1.5,
                                               'diffuse_reflectance': {'type': 'rgb', 'value': [0.20, 0.018, 0.018]}}}))
    elif name == 'I':
        # (a) glossy white ceramic mug: lathed closed body (0.105 m tall, radius 0.040-0.044 m)
        #     plus a torus-segment handle (one OBJ), white rough plastic, GGX alpha 0.1
        ys = [0.0, 0.004, 0.02, 0.06, 0.095, 0.105]
        rs = [0.037, 0.040, 0.0415, 0.043, 0.044, 0.0445]
        V1, N1, F1, prof = lathe_mesh(ys, rs)
        mbase = np.array([-0.088, LIFT, -0.030])
        V1, N1 = place(V1, N1, np.eye(3), mbase)
        hd = np.array([-math.cos(math.radians(20.0)), 0.0, math.sin(math.radians(20.0))])  # handle: left, a little toward the camera
        he = np.array([0.0, 1.0, 0.0])
        h_y, h_R, h_r, h_tmax = 0.055, 0.030, 0.0065, math.radians(110.0)
        hc = mbase + np.array([0.0, h_y, 0.0]) + hd * (float(prof(h_y)) - 0.005)
        V2, N2, F2 = torus_segment_mesh(hc, hd, he, h_R, h_r, h_tmax)
        V = np.vstack([V1, V2]); N = np.vstack([N1, N2]); F = np.vstack([F1, F2 + len(V1)])
        f = os.path.join(ASSETS, 'I_mug.obj')
        write_obj(f, V, N, F)
        objs.append(dict(name='mug_ceramic', kind='compound',
                         parts=[dict(kind='lathe', base=mbase.tolist(), ys=ys, rs=rs),
                                dict(kind='torus_seg', center=hc.tolist(), d=hd.tolist(), e=he.tolist(),
                                     R_major=h_R, r_minor=h_r, t_max=h_tmax)],
                         verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': False,
                                      'bsdf': {'type': 'roughplastic', 'distribution': 'ggx',
                                               'alpha': 0.1, 'int_ior': 1.5,
                                               'diffuse_reflectance': {'type': 'rgb', 'value': [0.80, 0.79, 0.76]}}}))
        # (b) stack of three thin books (plain diffuse boards), 0.3 mm gaps between them
        books = [  # name, size (x, y, z), centre x, z, turn about y (deg), linear albedo
            ('book_green', [0.158, 0.024, 0.114], 0.064, -0.050, -12.0, [0.035, 0.14, 0.07]),
            ('book_ochre', [0.140, 0.019, 0.098], 0.062, -0.047, -5.0, [0.42, 0.27, 0.05]),
            ('book_slate', [0.115, 0.015, 0.080], 0.066, -0.052, -19.0, [0.20, 0.25, 0.33]),
        ]
        y0 = LIFT
        for bname, size, bx, bz, turn, rgb in books:
            objs.append(box_object(bname, 'I_%s.obj' % bname, size, turn, [bx, y0 + size[1] / 2, bz],
                                   {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': rgb}}))
            y0 += size[1] + LIFT
        # (c) grey granite-like stone sphere, 0.056 m diameter, diffuse with a procedural albedo,
        #     in front of the book stack (hides part of it from the camera)
        stex = os.path.join(ASSETS, 'I_stone_albedo.exr')
        make_stone_texture(stex)
        objs.append(sphere_object('sphere_stone', [0.035, 0.028 + LIFT, 0.058], 0.028,
                                  {'type': 'diffuse', 'reflectance': {
                                      'type': 'bitmap', 'filename': stex, 'filter_type': 'bilinear',
                                      'wrap_mode': 'repeat'}}))
        # (d) satin brass cylinder, 0.042 m diameter x 0.175 m, rough conductor (GGX alpha 0.32)
        #     with RGB brass constants, in front of the mug (hides part of it).  Its height also
        #     lifts the object centre to y ~ 0.088 m, which keeps truth/near_2 (the low front
        #     light, 0.22 m from the centre) above the 5 cm light floor.
        objs.append(lathe_object('cylinder_brass', 'I_cylinder.obj', [0.0, 0.175], [0.021, 0.021],
                                 [-0.042, LIFT, 0.060],
                                 {'type': 'roughconductor', 'distribution': 'ggx', 'alpha': 0.32,
                                  'eta': {'type': 'rgb', 'value': [0.444, 0.527, 1.094]},
                                  'k': {'type': 'rgb', 'value': [3.695, 2.765, 1.829]}}, n_seg=160, n_prof=2))
    elif name == 'J':
        # (a) terracotta flowerpot, 0.118 m tall, 0.13 m across the rim band: closed lathe,
        #     orange-brown diffuse under a rough plastic coat (GGX alpha 0.5)
        ys = [0.0, 0.004, 0.090, 0.094, 0.100, 0.112, 0.118]
        rs = [0.040, 0.042, 0.057, 0.063, 0.065, 0.065, 0.062]
        objs.append(lathe_object('pot_terracotta', 'J_pot.obj', ys, rs, [0.070, LIFT, -0.055],
                                 {'type': 'roughplastic', 'distribution': 'ggx', 'alpha': 0.5, 'int_ior': 1.5,
                                  'diffuse_reflectance': {'type': 'rgb', 'value': [0.42, 0.16, 0.075]}}))
        # (b) black lacquered box (tea caddy) 0.068 x 0.170 x 0.068 standing upright, turned 28 deg:
        #     near-black base under a polished coat (GGX alpha 0.05).  Its height lifts the object
        #     centre to y ~ 0.085 m, which keeps truth/near_2 above the 5 cm light floor.
        objs.append(box_object('box_lacquer', 'J_box.obj', [0.068, 0.170, 0.068], 28.0, [-0.090, 0.085 + LIFT, -0.050],
                               {'type': 'roughplastic', 'distribution': 'ggx', 'alpha': 0.05, 'int_ior': 1.5,
                                'diffuse_reflectance': {'type': 'rgb', 'value': [0.012, 0.011, 0.010]}}))
        # (c) pale wooden bowl, 0.134 m across, 6 mm wall, rounded rim, tipped 32 deg towards the
        #     camera (opening up and forward, so its inside shows), diffuse with a pale-wood
        #     texture; in front of the box and the pot (hides the foot of the box)
        wtex = os.path.join(ASSETS, 'J_palewood_albedo.exr')
        make_pale_wood_texture(wtex)
        bowl = dict(a=0.064, b=0.050, phi_max=math.radians(78.0), half_thickness=0.003)
        V, N, UV, F = bowl_mesh(bowl)
        Rw = rot_y(15.0) @ rot_x(32.0)
        V, N = place(V, N, Rw, np.zeros(3))
        worg = np.array([-0.035, LIFT - V[:, 1].min(), 0.060])
        V = V + worg
        f = os.path.join(ASSETS, 'J_bowl.obj')
        write_obj(f, V, N, F, UV)
        bowl.update(name='bowl_wood', kind='bowl', origin=worg.tolist(), R=Rw.tolist(), verts=V,
                    mi={'type': 'obj', 'filename': f, 'face_normals': False,
                        'bsdf': {'type': 'diffuse', 'reflectance': {
                            'type': 'bitmap', 'filename': wtex, 'filter_type': 'bilinear', 'wrap_mode': 'repeat'}}})
        objs.append(bowl)
        # (d) satin silver sphere, 0.044 m diameter (GGX alpha 0.25), front right, hides part of
        #     the foot of the pot
        objs.append(sphere_object('sphere_Ag', [0.095, 0.022 + LIFT, 0.075], 0.022,
                                  {'type': 'roughconductor', 'material': 'Ag', 'distribution': 'ggx', 'alpha': 0.25}))
    elif name == 'K':
        # (a) tall green glass-glazed bottle, 0.205 m (lathe), GGX alpha 0.08 coat over green, with
        #     (a') a round glass stopper (analytic sphere, r 0.012 m, 4 mm sunk into the neck),
        #     the same glaze.  The height lifts the object centre to y ~ 0.113 m.
        glaze = {'type': 'roughplastic', 'distribution': 'ggx', 'alpha': 0.08, 'int_ior': 1.5,
                 'diffuse_reflectance': {'type': 'rgb', 'value': [0.025, 0.17, 0.055]}}
        ys = [0.0, 0.003, 0.020, 0.100, 0.125, 0.145, 0.160, 0.195, 0.200, 0.205]
        rs = [0.030, 0.033, 0.034, 0.034, 0.030, 0.018, 0.011, 0.010, 0.012, 0.0115]
        objs.append(lathe_object('bottle_glass', 'K_bottle.obj', ys, rs, [0.040, LIFT, -0.060], dict(glaze),
                                 n_prof=300))
        objs.append(sphere_object('stopper_glass', [0.040, 0.205 + 0.008 + LIFT, -0.060], 0.012, dict(glaze)))
        # (b) matte white plaster bust, 0.135 m tall: smooth union of a rounded pedestal, shoulders,
        #     neck, head, nose and a bun (implicit surface, marching cubes), turned 20 deg
        prims = [
            dict(type='rcyl', c=[0.0, 0.011, 0.0], ra=0.030, hh=0.011, rb=0.004, k=0.0),
            dict(type='ellipsoid', c=[0.0, 0.046, 0.0], r=[0.046, 0.024, 0.024], k=0.008),
            dict(type='capsule', a=[0.0, 0.060, 0.0], b=[0.0, 0.090, 0.002], r=0.012, k=0.010),
            dict(type='ellipsoid', c=[0.0, 0.107, 0.004], r=[0.021, 0.027, 0.024], k=0.008),
            dict(type='ellipsoid', c=[0.0, 0.105, 0.027], r=[0.004, 0.008, 0.006], k=0.003),
            dict(type='ellipsoid', c=[0.0, 0.117, -0.017], r=[0.014, 0.013, 0.012], k=0.005),
        ]
        V, N, F = implicit_mesh(prims, [-0.052, -0.003, -0.036], [0.052, 0.140, 0.040], 0.0007)
        Rq = rot_y(20.0)
        qorg = np.array([-0.070, LIFT - V[:, 1].min(), -0.035])
        V, N = place(V, N, Rq, qorg)
        f = os.path.join(ASSETS, 'K_bust.obj')
        write_obj(f, V, N, F)
        objs.append(dict(name='bust_plaster', kind='implicit', prims=prims, origin=qorg.tolist(), R=Rq.tolist(),
                         verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': False,
                                      'bsdf': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': [0.78, 0.77, 0.74]}}}))
        # (c) red plastic cube, 0.055 m, edges rounded to 8 mm, GGX alpha 0.2, turned -30 deg,
        #     front right: hides the foot of the bottle
        size, rr = [0.055, 0.055, 0.055], 0.008
        Rc = rot_y(-30.0)
        cpos = np.array([0.075, 0.0275 + LIFT, 0.035])
        V, N, F = roundbox_mesh(size, rr)
        V, N = place(V, N, Rc, cpos)
        f = os.path.join(ASSETS, 'K_cube.obj')
        write_obj(f, V, N, F)
        objs.append(dict(name='cube_red', kind='roundbox', center=cpos.tolist(), size=size, radius=rr, R=Rc.tolist(),
                         verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': False,
                                      'bsdf': {'type': 'roughplastic', 'distribution': 'ggx',
                                               'alpha': 0.2, 'int_ior': 1.5,
                                               'diffuse_reflectance': {'type': 'rgb', 'value': [0.45, 0.025, 0.02]}}}))
        # (d) copper ring standing upright on its rim (torus R 0.036, r 0.010, 0.092 m across),
        #     its axis turned 50 deg from the camera direction; front left, hides the bust's base
        Rt_, rt_ = 0.036, 0.010
        Rr = rot_y(50.0) @ rot_x(90.0)
        rpos = np.array([-0.040, Rt_ + rt_ + LIFT, 0.060])
        V, N, F = torus_mesh(Rt_, rt_)
        V, N = place(V, N, Rr, rpos)
        f = os.path.join(ASSETS, 'K_ring.obj')
        write_obj(f, V, N, F)
        objs.append(dict(name='ring_Cu', kind='torus_axis', center=rpos.tolist(), axis=(Rr @ [0.0, 1.0, 0.0]).tolist(),
                         R_major=Rt_, r_minor=rt_,
                         verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': False,
                                      'bsdf': {'type': 'roughconductor', 'material': 'Cu',
                                               'distribution': 'ggx', 'alpha': 0.15}}))
    elif name == 'L':
        # (a) open box lying on its side (a cubby), opening towards the camera, turned 25 deg so
        #     that it opens to the right, towards the other objects: 0.13 x 0.10 x 0.09 m, 6 mm
        #     walls, five touching boxes; pale blue-grey matte paint (diffuse)
        Rb = rot_y(25.0)
        cbase = np.array([-0.075, LIFT, -0.030])
        parts, Vs, Ns, Fs, nv = [], [], [], [], 0
        for pc, ps in open_box_parts([0.13, 0.10, 0.09], 0.006):
            pcw = cbase + Rb @ np.array(pc)
            V, N, _, F = box_mesh(ps)
            V, N = place(V, N, Rb, pcw)
            parts.append(dict(kind='box', center=pcw.tolist(), size=ps, R=Rb.tolist()))
            Vs.append(V); Ns.append(N); Fs.append(F + nv); nv += len(V)
        V, N, F = np.vstack(Vs), np.vstack(Ns), np.vstack(Fs)
        f = os.path.join(ASSETS, 'L_cubby.obj')
        write_obj(f, V, N, F)
        objs.append(dict(name='cubby_painted', kind='compound', parts=parts, verts=V,
                         mi={'type': 'obj', 'filename': f, 'face_normals': True,
                             'bsdf': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': [0.50, 0.53, 0.57]}}}))
        # (b) satin nickel sphere, 0.054 m diameter (GGX alpha 0.38), inside the cubby on its
        #     floor, in the right half near the opening: lit by and lighting the inner walls
        rs_ = 0.027
        scw = cbase + Rb @ np.array([0.022, 0.006 + LIFT + rs_, 0.006])
        objs.append(sphere_object('sphere_Ni', [round(float(x), 6) for x in scw], rs_,
                                  {'type': 'roughconductor', 'material': 'Ni_palik', 'distribution': 'ggx',
                                   'alpha': 0.38}))
        # (c) glossy mustard-yellow pepper mill, 0.185 m (lathe with a waist), GGX alpha 0.15 coat;
        #     right back, beside the cubby's opening.  Its height lifts the object centre to
        #     y ~ 0.093 m, which keeps truth/near_2 above the 5 cm light floor.
        ys = [0.0, 0.006, 0.030, 0.070, 0.100, 0.125, 0.150, 0.165, 0.178, 0.185]
        rs = [0.027, 0.030, 0.031, 0.024, 0.022, 0.026, 0.030, 0.024, 0.012, 0.006]
        objs.append(lathe_object('mill_mustard', 'L_mill.obj', ys, rs, [0.075, LIFT, -0.045],
                                 {'type': 'roughplastic', 'distribution': 'ggx', 'alpha': 0.15, 'int_ior': 1.5,
                                  'diffuse_reflectance': {'type': 'rgb', 'value': [0.50, 0.33, 0.06]}},
                                 n_prof=300))
        # (d) cork drum, 0.070 m diameter x 0.050 m, diffuse with a procedural cork albedo; front,
        #     in front of the foot of the mill (hides part of it) and facing the cubby's opening
        ctex = os.path.join(ASSETS, 'L_cork_albedo.exr')
        make_cork_texture(ctex)
        kbase = np.array([0.035, LIFT, 0.060])
        V, N, UV, F = cylinder_uv_mesh(0.035, 0.050)
        V, N = place(V, N, np.eye(3), kbase)
        f = os.path.join(ASSETS, 'L_cork.obj')
        write_obj(f, V, N, F, UV)
        objs.append(dict(name='drum_cork', kind='lathe', base=kbase.tolist(), ys=[0.0, 0.050], rs=[0.035, 0.035],
                         verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': False,
                                      'bsdf': {'type': 'diffuse', 'reflectance': {
                                          'type': 'bitmap', 'filename': ctex, 'filter_type': 'bilinear',
                                          'wrap_mode': 'repeat'}}}))
    elif name == 'M':
        # one sage-green plastic vase, 0.285 m tall, 0.16 m across the belly: closed lathe with a
        # belly, a narrow neck and a flared lip (non-convex profile); mid-albedo diffuse base under
        # a GGX alpha 0.22 coat.  Nothing else on the table.
        ys = [0.0, 0.005, 0.030, 0.080, 0.130, 0.180, 0.215, 0.245, 0.270, 0.285]
        rs = [0.050, 0.055, 0.068, 0.080, 0.070, 0.042, 0.033, 0.040, 0.060, 0.066]
        objs.append(lathe_object('vase_sage', 'M_vase.obj', ys, rs, [0.0, LIFT, 0.0],
                                 {'type': 'roughplastic', 'distribution': 'ggx', 'alpha': 0.22, 'int_ior': 1.5,
                                  'diffuse_reflectance': {'type': 'rgb', 'value': [0.28, 0.38, 0.27]}},
                                 n_prof=300))
    elif name == 'N':
        # one speckled-stoneware teapot, 0.29 m from the spout's tip to the back of the handle,
        # 0.18 m tall: smooth union of a foot ring, a squat ellipsoidal body, a lid, a knob, a
        # two-part spout (capsules) rising to the right and a ring handle on the left (a torus
        # half buried in the body: a through-hole); implicit surface, marching cubes.  Turned
        # -25 deg about the vertical (spout towards the camera, handle away).  Speckled
        # stoneware glaze: a blend of two rough plastics (the same GGX alpha 0.4 coat over a
        # pale and an iron-dark diffuse base) weighted per vertex by stoneware_weight (3-D
        # procedural; mid albedo, about 0.33 red on average).  Nothing else on the table.
        prims = [
            dict(type='rcyl', c=[0.0, 0.007, 0.0], ra=0.056, hh=0.007, rb=0.003, k=0.0),
            dict(type='ellipsoid', c=[0.0, 0.078, 0.0], r=[0.086, 0.068, 0.086], k=0.012),
            dict(type='ellipsoid', c=[0.0, 0.142, 0.0], r=[0.048, 0.016, 0.048], k=0.006),
            dict(type='ellipsoid', c=[0.0, 0.166, 0.0], r=[0.013, 0.012, 0.013], k=0.006),
            dict(type='capsule', a=[0.055, 0.060, 0.0], b=[0.118, 0.112, 0.0], r=0.016, k=0.008),
            dict(type='capsule', a=[0.118, 0.112, 0.0], b=[0.140, 0.146, 0.0], r=0.010, k=0.006),
            dict(type='torus', c=[-0.090, 0.088, 0.0], axis=[0.0, 0.0, 1.0], R=0.042, r=0.010, k=0.008),
        ]
        V, N, F = implicit_mesh(prims, [-0.150, -0.003, -0.092], [0.160, 0.185, 0.092], 0.0008)
        glaze = stoneware_weight(V)
        coat = {'type': 'roughplastic', 'distribution': 'ggx', 'alpha': 0.4, 'int_ior': 1.5}
        Rq = rot_y(-25.0)
        qorg = np.array([0.0, LIFT - V[:, 1].min(), 0.0])
        V, N = place(V, N, Rq, qorg)
        f = os.path.join(ASSETS, 'N_teapot.ply')
        write_ply(f, V, N, F, glaze)
        objs.append(dict(name='teapot_stoneware', kind='implicit', prims=prims, origin=qorg.tolist(), R=Rq.tolist(),
                         verts=V, mi={'type': 'ply', 'filename': f, 'face_normals': False,
                                      'bsdf': {'type': 'blendbsdf',
                                               'weight': {'type': 'mesh_attribute', 'name': 'vertex_glaze'},
                                               'bsdf_0': dict(coat, diffuse_reflectance={'type': 'rgb', 'value': STONEWARE_IRON}),
                                               'bsdf_1': dict(coat, diffuse_reflectance={'type': 'rgb', 'value': STONEWARE_PALE})}}))
    elif name == 'O':
        # one tungsten chess-piece-like turned finial, 0.298 m tall, 0.124 m across the plinth:
        # solid of revolution of a 2-D profile (rounded plinth and step, a deep groove 22 mm deep
        # under a bead, a tapering stem, two collars with a 19 mm deep groove between them, an
        # ovoid head cut by a narrow ring slot 12 mm deep, a ball on top); rough conductor,
        # Mitsuba's tungsten (W) spectral constants, GGX alpha 0.3.  Nothing else on the table.
        prims = [
            dict(type='rbox', c=[0.0, 0.011], h=[0.062, 0.011], rb=0.004),                     # plinth
            dict(type='rbox', c=[0.0, 0.030], h=[0.052, 0.009], rb=0.004, op='add', k=0.002),  # step
            dict(type='rbox', c=[0.0, 0.045], h=[0.030, 0.008], rb=0.0, op='add', k=0.002),    # groove neck
            dict(type='circle', c=[0.043, 0.062], r=0.012, op='add', k=0.002),                 # bead
            dict(type='trapezoid', y1=0.050, y2=0.196, r1=0.040, r2=0.019, op='add', k=0.006),  # stem
            dict(type='rbox', c=[0.0, 0.199], h=[0.044, 0.0055], rb=0.0035, op='add', k=0.003),  # collar 1
            dict(type='rbox', c=[0.0, 0.210], h=[0.017, 0.010], rb=0.0, op='add', k=0.002),    # collar neck
            dict(type='rbox', c=[0.0, 0.2195], h=[0.036, 0.0045], rb=0.003, op='add', k=0.003),  # collar 2
            dict(type='ellipse', c=[0.0, 0.249], r=[0.034, 0.029], op='add', k=0.004),         # head
            dict(type='rbox', c=[0.036, 0.250], h=[0.014, 0.004], rb=0.0035, op='cut', k=0.0015),  # slot
            dict(type='circle', c=[0.0, 0.288], r=0.010, op='add', k=0.004),                   # ball
        ]
        V, N, F, prof = profile_revolve_mesh(prims, 0.070, -0.004, 0.304)
        obase = np.array([0.0, LIFT - prof[0, 1], 0.0])
        V, N = place(V, N, np.eye(3), obase)
        f = os.path.join(ASSETS, 'O_finial.obj')
        write_obj(f, V, N, F)
        objs.append(dict(name='finial_W', kind='revolve', prims=prims, base=obase.tolist(),
                         verts=V, mi={'type': 'obj', 'filename': f, 'face_normals': False,
                                      'bsdf': {'type': 'roughconductor', 'material': 'W',
                                               'distribution': 'ggx', 'alpha': 0.3}}))
    else:
        raise SystemExit('unknown scene ' + name)
    # object centre: centre of the axis-aligned bounding box of all objects, rounded to 1 mm
    pts = []
    for o in objs:
        if o['kind'] == 'sphere':
            c, r = np.array(o['center']), o['radius']
            pts += [c - r, c + r]
        else:
            pts.append(o['verts'])
    pts = np.vstack([np.atleast_2d(p) for p in pts])
    C = np.round((pts.min(0) + pts.max(0)) / 2, 3)
    return objs, C


def sdf_object(o, P):
    """Approximate unsigned distance (m) from world points P (n,3) to the object's surface."""
    P = np.atleast_2d(P)
    if o['kind'] == 'sphere':
        return np.abs(np.linalg.norm(P - np.array(o['center']), axis=1) - o['radius'])
    if o['kind'] == 'box':
        R = np.array(o['R'])
        q = (P - np.array(o['center'])) @ R   # world -> local
        h = np.array(o['size']) / 2
        d = np.abs(q) - h
        outside = np.linalg.norm(np.maximum(d, 0), axis=1)
        inside = np.minimum(d.max(1), 0)
        return np.abs(outside + inside)
    if o['kind'] == 'torus':
        q = P - np.array(o['center'])
        rho = np.hypot(q[:, 0], q[:, 2])
        return np.abs(np.hypot(rho - o['R_major'], q[:, 1]) - o['r_minor'])
    if o['kind'] == 'lathe':
        from scipy.interpolate import PchipInterpolator
        prof = PchipInterpolator(o['ys'], o['rs'])
        dprof = prof.derivative()
        q = P - np.array(o['base'])
        rho = np.hypot(q[:, 0], q[:, 2])
        y = q[:, 1]
        Ht = o['ys'][-1]
        yc = np.clip(y, 0, Ht)
        side = np.abs(rho - prof(yc)) / np.sqrt(1 + dprof(yc) ** 2)
        side = np.where((y >= 0) & (y <= Ht), side, np.inf)
        top = np.where(rho <= prof(Ht) + 1e-4, np.abs(y - Ht), np.inf)
        bot = np.where(rho <= prof(0.0) + 1e-4, np.abs(y), np.inf)
        return np.minimum(np.minimum(side, top), bot)
    if o['kind'] == 'torus_seg':
        return np.abs(_torus_seg_axis_dist(o, P) - o['r_minor'])
    if o['kind'] == 'compound':
        return np.min([sdf_object(q, P) for q in o['parts']], axis=0)
    if o['kind'] == 'bowl':
        return np.abs(_bowl_mid_dist(o, P) - o['half_thickness'])
    if o['kind'] == 'roundbox':
        q = (P - np.array(o['center'])) @ np.array(o['R'])
        d = np.abs(q) - (np.array(o['size']) / 2 - o['radius'])
        return np.abs(np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(1), 0) - o['radius'])
    if o['kind'] == 'torus_axis':
        q = P - np.array(o['center'])
        h = q @ np.array(o['axis'])
        rho = np.linalg.norm(q - h[:, None] * np.array(o['axis'])[None], axis=1)
        return np.abs(np.hypot(rho - o['R_major'], h) - o['r_minor'])
    if o['kind'] == 'implicit':
        return np.abs(implicit_field(o['prims'], (P - np.array(o['origin'])) @ np.array(o['R'])))
    if o['kind'] == 'revolve':
        q = P - np.array(o['base'])
        return np.abs(profile_field(o['prims'], np.hypot(q[:, 0], q[:, 2]), q[:, 1]))
    raise ValueError(o['kind'])


def _torus_seg_axis_dist(o, P):
    """Distance from P to the centre line (arc |t| <= t_max) of a torus segment."""
    c, d, e = (np.array(o[k], float) for k in ('center', 'd', 'e'))
    q = np.atleast_2d(P) - c
    t = np.clip(np.arctan2(q @ e, q @ d), -o['t_max'], o['t_max'])
    cl = o['R_major'] * (np.cos(t)[:, None] * d + np.sin(t)[:, None] * e)
    return np.linalg.norm(q - cl, axis=1)


def inside_object(o, P):
    """True where world points P lie inside the (closed) object."""
    P = np.atleast_2d(P)
    if o['kind'] == 'sphere':
        return np.linalg.norm(P - np.array(o['center']), axis=1) < o['radius']
    if o['kind'] == 'box':
        q = (P - np.array(o['center'])) @ np.array(o['R'])
        return np.all(np.abs(q) < np.array(o['size']) / 2, axis=1)
    if o['kind'] == 'torus':
        q = P - np.array(o['center'])
        rho = np.hypot(q[:, 0], q[:, 2])
        return np.hypot(rho - o['R_major'], q[:, 1]) < o['r_minor']
    if o['kind'] == 'lathe':
        from scipy.interpolate import PchipInterpolator
        prof = PchipInterpolator(o['ys'], o['rs'])
        q = P - np.array(o['base'])
        rho = np.hypot(q[:, 0], q[:, 2])
        y = q[:, 1]
        Ht = o['ys'][-1]
        return (y > 0) & (y < Ht) & (rho < prof(np.clip(y, 0, Ht)))
    if o['kind'] == 'torus_seg':
        return _torus_seg_axis_dist(o, P) < o['r_minor']
    if o['kind'] == 'compound':
        return np.any([inside_object(q, P) for q in o['parts']], axis=0)
    if o['kind'] == 'bowl':
        return _bowl_mid_dist(o, P) < o['half_thickness']
    if o['kind'] == 'roundbox':
        q = (P - np.array(o['center'])) @ np.array(o['R'])
        d = np.abs(q) - (np.array(o['size']) / 2 - o['radius'])
        return np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(1), 0) < o['radius']
    if o['kind'] == 'torus_axis':
        q = P - np.array(o['center'])
        h = q @ np.array(o['axis'])
        rho = np.linalg.norm(q - h[:, None] * np.array(o['axis'])[None], axis=1)
        return np.hypot(rho - o['R_major'], h) < o['r_minor']
    if o['kind'] == 'implicit':
        return implicit_field(o['prims'], (P - np.array(o['origin'])) @ np.array(o['R'])) < 0
    if o['kind'] == 'revolve':
        q = P - np.array(o['base'])
        return profile_field(o['prims'], np.hypot(q[:, 0], q[:, 2]), q[:, 1]) < 0
    raise ValueError(o['kind'])


def camera_pose(C):
    e = math.radians(CAM_ELEV_DEG)
    O = C + CAM_DIST * np.array([0.0, math.sin(e), math.cos(e)])
    f = (C - O) / np.linalg.norm(C - O)
    right = np.cross(f, [0.0, 1.0, 0.0]); right /= np.linalg.norm(right)
    down = np.cross(f, right)
    R_cw = np.stack([right, down, f])   # rows: OpenCV camera axes in world coords
    return O, R_cw


def intrinsics():
    fx = (W / 2) / math.tan(math.radians(HFOV_DEG) / 2)
    return dict(fx=fx, fy=fx, cx=W / 2 - 0.5, cy=H / 2 - 0.5)


def sphere_cap_points(C, R, n, min_world_y):
    """n points spread evenly (Fibonacci spiral, equal-area) over the part of the sphere
    |p - C| = R with world y >= min_world_y."""
    ymin = (min_world_y - C[1]) / R
    ymin = max(-1.0, ymin)
    golden = math.pi * (3 - math.sqrt(5))
    out = []
    for i in range(n):
        y = 1 - (i + 0.5) / n * (1 - ymin)
        s = math.sqrt(max(0.0, 1 - y * y))
        phi = i * golden
        out.append(C + R * np.array([s * math.cos(phi), y, s * math.sin(phi)]))
    return np.array(out)


def near_lights(C):
    dirs = [(-1.0, 0.9, 1.0),    # upper left front
            (1.0, 1.1, 0.0),     # upper right
            (0.15, -0.12, 1.0),  # low front
            (-0.6, 1.6, -0.8)]   # high back-left
    dist = [0.20, 0.20, 0.22, 0.20]
    rel = [0.12, 0.12, 0.12, 0.35]   # intensity relative to one dataset light (back light: brighter)
    out = []
    for d, r, k in zip(dirs, dist, rel):
        d = np.array(d) / np.linalg.norm(d)
        out.append((C + r * d, k))
    return out


def mi_scene_dict(objs, C, spp, with_env=True, only_objects=False):
    import mitsuba as mi
    T = mi.ScalarTransform4f
    O, _ = camera_pose(C)
    d = {'type': 'scene'}
    d['integrator'] = {'type': 'path', 'max_depth': MAX_DEPTH, 'rr_depth': MAX_DEPTH, 'hide_emitters': True}
    d['sensor'] = {
        'type': 'perspective', 'fov': HFOV_DEG, 'fov_axis': 'x',
        'near_clip': 0.01, 'far_clip': 100.0,
        'to_world': T().look_at(origin=O.tolist(), target=C.tolist(), up=[0, 1, 0]),
        'film': {'type': 'hdrfilm', 'width': W, 'height': H, 'rfilter': {'type': 'box'},
                 'pixel_format': 'rgb', 'component_format': 'float32'},
        'sampler': {'type': 'multijitter', 'sample_count': spp},
    }
    if not only_objects:
        zw = C[2] - WALL_DIST
        # table top: y = 0, x in [-1.5, 1.5], z from the wall to 2 m in front of it... 2.9 m
        d['table'] = {'type': 'rectangle',
                      'to_world': T().translate([0, 0, zw + 1.45]) @ T().rotate([1, 0, 0], -90) @ T().scale([1.5, 1.45, 1]),
                      'bsdf': {'type': 'diffuse', 'reflectance': {
                          'type': 'bitmap', 'filename': os.path.join(ASSETS, 'table_albedo.exr'),
                          'filter_type': 'bilinear'}}}
        d['wall'] = {'type': 'rectangle',
                     'to_world': T().translate([0, 1.0, zw]) @ T().scale([1.5, 1.0, 1]),
                     'bsdf': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': 0.65}}}
        d['light'] = {'type': 'point', 'position': [0.0, 1.0, 0.0],
                      'intensity': {'type': 'rgb', 'value': 1.0}}
    for o in objs:
        d[o['name']] = dict(o['mi'])
    return d


def cam_from_world(P, O, R_cw):
    return (np.atleast_2d(P) - O) @ R_cw.T


def world_from_cam(Pc, O, R_cw):
    return np.atleast_2d(Pc) @ R_cw + O


# ----------------------------------------------------------------------------- main
def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--scene', required=True, choices=['H', 'G', 'I', 'J', 'K', 'L', 'M', 'N', 'O'])
    ap.add_argument('--out', required=True)
    ap.add_argument('--spp', type=int, default=64)
    ap.add_argument('--variant', default='auto')
    ap.add_argument('--intensity', type=float, default=None,
                    help='Mitsuba point-light intensity (W/sr, white) of the dataset light')
    ap.add_argument('--parts', default='depth,outer,inner,truth',
                    help='comma list of what to (re)write: depth,outer,inner,truth (default all)')
    ap.add_argument('--calibrate', action='store_true',
                    help='only print object-pixel statistics for a few outer lights at I=1')
    args = ap.parse_args()

    variant = pick_variant(args.variant)
    import mitsuba as mi
    mi.set_variant(variant)
    mi.set_log_level(mi.LogLevel.Warn)

    # default dataset-light intensity per scene (chosen with --calibrate, see report; L to O: the
    # median over lights of the object pixels' 99.5th percentile at I = 1, times I, about 1.35)
    I_DS = {'H': 0.3, 'G': 1.0, 'I': 1.5, 'J': 2.4, 'K': 1.0, 'L': 2.2, 'M': 2.5,
            'N': 4.1, 'O': 1.0}[args.scene] if args.intensity is None else args.intensity

    objs, C = build_scene_geometry(args.scene)
    O, R_cw = camera_pose(C)
    K = intrinsics()
    Km = np.array([[K['fx'], 0, K['cx']], [0, K['fy'], K['cy']], [0, 0, 1.0]])

    t0 = time.time()
    scene = mi.load_dict(mi_scene_dict(objs, C, args.spp))
    obj_scene = mi.load_dict(mi_scene_dict(objs, C, args.spp, only_objects=True))
    params = mi.traverse(scene)
    print('scene loaded in %.2f s, variant %s, C = %s, O = %s' % (time.time() - t0, variant, C, O))

    Pt = mi.Point3f if variant.startswith('llvm') else mi.ScalarPoint3f
    Col = mi.Color3f if variant.startswith('llvm') else mi.ScalarColor3f

    def render(pos_world, inten, seed):
        params['light.position'] = Pt(*[float(x) for x in pos_world])
        params['light.intensity.value'] = Col(inten, inten, inten)
        params.update()
        img = np.array(mi.render(scene, spp=args.spp, seed=seed), dtype=np.float32)
        if img.shape != (H, W, 3) or not np.all(np.isfinite(img)):
            raise RuntimeError('bad render (shape %s or non-finite values)' % (img.shape,))
        return img

    # --- exact geometry: pixel-centre rays built from K (OpenCV convention) ---------------
    uu, vv = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    dc = np.stack([uu.ravel(), vv.ravel(), np.ones(W * H)], 1) @ np.linalg.inv(Km).T   # z = 1
    dcn = dc / np.linalg.norm(dc, axis=1, keepdims=True)
    dw = dcn @ R_cw                                                                  # world dirs

    def trace(sc):
        if variant.startswith('llvm'):
            ray = mi.Ray3f(o=mi.Point3f(*[float(x) for x in O]),
                           d=mi.Vector3f(dw[:, 0].astype(np.float32), dw[:, 1].astype(np.float32), dw[:, 2].astype(np.float32)))
            si = sc.ray_intersect(ray)
            t = np.array(si.t, dtype=np.float64)
            ok = np.array(si.is_valid(), dtype=bool)
        else:
            t = np.full(W * H, np.inf); ok = np.zeros(W * H, bool)
            for i in range(W * H):
                si = sc.ray_intersect(mi.Ray3f(mi.ScalarPoint3f(*O), mi.ScalarVector3f(*dw[i])))
                ok[i] = si.is_valid(); t[i] = si.t
        t = np.where(ok, t, np.inf)
        return t, ok

    t_full, ok_full = trace(scene)
    t_obj, ok_obj = trace(obj_scene)
    zdepth = np.where(ok_full, t_full * dcn[:, 2], np.inf).reshape(H, W).astype(np.float32)
    mask = (ok_obj & (np.abs(t_obj - t_full) < 1e-5)).reshape(H, W)

    if args.calibrate:
        pts = sphere_cap_points(C, R_OUTER, N_OUTER, LIGHT_MIN_HEIGHT)
        stats = []
        for i in range(0, N_OUTER, 14):
            t = time.time()
            img = render(pts[i], 1.0, i)
            m = img[mask].max(1)
            stats.append((i, time.time() - t, m.max(), np.percentile(m, 99.5), np.percentile(m, 99), m.mean()))
            print('light %3d  %.2fs  max %.3f  p99.5 %.3f  p99 %.3f  mean %.4f' % stats[-1])
        s = np.array(stats)
        print('median over lights: max %.3f p99.5 %.3f p99 %.3f mean %.4f' % tuple(np.median(s[:, 2:], 0)))
        return

    out = os.path.abspath(args.out)
    for sub in ('outer/img', 'inner/img', 'truth'):
        os.makedirs(os.path.join(out, sub), exist_ok=True)
    parts = set(args.parts.split(','))
    if 'depth' in parts:
        write_exr(os.path.join(out, 'depth_true.exr'), zdepth)

    from PIL import Image
    Cc = cam_from_world(C, O, R_cw)[0]
    meta_common = {
        'renderer': 'Mitsuba %s, variant %s, path tracer max_depth %d, no Russian roulette, %d spp, box pixel filter, multijitter sampler'
                    % (mi.__version__, variant, MAX_DEPTH, args.spp),
        'light_source': {'type': 'isotropic point light (Mitsuba "point")', 'mitsuba_intensity_W_per_sr_rgb': [I_DS] * 3,
                         'note': 'every image of outer/ and inner/ was rendered with this same source; '
                                 'per-light "intensity" is therefore 1.0 (relative) throughout'},
        'world_to_camera': {'R': R_cw.tolist(), 'camera_centre_world': O.tolist(),
                            'note': 'p_cam = R (p_world - camera_centre_world); world: y up, table top y = 0'},
    }
    timings = []
    for tag, Rs, Ns, seed0 in (('outer', R_OUTER, N_OUTER, 0), ('inner', R_INNER, N_INNER, 100000)):
        if tag not in parts:
            continue
        dd = os.path.join(out, tag)
        Image.fromarray((mask * 255).astype(np.uint8), mode='L').save(os.path.join(dd, 'mask.png'))
        pts = sphere_cap_points(C, Rs, Ns, LIGHT_MIN_HEIGHT)
        lights = []
        for i, p in enumerate(pts):
            t = time.time()
            img = render(p, I_DS, seed0 + i)
            rel = 'img/light_%03d.exr' % i
            write_exr(os.path.join(dd, rel), img)
            timings.append(time.time() - t)
            pc = cam_from_world(p, O, R_cw)[0]
            lights.append({'image': rel, 'position': [round(float(x), 9) for x in pc], 'intensity': 1.0})
            if i % 40 == 0:
                print('%s %3d/%d  %.2f s/image' % (tag, i, Ns, timings[-1]), flush=True)
        ds = {'format': 'vidcomp.dataset/1', 'width': W, 'height': H,
              'intrinsics': {k: float(v) for k, v in K.items()},
              'color': 'linear',
              'light_surface': {'kind': 'sphere', 'center': [round(float(x), 9) for x in Cc], 'radius': Rs},
              'lights': lights,
              'mask': 'mask.png'}
        ds.update(meta_common)
        tmp = os.path.join(dd, 'dataset.json.tmp')
        with open(tmp, 'w') as f:
            json.dump(ds, f, indent=1)
        os.replace(tmp, os.path.join(dd, 'dataset.json'))

    truth_info = []
    for k, (p, rel) in enumerate(near_lights(C)):
        if 'truth' not in parts:
            break
        img = render(p, I_DS * rel, 200000 + k)
        write_exr(os.path.join(out, 'truth', 'near_%d.exr' % k), img)
        pc = cam_from_world(p, O, R_cw)[0]
        lj = {'lights': [{'type': 'point', 'position': [round(float(x), 9) for x in pc], 'intensity': rel}]}
        with open(os.path.join(out, 'truth', 'near_%d.json' % k), 'w') as f:
            json.dump(lj, f, indent=1)
        truth_info.append({'file': 'near_%d.json' % k, 'position_cam': pc.tolist(), 'position_world': p.tolist(),
                           'distance_from_centre': float(np.linalg.norm(p - C)), 'intensity_relative': rel,
                           'mitsuba_intensity_W_per_sr': I_DS * rel})

    info = {'scene': args.scene, 'object_centre_world': C.tolist(), 'object_centre_cam': Cc.tolist(),
            'camera_centre_world': O.tolist(), 'R_world_to_cam': R_cw.tolist(), 'K': K,
            'hfov_deg': HFOV_DEG, 'camera_distance': CAM_DIST, 'camera_elevation_deg': CAM_ELEV_DEG,
            'table_top_world_y': 0.0, 'wall_world_z': float(C[2] - WALL_DIST), 'wall_distance_behind_centre': WALL_DIST,
            'light_min_world_y': LIGHT_MIN_HEIGHT, 'spp': args.spp, 'variant': variant, 'max_depth': MAX_DEPTH,
            'dataset_light_mitsuba_intensity_W_per_sr': I_DS,
            'seconds_per_image_mean': float(np.mean(timings)) if timings else None, 'truth': truth_info,
            'objects': [{k: v for k, v in o.items() if k not in ('verts', 'mi')} for o in objs]}
    ip = os.path.join(out, 'scene_info.json')
    if os.path.exists(ip):   # keep what a partial run did not redo
        old = json.load(open(ip))
        if not truth_info:
            info['truth'] = old.get('truth', [])
        if not timings:
            info['seconds_per_image_mean'] = old.get('seconds_per_image_mean')
    with open(ip + '.tmp', 'w') as f:
        json.dump(info, f, indent=1)
    os.replace(ip + '.tmp', ip)
    print('done: %d dataset images, %.3f s/image (render + write), total %.1f s'
          % (len(timings), np.mean(timings) if timings else float('nan'), time.time() - t0))


if __name__ == '__main__':
    main()
