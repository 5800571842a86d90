#!/usr/bin/env python
"""Independent renderer of synthetic fisheye light-probe videos.

usage:  python render.py [case ...]      (default: all three; writes ./<case>/)
"""
import json, os, sys, time
import numpy as np
import cv2
from scenes import CASES, tangent_basis

H = W = 512
TIMES = [1 / 16, 1 / 4, 1.0, 4.0]
REF = 2                         # index of the reference exposure (t = 1)
S_BG, S_LIGHT = 4, 16           # sub-pixel ray casts per axis: room / light boxes
RESP = dict(gamma=2.2, toe=0.002, shoulder=0.55)
HERE = os.environ.get("PROBES_OUT") or os.path.dirname(os.path.abspath(__file__))


# ------------------------------------------------------------------ camera response
def resp_forward(x):
    """linear exposure in [0,1] -> code in [0,1]: offset-gamma toe, cubic shoulder."""
    g, a, c = RESP["gamma"], RESP["toe"], RESP["shoulder"]
    x = np.clip(x, 0, 1)
    y = ((x + a) ** (1 / g) - a ** (1 / g)) / ((1 + a) ** (1 / g) - a ** (1 / g))
    return y + c * y * y * (1 - y)


def resp_inverse_table():
    x = np.concatenate([np.linspace(0, 1e-3, 200001), np.geomspace(1e-3, 1, 400001)[1:]])
    y = resp_forward(x)
    assert np.all(np.diff(y) > 0)
    tab = np.interp(np.arange(256) / 255.0, y, x)
    tab[0], tab[255] = 0.0, 1.0
    return tab


def srgb_encode(x):
    x = np.clip(x, 0, 1)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def to8(y):
    return np.clip(np.round(y * 255), 0, 255).astype(np.uint8)


# ------------------------------------------------------------------ geometry helpers
def sub_grid(u0, u1, v0, v1, S):
    """sub-pixel sample positions for pixels u0..u1-1, v0..v1-1 -> (nv, nu, S*S, 2)."""
    o = (np.arange(S) + 0.5) / S - 0.5
    ou, ov = np.meshgrid(o, o)
    uu, vv = np.meshgrid(np.arange(u0, u1, dtype=float), np.arange(v0, v1, dtype=float))
    return np.stack([uu[..., None] + ou.ravel(), vv[..., None] + ov.ravel()], -1)


def room_radiance(dscene, room):
    x, y, z = dscene[..., 0], dscene[..., 1], dscene[..., 2]
    c = room["c"]
    s = c[0] + c[1] * y + c[2] * x + c[3] * z + c[4] * (x * x - z * z) + c[5] * x * z
    s = 0.5 + 0.5 * np.tanh(2 * (s - 0.5))
    return np.stack([0.002 + 0.008 * s * t for t in room["tint"]], -1)


def render_room(lens, R, room):
    out = np.zeros((H, W, 3))
    for v0 in range(0, H, 64):
        uv = sub_grid(0, W, v0, v0 + 64, S_BG)
        d, valid, th = lens.unproject(uv)
        ok = valid & (th <= lens.theta_max)
        L = room_radiance(d @ R.T, room) * ok[..., None]
        out[v0:v0 + 64] = L.mean(axis=2)
    return out


def pixel_solid_angle(lens, h=0.5):
    """per-pixel solid angle |dd/du x dd/dv| (sr per pixel), 0 where the model is invalid."""
    vv, uu = np.mgrid[0:H, 0:W].astype(float)
    def un(du, dv):
        d, ok, _ = lens.unproject(np.stack([uu + du, vv + dv], -1))
        return d, ok
    a, oa = un(h, 0); b, ob = un(-h, 0); c, oc = un(0, h); e, oe = un(0, -h)
    om = np.linalg.norm(np.cross((a - b) / (2 * h), (c - e) / (2 * h)), axis=-1)
    d0, ok0, th0 = lens.unproject(np.stack([uu, vv], -1))
    return np.where(oa & ob & oc & oe & ok0, om, 0.0), th0, ok0


def light_bbox(lens, c, rho):
    e1, e2 = tangent_basis(c)
    a = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    rim = (np.cos(rho) * c[None] + np.sin(rho) * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2))
    pts = np.vstack([rim, c[None]])
    th = np.arccos(np.clip(pts[:, 2], -1, 1))
    pts = pts[th <= lens.theta_lim]
    if len(pts) == 0:
        return None
    p = lens.project(pts)
    u0, v0 = np.floor(p.min(0) - 2).astype(int)
    u1, v1 = np.ceil(p.max(0) + 3).astype(int)
    u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, W), min(v1, H)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, v0, u1, v1


