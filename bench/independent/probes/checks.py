#!/usr/bin/env python
"""Checks of the rendered cases.  usage: python checks.py [case ...]  -> prints, writes checks.json"""
import json, os, sys
import numpy as np
import cv2
from lenses import KBLens, MeiLens
from scenes import CASES
import render

HERE = os.environ.get("PROBES_OUT") or os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "..", "shared", "data", "probes", "moving_fisheye", "truth.jsonl")


def load_yaml(path):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    y = {"model": fs.getNode("model").string(),
         "image_width": int(fs.getNode("image_width").real()),
         "image_height": int(fs.getNode("image_height").real()),
         "K": fs.getNode("K").mat(), "D": fs.getNode("D").mat(), "R": fs.getNode("R").mat()}
    if not fs.getNode("xi").empty():
        y["xi"] = fs.getNode("xi").real()
    if not fs.getNode("circle_center").empty():
        n = fs.getNode("circle_center")
        y["circle_center"] = [n.at(i).real() for i in range(n.size())]
        y["circle_radius"] = fs.getNode("circle_radius").real()
    fs.release()
    return y


def lens_from_yaml(y, theta_max_deg):
    K, D = y["K"], y["D"].ravel()
    if y["model"] == "fisheye":
        return KBLens(K[0, 0], K[1, 1], K[0, 2], K[1, 2], D, theta_max_deg, skew=K[0, 1] / K[0, 0])
    return MeiLens(K[0, 0], K[1, 1], K[0, 2], K[1, 2], y["xi"], D, theta_max_deg, skew=K[0, 1])


def cv_project(y, d):
    d = np.ascontiguousarray(d, float).reshape(1, -1, 3)
    z = np.zeros((3, 1))
    if y["model"] == "fisheye":
        p, _ = cv2.fisheye.projectPoints(d, z, z, y["K"], y["D"].reshape(4, 1))
    else:
        p, _ = cv2.omnidir.projectPoints(d, z, z, y["K"], float(y["xi"]), y["D"].reshape(1, 4))
    return p.reshape(-1, 2)


def solid_angle_corners(lens):
    """exact solid angle of each pixel's footprint: spherical quadrilateral of its corners."""
    H, W = render.H, render.W
    vv, uu = np.mgrid[0:H + 1, 0:W + 1].astype(float) - 0.5
    d, ok, _ = lens.unproject(np.stack([uu, vv], -1))
    def tri(a, b, c):
        num = np.einsum("...i,...i", a, np.cross(b, c))
        den = 1 + np.einsum("...i,...i", a, b) + np.einsum("...i,...i", b, c) + np.einsum("...i,...i", c, a)
        return np.abs(2 * np.arctan2(num, den))
    a, b, c, e = d[:-1, :-1], d[:-1, 1:], d[1:, 1:], d[1:, :-1]
    om = tri(a, b, c) + tri(a, c, e)
    okp = ok[:-1, :-1] & ok[:-1, 1:] & ok[1:, 1:] & ok[1:, :-1]
    return np.where(okp, om, 0.0)


