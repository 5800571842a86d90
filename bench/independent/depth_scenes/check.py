#!/usr/bin/env python3
"""Checks of a rendered scene directory (written by render.py) against docs/formats.md.

    python check.py OUT
"""
import json
import math
import os
import sys

import numpy as np
import OpenImageIO as oiio

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import render as R  # noqa: E402  (geometry helpers only; rendering is not re-run)

fails = []


def check(cond, msg):
    print(('  ok   ' if cond else '  FAIL ') + msg)
    if not cond:
        fails.append(msg)


def read_img(path):
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise RuntimeError('cannot open ' + path)
    spec = inp.spec()
    a = inp.read_image(oiio.FLOAT)
    fmt = str(spec.format)
    names = spec.channelnames
    inp.close()
    return np.asarray(a), fmt, names


def main(root):
    info = json.load(open(os.path.join(root, 'scene_info.json')))
    objs, Cw = R.build_scene_geometry(info['scene'])
    O = np.array(info['camera_centre_world'])
    Rcw = np.array(info['R_world_to_cam'])
    to_world = lambda Pc: np.atleast_2d(Pc) @ Rcw + O
    print('scene', info['scene'], 'root', root)
    check(np.allclose(Cw, info['object_centre_world']), 'object centre matches the scene builder')
    check(np.allclose(Rcw @ Rcw.T, np.eye(3)) and abs(np.linalg.det(Rcw) - 1) < 1e-9,
          'world->camera rotation orthonormal, right-handed')

    # ---------------------------------------------------------------- depth_true.exr
    depth, fmt, names = read_img(os.path.join(root, 'depth_true.exr'))
    print('depth_true.exr: shape', depth.shape, fmt, names)
    check(depth.shape[:2] == (R.H, R.W) and depth.shape[2] in (1, 3) and fmt == 'float', 'depth is 160x120 float, 1 channel')
    depth = depth[..., 0]
    check(np.all(np.isfinite(depth)) and depth.min() > 0, 'every pixel has geometry (table/wall/object); depth finite and > 0')

    datasets = {}
    for tag, Rs, Ns in (('outer', R.R_OUTER, R.N_OUTER), ('inner', R.R_INNER, R.N_INNER)):
        dd = os.path.join(root, tag)
        ds = json.load(open(os.path.join(dd, 'dataset.json')))
        datasets[tag] = ds
        print('\n[%s]' % tag)
        check(ds.get('format') == 'vidcomp.dataset/1', 'format string')
        check(ds.get('width') == R.W and ds.get('height') == R.H and all(isinstance(ds[k], int) for k in ('width', 'height')), 'width/height ints 160x120')
        K = ds['intrinsics']
        check(set(K) == {'fx', 'fy', 'cx', 'cy'} and all(isinstance(v, float) and math.isfinite(v) for v in K.values()), 'intrinsics fx fy cx cy')
        check(abs(K['cx'] - 79.5) < 1e-9 and abs(K['cy'] - 59.5) < 1e-9, 'principal point at the image centre in OpenCV pixel-centre convention (79.5, 59.5)')
        check(ds.get('color') == 'linear', 'color linear')
        ls = ds['light_surface']
        check(ls.get('kind') == 'sphere' and abs(ls['radius'] - Rs) < 1e-12, 'light_surface sphere radius %.2f' % Rs)
        check('depth' not in ds, 'no depth in the dataset')
        check(isinstance(ds.get('mask'), str) and not os.path.isabs(ds['mask']) and '..' not in ds['mask'], 'mask path relative, inside')
        lights = ds['lights']
        check(len(lights) == Ns, '%d lights' % Ns)
        P = np.array([l['position'] for l in lights], float)
        c = np.array(ls['center'])
        r = np.linalg.norm(P - c, axis=1)
        print('     |position - centre|: min %.9f max %.9f' % (r.min(), r.max()))
        check(np.all(np.abs(r - Rs) < 1e-6), 'all positions at %.2f m from the centre (1 um)' % Rs)
        check(np.allclose(to_world(c)[0], Cw, atol=1e-9), 'light_surface centre (camera frame) maps to the object centre in world')
        check(all(set(l) <= {'image', 'position', 'intensity'} for l in lights), 'light entries keys')
        check(all(l.get('intensity', 1.0) == 1.0 for l in lights), 'per-light relative intensity 1.0 (one physical source)')
        imgs = [l['image'] for l in lights]
        check(len(set(imgs)) == len(imgs) and all(not os.path.isabs(p) and '..' not in p for p in imgs), 'image paths unique, relative')
        # positions: nearest-neighbour spacing, duplicates
        dmat = np.linalg.norm(P[:, None] - P[None], axis=2) + np.eye(len(P)) * 9
        nn = dmat.min(1)
        print('     nearest-neighbour spacing: min %.3f median %.3f max %.3f m' % (nn.min(), np.median(nn), nn.max()))
        # inside geometry?
        Pw = to_world(P)
        print('     world height above table: min %.3f max %.3f m; world z min %.3f (wall at %.3f)' % (Pw[:, 1].min(), Pw[:, 1].max(), Pw[:, 2].min(), info['wall_world_z']))
        check(np.all(Pw[:, 1] >= 0.05 - 1e-9), 'all lights >= 5 cm above the table top')
        check(np.all(Pw[:, 2] > info['wall_world_z'] + 0.1), 'all lights in front of the wall by > 10 cm')
        ins = np.zeros(len(P), bool)
        dmin = np.full(len(P), np.inf)
        for o in objs:
            ins |= R.inside_object(o, Pw)
            if 'verts' in o:
                dmin = np.minimum(dmin, np.linalg.norm(Pw[:, None] - o['verts'][None], axis=2).min(1))
            else:
                dmin = np.minimum(dmin, np.abs(np.linalg.norm(Pw - o['center'], axis=1) - o['radius']))
        check(not ins.any(), 'no light inside an object; min distance light->object surface %.3f m' % dmin.min())
        # camera: not at a light
        check(np.linalg.norm(P, axis=1).min() > 0.2, 'no light within 20 cm of the camera centre (min %.3f m)' % np.linalg.norm(P, axis=1).min())
        # mask
        m, mfmt, _ = read_img(os.path.join(dd, ds['mask']))
        mask = m[..., 0] > 0
        print('     mask: %s, %d object pixels' % (mfmt, mask.sum()))
        datasets[tag + '_mask'] = mask
        # images
        vals = []
        bad = 0
        mx = []
        for l in lights:
            a, f, names = read_img(os.path.join(dd, l['image']))
            if a.shape != (R.H, R.W, 3) or f != 'float' or not np.all(np.isfinite(a)) or a.min() < 0:
                bad += 1
            ob = a[mask]
            vals.append((ob.min(), ob.max(), ob.mean(), np.percentile(ob.max(1), 99.5)))
            mx.append(a.max())
        vals = np.array(vals)
        check(bad == 0, 'all %d images: 160x120x3 float32 EXR, finite, non-negative (channels %s)' % (len(lights), names))
        print('     object pixels over all images: min %.4g  max %.4g  mean of means %.4g ; per-image 99.5th pct of max channel: median %.3f range [%.3f, %.3f]; whole-image max %.3g'
              % (vals[:, 0].min(), vals[:, 1].max(), vals[:, 2].mean(), np.median(vals[:, 3]), vals[:, 3].min(), vals[:, 3].max(), max(mx)))
        print('     per-image object mean: min %.4f median %.4f max %.4f' % (vals[:, 2].min(), np.median(vals[:, 2]), vals[:, 2].max()))

    print('\n[both]')
    check(datasets['outer']['intrinsics'] == datasets['inner']['intrinsics'], 'same intrinsics')
    check(datasets['outer']['light_surface']['center'] == datasets['inner']['light_surface']['center'], 'same centre')
    check(np.array_equal(datasets['outer_mask'], datasets['inner_mask']), 'same mask')
    mask = datasets['outer_mask']
    K = datasets['outer']['intrinsics']
    Km = np.array([[K['fx'], 0, K['cx']], [0, K['fy'], K['cy']], [0, 0, 1]])
    Kinv = np.linalg.inv(Km)

    # ---------------------------------------------------------------- back-projection
    vv, uu = np.nonzero(mask)
    Pc = depth[vv, uu, None] * (np.stack([uu, vv, np.ones_like(uu)], 1).astype(float) @ Kinv.T)
    Pw = to_world(Pc)
    dist = np.min([R.sdf_object(o, Pw) for o in objs], axis=0)
    print('     mask pixels back-projected: distance to nearest analytic object surface: median %.2e max %.2e m (n=%d)' % (np.median(dist), dist.max(), len(dist)))
    check(dist.max() < 2e-3, 'all mask pixels back-project onto an object surface (< 2 mm)')
    per = {o['name']: int((R.sdf_object(o, Pw) < 1e-3).sum()) for o in objs}
    print('     mask pixels per object:', per)
    vv, uu = np.nonzero(~mask)
    Pc = depth[vv, uu, None] * (np.stack([uu, vv, np.ones_like(uu)], 1).astype(float) @ Kinv.T)
    Pw = to_world(Pc)
    dplane = np.minimum(np.abs(Pw[:, 1]), np.abs(Pw[:, 2] - info['wall_world_z']))
    check(dplane.max() < 1e-3, 'all non-mask pixels back-project onto the table or the wall (max %.1e m)' % dplane.max())

    # hand check of one pixel: a ray through a pixel of the sphere, intersected analytically
    # (a scene without a sphere: of its first object, see below)
    sphs = [o for o in objs if o['kind'] == 'sphere']
    if sphs:
        sph = sphs[0]
        cc = (np.array(sph['center']) - O) @ Rcw.T          # sphere centre, camera frame
        u0, v0 = (Km @ (cc / cc[2]))[:2]
        u, v = int(round(u0)), int(round(v0))
        d = Kinv @ np.array([u, v, 1.0])                     # z component 1
        # |t d - cc|^2 = r^2, t = z-depth since d_z = 1
        a_, b_, c_ = d @ d, -2 * d @ cc, cc @ cc - sph['radius'] ** 2
        t = (-b_ - math.sqrt(b_ * b_ - 4 * a_ * c_)) / (2 * a_)
        print('     hand check: sphere %s centre projects to (%.2f, %.2f); pixel (%d, %d): analytic z = %.6f m, depth_true = %.6f m, mask = %d'
              % (sph['name'], u0, v0, u, v, t, depth[v, u], mask[v, u]))
        check(abs(t - depth[v, u]) < 2e-4 and mask[v, u], 'hand-computed z-depth of a sphere pixel matches depth_true')
    else:
        # no analytic sphere (scenes M to O): the pixel of the first object's centre (a lathe: the
        # point of its axis at half height; otherwise its vertices' mean), its ray marched in 0.1 mm steps through the
        # analytic inside tests of all objects, the first entry refined by bisection
        o = objs[0]
        if o['kind'] == 'lathe':
            pw0 = np.array(o['base']) + np.array([0.0, o['ys'][-1] / 2, 0.0])
        else:
            pw0 = np.asarray(o['verts']).mean(0)
        cc = (pw0 - O) @ Rcw.T
        u0, v0 = (Km @ (cc / cc[2]))[:2]
        u, v = int(round(u0)), int(round(v0))
        d = Kinv @ np.array([u, v, 1.0])                 # z component 1: t is the z-depth
        inside = lambda t: np.any([R.inside_object(q, to_world(t[:, None] * d[None]))
                                   for q in objs], axis=0)
        ts = np.arange(0.2, 2.0, 1e-4)
        hit = inside(ts)
        k0 = int(np.argmax(hit)) if hit.any() else 1
        lo, hi = ts[k0 - 1], ts[k0]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if inside(np.array([mid]))[0]:
                hi = mid
            else:
                lo = mid
        t = 0.5 * (lo + hi) if hit.any() else float('nan')
        print('     hand check: %s centre point projects to (%.2f, %.2f); pixel (%d, %d): analytic z = %.6f m (ray marched, bisected), depth_true = %.6f m, mask = %d'
              % (o['name'], u0, v0, u, v, t, depth[v, u], mask[v, u]))
        check(abs(t - depth[v, u]) < 2e-4 and mask[v, u], 'hand-computed z-depth of a %s pixel matches depth_true' % o['kind'])

    # ---------------------------------------------------------------- Mitsuba's own camera vs K
    variant = R.pick_variant('auto')
    import mitsuba as mi
    mi.set_variant(variant)
    mi.set_log_level(mi.LogLevel.Warn)
    scene = mi.load_dict(R.mi_scene_dict(objs, Cw, 16))
    sensor = scene.sensors()[0]
    worst = 0.0
    for (u, v) in [(0, 0), (159, 0), (0, 119), (159, 119), (80, 60), (37, 91), (120, 20)]:
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f((u + 0.5) / R.W, (v + 0.5) / R.H), mi.Point2f(0.5, 0.5))
        dm = np.array(ray.d, dtype=np.float64).ravel()[:3]
        om = np.array(ray.o, dtype=np.float64).ravel()[:3]
        dcam = Rcw @ dm                       # Mitsuba's ray direction in the OpenCV camera frame
        pu, pv = (Km @ (dcam / dcam[2]))[:2]  # where K puts it
        worst = max(worst, math.hypot(pu - u, pv - v))
        # Mitsuba starts the ray at the near-clip plane: origin = centre + near_clip * d
        assert np.linalg.norm(np.cross(om - O, dm)) < 1e-5 and np.linalg.norm(om - O) < 0.02
    check(worst < 1e-3, "Mitsuba's sensor ray through film position ((u+0.5)/W, (v+0.5)/H) projects by K onto pixel (u, v) (worst %.1e px): images and K agree" % worst)

    # aov depth semantics (for the report): Mitsuba dd.y:depth vs z-depth and ray distance
    d = R.mi_scene_dict(objs, Cw, 16)
    d['integrator'] = {'type': 'aov', 'aovs': 'dd.y:depth'}
    d['sensor']['sampler'] = {'type': 'independent', 'sample_count': 1}
    d['sensor']['film']['rfilter'] = {'type': 'box'}
    s2 = mi.load_dict(d)
    # one sample per pixel, exactly at the pixel centre is not guaranteed; average many and compare on flat interior pixels
    acc = np.zeros((R.H, R.W))
    for k in range(16):
        acc += np.array(mi.render(s2, spp=16, seed=k))[..., 0] / 16
    uu, vv = np.meshgrid(np.arange(R.W), np.arange(R.H))
    dk = np.stack([uu, vv, np.ones_like(uu)], -1) @ Kinv.T
    raylen = depth * np.linalg.norm(dk, axis=-1)
    inner_px = np.ones((R.H, R.W), bool)          # pixels whose 3x3 neighbourhood is one surface
    for dv in (-1, 0, 1):
        for du in (-1, 0, 1):
            inner_px &= np.abs(np.roll(np.roll(depth, dv, 0), du, 1) - depth) < 0.01
    inner_px[[0, -1], :] = False; inner_px[:, [0, -1]] = False
    near = 0.01
    e_z = np.median(np.abs(acc - depth)[inner_px])
    e_r = np.median(np.abs(acc - raylen)[inner_px])
    e_rn = np.median(np.abs(acc - (raylen - near))[inner_px])
    print("     Mitsuba aov 'dd.y:depth' (pixel-averaged) vs: z-depth %.1e m, ray length %.1e m, ray length - near_clip %.1e m -> it is %s"
          % (e_z, e_r, e_rn, ['z-depth', 'ray length from the camera centre', 'distance along the ray from the near-clip point'][int(np.argmin([e_z, e_r, e_rn]))]))

    # ---------------------------------------------------------------- truth
    print('\n[truth]')
    c = np.array(datasets['outer']['light_surface']['center'])
    for k in range(4):
        lj = json.load(open(os.path.join(root, 'truth', 'near_%d.json' % k)))
        L = lj['lights']
        ok = (len(L) == 1 and L[0]['type'] == 'point' and len(L[0]['position']) == 3 and isinstance(L[0]['intensity'], float))
        p = np.array(L[0]['position'])
        pw = to_world(p)[0]
        ins = any(R.inside_object(o, pw[None])[0] for o in objs)
        a, f, _ = read_img(os.path.join(root, 'truth', 'near_%d.exr' % k))
        ob = a[mask]
        check(ok and not ins and pw[1] > 0.05 and np.all(np.isfinite(a)) and a.shape == (R.H, R.W, 3),
              'near_%d: point light at %.3f m from the centre, height %.3f m above the table, intensity %.3f (rel.), image finite; object px min %.4f max %.3f mean %.4f p99.5 %.3f'
              % (k, np.linalg.norm(p - c), pw[1], L[0]['intensity'], ob.min(), ob.max(), ob.mean(), np.percentile(ob.max(1), 99.5)))

    print('\n%d failures' % len(fails))
    return 1 if fails else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