def render_light(lens, light, E0):
    """light alone, linear, before the PSF: (radiance image, coverage image, bbox)."""
    c = light["d"] / np.linalg.norm(light["d"])
    rho = np.radians(light["radius_deg"])
    omega = 2 * np.pi * (1 - np.cos(rho))
    radiance = E0 * light["intensity"] / omega
    img = np.zeros((H, W)); cov = np.zeros((H, W))
    bb = light_bbox(lens, c, rho)
    if bb is None:
        return img, cov, None, radiance
    u0, v0, u1, v1 = bb
    cosr = np.cos(rho)
    for vs in range(v0, v1, 16):
        ve = min(vs + 16, v1)
        uv = sub_grid(u0, u1, vs, ve, S_LIGHT)
        d, valid, th = lens.unproject(uv)
        inside = valid & (th <= lens.theta_max) & ((d @ c) >= cosr)
        f = inside.mean(axis=2)
        cov[vs:ve, u0:u1] = f
        img[vs:ve, u0:u1] = radiance * f
    return img, cov, bb, radiance


def centroid(img, mask=None):
    vv, uu = np.mgrid[0:H, 0:W]
    w = img if mask is None else img * mask
    s = w.sum()
    return np.array([(w * uu).sum() / s, (w * vv).sum() / s])


# ------------------------------------------------------------------ files
def write_lens_yaml(path, lens, R, circle=None):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    fs.write("model", lens.model)
    fs.write("image_width", W)
    fs.write("image_height", H)
    fs.write("K", lens.K)
    fs.write("D", np.asarray(lens.D, float).reshape(1, 4))
    if lens.model == "omnidir":
        fs.write("xi", float(lens.xi))
    fs.write("R", np.asarray(R, float))
    if circle is not None:
        fs.startWriteStruct("circle_center", cv2.FileNode_SEQ | cv2.FileNode_FLOW)
        fs.write("", float(circle[0])); fs.write("", float(circle[1]))
        fs.endWriteStruct()
        fs.write("circle_radius", float(circle[2]))
    fs.release()
    # formats.md section 4: writers use the "%YAML:1.0" header (OpenCV 5 writes "%YAML 1.2")
    txt = open(path).read().split("\n", 1)
    assert txt[0].startswith("%YAML")
    open(path, "w").write("%YAML:1.0\n" + txt[1])


def image_circle(lens):
    a = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    t = lens.theta_max
    d = np.stack([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.full_like(a, np.cos(t))], -1)
    p = lens.project(d)
    cen = p.mean(0)
    r = np.hypot(*(p - cen).T)
    return cen, r


def fl(x):
    return [float(v) for v in np.asarray(x).ravel()]