def check_case(name):
    out = os.path.join(HERE, name)
    case = json.load(open(os.path.join(out, "case.json")))
    C = CASES[name]()
    res = {"case": name}
    # ---- lens.yaml
    y = load_yaml(os.path.join(out, "lens.yaml"))
    req = ["model", "image_width", "image_height", "K", "D", "R"] + (["xi"] if y["model"] == "omnidir" else [])
    R = y["R"]
    res["yaml"] = dict(model=y["model"], size=[y["image_width"], y["image_height"]],
                       K_shape=list(y["K"].shape), D_shape=list(y["D"].shape),
                       R_orthonormal_err=float(np.abs(R @ R.T - np.eye(3)).max()),
                       R_det=float(np.linalg.det(R)),
                       R_angle_deg=float(np.degrees(np.arccos((np.trace(R) - 1) / 2))),
                       xi=y.get("xi"), circle=[y.get("circle_center"), y.get("circle_radius")],
                       required_present=all(k in y for k in req),
                       header=open(os.path.join(out, "lens.yaml")).readline().strip())
    lens = lens_from_yaml(y, case["image_circle_deg"])
    # ---- my lens model vs OpenCV's projectPoints
    rng = np.random.default_rng(0)
    tmax_cv = 89.0 if y["model"] == "fisheye" else case["image_circle_deg"]
    th = np.radians(rng.uniform(0, tmax_cv, 4000)); ph = rng.uniform(-np.pi, np.pi, 4000)
    dd = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    pm, pc = lens.project(dd), cv_project(y, dd)
    back, ok, _ = lens.unproject(pm)
    res["lens_vs_opencv"] = dict(max_px=float(np.abs(pm - pc).max()), theta_max_tested=tmax_cv,
                                 roundtrip_max_deg=float(np.degrees(np.arccos(np.clip(
                                     np.sum(back * dd, -1), -1, 1))).max()))
    # ---- truth: reprojection of the true direction vs `pixel`
    truth = [json.loads(l) for l in open(os.path.join(out, "truth.jsonl"))]
    lt = [json.loads(l) for l in open(os.path.join(out, "lights_true.jsonl"))]
    shared = json.loads(open(SHARED).readline())
    keys_shared = set(shared["lights"][0]) | set()
    errs, errs_cv, dir_err, by_light = [], [], [], {}
    for t in truth:
        for l in t["lights"]:
            dprobe = R.T @ np.array(l["direction"])
            dir_err.append(np.abs(dprobe - l["direction_probe"]).max())
            thd = np.degrees(np.arccos(dprobe[2]))
            phd = np.degrees(np.arctan2(dprobe[1], dprobe[0]))
            dir_err.append(abs(thd - l["theta_deg"]) + abs((phd - l["phi_deg"] + 180) % 360 - 180))
            p = lens.project(dprobe)
            e = float(np.hypot(*(p - l["pixel"])))
            errs.append(e); by_light.setdefault(l["index"], []).append(e)
            if thd < tmax_cv:
                errs_cv.append(float(np.hypot(*(cv_project(y, dprobe)[0] - l["pixel"]))))
    res["truth"] = dict(frames=len(truth), lights_true_lines=len(lt),
                        missing_keys_vs_shared=sorted(keys_shared - set(truth[0]["lights"][0])),
                        top_keys=sorted(truth[0]),
                        direction_consistency_max=float(max(dir_err)),
                        reproj_vs_pixel_max_px=float(max(errs)),
                        reproj_vs_pixel_mean_px=float(np.mean(errs)),
                        reproj_opencv_vs_pixel_max_px=float(max(errs_cv)) if errs_cv else None,
                        per_light_max_px={str(k): float(max(v)) for k, v in by_light.items()})
    # ---- energy: re-render each light alone, integrate with the pixel-corner solid angle
    om = solid_angle_corners(lens)
    vv, uu = np.mgrid[0:render.H, 0:render.W].astype(float)
    dpx, okpx, thpx = lens.unproject(np.stack([uu, vv], -1))
    inc = okpx & (thpx <= lens.theta_max)
    E0 = case["energy_per_unit_intensity"]
    en = {}
    frames = sorted(set([0, len(truth) // 2, len(truth) - 1]))
    for f in frames:
        for l in C["lights"](f):
            img, cov, bb, _ = render.render_light(C["lens"], l, E0)
            if img.sum() == 0:
                continue
            post = C["psf"].apply(img, bb) if hasattr(C["psf"], "weights") else C["psf"].apply(img)
            en.setdefault(l["index"], []).append(
                [(img * om).sum() / (E0 * l["intensity"]), (post * om).sum() / (E0 * l["intensity"]),
                 (post * om * inc).sum() / (E0 * l["intensity"])])
    allv = np.array([v for vs in en.values() for v in vs])
    res["energy"] = dict(frames=frames,
                         per_light={str(k): np.round(np.array(v).mean(0), 4).tolist() for k, v in en.items()},
                         columns="E/(E0 I): before PSF, after PSF (whole frame), after PSF inside the image circle",
                         spread_pre=float(allv[:, 0].max() / allv[:, 0].min() - 1),
                         spread_post=float(allv[:, 1].max() / allv[:, 1].min() - 1),
                         spread_post_circle=float(allv[:, 2].max() / allv[:, 2].min() - 1))
    # ---- exposures, response, clipping
    resp = np.load(os.path.join(out, "response.npy"))
    times = json.load(open(os.path.join(out, "exposures.json")))["times"]
    hot = set(map(tuple, truth[0]["hot_pixels"]))
    hot_mask = np.zeros((render.H, render.W), bool)
    for u, v in hot:
        hot_mask[v, u] = True
    clip = {i: [] for i in range(4)}; ratio = {i: [] for i in range(4)}
    clip_per_light = []
    for f in frames:
        lin = np.load(os.path.join(out, "linear", f"{f:04d}.npz"))["lin"].astype(float)
        for i in range(4):
            im = cv2.cvtColor(cv2.imread(os.path.join(out, "brackets", f"e{i}", f"{f:04d}.png")), cv2.COLOR_BGR2RGB)
            assert im.shape == (512, 512, 3) and im.dtype == np.uint8
            sat = (im == 255).any(-1) & ~hot_mask
            clip[i].append(int(sat.sum()))
            dec = resp[im] / times[i]
            m = (lin * times[i] > 0.05) & (lin * times[i] < 0.8) & ~hot_mask[..., None]
            ratio[i].append(float(np.median(dec[m] / lin[m])))
        s = cv2.cvtColor(cv2.imread(os.path.join(out, "frames_srgb", f"{f:04d}.png")), cv2.COLOR_BGR2RGB)
        sat = (s == 255).any(-1) & ~hot_mask
        row = {}
        for l in truth[f]["lights"]:
            pu, pv = l["pixel"]
            near = np.hypot(uu - pu, vv - pv) < 8
            row[str(l["index"])] = int((sat & near).sum())
        clip_per_light.append(row)
        hot_ok = all((s[v, u] >= 180).all() for u, v in hot)
    res["exposures"] = dict(times=times, response_shape=list(resp.shape),
                            response_monotonic=bool(np.all(np.diff(resp) > 0)),
                            clipped_px_per_exposure={f"e{i}": clip[i] for i in range(4)},
                            decoded_over_true_median={f"e{i}": np.round(ratio[i], 4).tolist() for i in range(4)},
                            ref_clipped_px_within_8px_per_light=clip_per_light,
                            hot_pixels_present=hot_ok, n_hot=len(hot))
    return res


if __name__ == "__main__":
    allres = []
    for n in (sys.argv[1:] or list(CASES)):
        r = check_case(n)
        print(json.dumps(r, indent=1))
        allres.append(r)
    json.dump(allres, open(os.path.join(HERE, "checks.json"), "w"), indent=1)