# ------------------------------------------------------------------ main
def render_case(name):
    t_start = time.time()
    C = CASES[name]()
    lens, R, psf, N, E0 = C["lens"], C["R"], C["psf"], C["frames"], C["energy_per_unit_intensity"]
    out = os.path.join(HERE, name)
    for sub in ["frames_srgb", "linear"] + [f"brackets/e{i}" for i in range(4)]:
        os.makedirs(os.path.join(out, sub), exist_ok=True)
    rng = np.random.default_rng(C["seed"])

    cen, rads = image_circle(lens)
    circle = (cen[0], cen[1], rads.mean()) if C["write_circle"] else None
    write_lens_yaml(os.path.join(out, "lens.yaml"), lens, R, circle)
    resp = resp_inverse_table()
    np.save(os.path.join(out, "response.npy"), resp)
    json.dump({"times": TIMES}, open(os.path.join(out, "exposures.json"), "w"))

    omega_px, th_px, ok_px = pixel_solid_angle(lens)
    in_circle = ok_px & (th_px <= lens.theta_max)
    room = render_room(lens, R, C["room"])

    # all lights in all frames (for hot-pixel placement)
    all_l = [C["lights"](f) for f in range(N)]
    proj = []
    for ls in all_l:
        for l in ls:
            if np.degrees(np.arccos(l["d"][2])) < np.degrees(lens.theta_max):
                proj.append(lens.project(l["d"]))
    proj = np.array(proj)
    hot = []
    while len(hot) < C["hot_pixels"]:
        u, v = rng.integers(20, W - 20), rng.integers(20, H - 20)
        if not in_circle[v, u] or np.hypot(u - cen[0], v - cen[1]) > 0.92 * rads.min():
            continue
        if np.min(np.hypot(proj[:, 0] - u, proj[:, 1] - v)) < 15:
            continue
        if any(abs(u - a) + abs(v - b) < 10 for a, b, _ in hot):
            continue
        hot.append((int(u), int(v), int(rng.integers(180, 256))))

    fwc, rd = C["noise"]["full_well_e"], C["noise"]["read_noise_e"]
    truth_f = open(os.path.join(out, "truth.jsonl"), "w")
    lt_f = open(os.path.join(out, "lights_true.jsonl"), "w")
    diag_f = open(os.path.join(out, "diag.jsonl"), "w")
    lights_meta = {}
    clip_stats = []
    for f in range(N):
        lights = all_l[f]
        pre_tot = np.zeros((H, W)); cov_tot = np.zeros((H, W))
        tl, inv, diag = [], [], []
        for l in lights:
            dprobe = l["d"] / np.linalg.norm(l["d"])
            theta = np.degrees(np.arccos(np.clip(dprobe[2], -1, 1)))
            phi = np.degrees(np.arctan2(dprobe[1], dprobe[0]))
            dscene = R @ dprobe
            lights_meta[l["index"]] = dict(index=l["index"], intensity=l["intensity"],
                                           radius_deg=l["radius_deg"])
            img, cov, bb, radiance = render_light(lens, l, E0)
            lights_meta[l["index"]]["radiance"] = radiance
            entry = {"index": l["index"], "type": "directional", "direction": fl(dscene),
                     "direction_probe": fl(dprobe), "theta_deg": float(theta),
                     "phi_deg": float(phi), "intensity": l["intensity"],
                     "intensity_rgb": [l["intensity"]] * 3}
            visible = theta < np.degrees(lens.theta_max) and img.sum() > 0
            if not visible:
                entry.update(edge_clipped=True, visible=False)
                inv.append(entry); continue
            pre_tot += img; cov_tot += cov
            post = psf.apply(img, bb) if hasattr(psf, "weights") else psf.apply(img)
            c_pre = centroid(img)
            # window: disk extent + 8 px around the geometric centroid
            vv, uu = np.mgrid[0:H, 0:W]
            ext = np.hypot(uu - c_pre[0], vv - c_pre[1])
            rw = ext[img > 0].max() + 8.0
            c_post = centroid(post, ext <= rw)
            pproj = lens.project(dprobe)
            E_pre = float((img * omega_px).sum() / (E0 * l["intensity"]))
            E_post = float((post * omega_px).sum() / (E0 * l["intensity"]))
            E_post_c = float((post * omega_px * in_circle).sum() / (E0 * l["intensity"]))
            frame_keep = float(post.sum() / img.sum())
            edge = theta + l["radius_deg"] > np.degrees(lens.theta_max)
            entry.update(pixel=fl(c_post), pixel_geometric=fl(c_pre), pixel_projected=fl(pproj),
                         edge_clipped=bool(edge), visible=True)
            tl.append(entry)
            diag.append(dict(index=l["index"], theta_deg=float(theta),
                             E_pre=E_pre, E_post=E_post, E_post_circle=E_post_c,
                             frame_keep=frame_keep, peak_ref=float(post.max()),
                             clipped_px_ref=int((post > 1).sum()),
                             d_post_proj=float(np.hypot(*(c_post - pproj))),
                             d_pre_proj=float(np.hypot(*(c_pre - pproj))),
                             d_post_pre=float(np.hypot(*(c_post - c_pre)))))
        imax = max([e["intensity"] for e in tl], default=1.0)
        for e in tl:
            e["rel_intensity"] = e["intensity"] / imax
        # scene linear image (before PSF): room occluded by the light disks, plus lights
        pre = room * (1 - np.clip(cov_tot, 0, 1))[..., None] + pre_tot[..., None]
        lin = np.stack([psf.apply(pre[..., k]) for k in range(3)], -1)
        lin = np.maximum(lin, 0)
        np.savez_compressed(os.path.join(out, "linear", f"{f:04d}.npz"), lin=lin.astype(np.float32))
        cs = []
        for i, t in enumerate(TIMES):
            e = rng.poisson(lin * t * fwc).astype(float) + rng.normal(0, rd, lin.shape)
            x = np.clip(e / fwc, 0, 1)
            code = to8(resp_forward(x))
            cs.append(int((x >= 1).any(-1).sum()))
            imgs = [(os.path.join(out, "brackets", f"e{i}", f"{f:04d}.png"), code)]
            if i == REF:
                imgs.append((os.path.join(out, "frames_srgb", f"{f:04d}.png"), to8(srgb_encode(x))))
            for path, im in imgs:
                im = im.copy()
                for u, v, c in hot:
                    im[v, u, :] = c
                cv2.imwrite(path, cv2.cvtColor(im, cv2.COLOR_RGB2BGR))
        clip_stats.append(cs)
        truth = {"frame": f, "lights": tl, "invisible": inv, "distractors": [],
                 "hot_pixels": [[u, v] for u, v, _ in hot]}
        truth_f.write(json.dumps(truth) + "\n")
        lt_f.write(json.dumps({"frame": f, "lights": [
            {"type": "directional", "direction": e["direction"], "intensity": e["intensity"]}
            for e in tl]}) + "\n")
        diag_f.write(json.dumps({"frame": f, "lights": diag, "clipped_px_per_exposure": cs}) + "\n")
        print(f"{name} frame {f}: " + " ".join(
            f"[{d['index']}] peak {d['peak_ref']:.2f} clip {d['clipped_px_ref']} E {d['E_post']:.4f}"
            for d in diag) + f" | clipped px per exposure {cs}", flush=True)
    for fh in (truth_f, lt_f, diag_f):
        fh.close()

    psfd = C["psf_desc"]
    meta = sorted(lights_meta.values(), key=lambda m: m["index"])
    case = {
        "name": name, "frames": N, "window_frames": "", "hot_pixels": C["hot_pixels"],
        "image_circle_deg": float(np.degrees(lens.theta_max)),
        "field_of_view_deg": float(2 * np.degrees(lens.theta_max)),
        "psf": psfd,
        "light_source_radius_deg": [m["radius_deg"] for m in meta],
        "radiance_per_unit_intensity": [m["radiance"] / m["intensity"] for m in meta],
        "energy_per_unit_intensity": E0,
        "lights": meta,
        "motion": C["moving"],
        "lens": {"model": lens.model, "K": lens.K.tolist(), "D": fl(lens.D),
                 **({"xi": lens.xi} if lens.model == "omnidir" else {}),
                 "R": np.asarray(R).tolist(),
                 "image_circle_center_px": fl(cen), "image_circle_radius_px_mean": float(rads.mean()),
                 "image_circle_radius_px_min_max": [float(rads.min()), float(rads.max())],
                 "circle_keys_in_lens_yaml": bool(C["write_circle"])},
        "units": "linear, 1.0 = sensor saturation at the reference exposure (t = 1); a light of "
                 "intensity I has radiance E0 I / (2 pi (1 - cos radius)) over its disk, so its "
                 "energy (radiance integrated over solid angle) is E0 I",
        "render": {"width": W, "height": H, "subsamples_room": S_BG * S_BG,
                   "subsamples_light_boxes": S_LIGHT * S_LIGHT,
                   "order": "ray-cast disks + room (black beyond image_circle_deg) -> PSF (pixel "
                            "space, sum 1) -> per exposure t: Poisson(lin t full_well)/full_well "
                            "+ read noise -> clip [0,1] -> encode -> 8-bit -> hot pixels",
                   "room": C["room"], "room_range": [0.002, 0.01],
                   "reference_exposure_index": REF,
                   "frames_srgb": "same noisy capture as brackets/e2, sRGB encoded (IEC 61966-2-1)"},
        "noise": C["noise"], "exposure_times": TIMES,
        "response": {**RESP, "formula": "y = ((x+toe)^(1/gamma) - toe^(1/gamma)) / ((1+toe)^(1/gamma)"
                     " - toe^(1/gamma)); code/255 = y + shoulder y^2 (1-y); response.npy[c] = x at "
                     "code c (exact inverse, 0 at 0, 1 at 255)"},
        "hot_pixel_list": [[u, v, c] for u, v, c in hot],
        "hot_pixel_note": "[u, v] (column, row); the same code in all channels, all frames, all "
                          "exposures and frames_srgb",
        "seed": C["seed"],
        "truth_pixel": "pixel = centroid of the light alone, unclipped, noise-free, after the PSF, "
                       "within its disk extent + 8 px; pixel_geometric = centroid before the PSF; "
                       "pixel_projected = the lens projection of direction_probe",
    }
    json.dump(case, open(os.path.join(out, "case.json"), "w"), indent=1)
    print(f"{name}: done in {time.time() - t_start:.0f} s; clipped px per exposure (frame 0) "
          f"{clip_stats[0]}")


if __name__ == "__main__":
    for n in (sys.argv[1:] or list(CASES)):
        render_case(n)
