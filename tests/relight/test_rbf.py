"""The ``rbf`` method: fewer errors than barycentric where samples are noisy or clipped, on made and real captures."""

import json
from pathlib import Path

import numpy as np
import pytest
from capture import cone_directions, make_capture, sphere_normals
from conftest import SAMPLE, gray_levels
from tolerances import RBF_CLIPPED_GAIN, RBF_NOISE_GAIN, RBF_REAL_GAIN

import vidcomp as vc
from vidcomp.pipeline import import_dataset
from vidcomp.dataset.importer import DILIGENT_TO_SCENE
from vidcomp.relight.rbf import PARAM_GRID, RBFParams, rbf_model, solve_weights

BALL = Path(__file__).resolve().parents[3] / "shared" / "data" / "diligent" / "ball"
ALBEDO = np.array([0.5, 0.4, 0.3])


def truth(d, scale):
    n = np.nan_to_num(sphere_normals()) * DILIGENT_TO_SCENE
    return np.clip(np.einsum("hwc,c->hw", n, d), 0, None)[..., None] * ALBEDO * scale


def between_directions():
    """Directions between the capture's rings (scene frame), where every method must interpolate."""
    out = []
    for theta, phase in ((22, 0.3), (37, 0.7)):
        t = np.radians(theta)
        for k in range(6):
            p = 2 * np.pi * (k + phase) / 6
            out.append([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
    return np.array(out) * DILIGENT_TO_SCENE


def errors(ds, dirs, scale, methods=("barycentric", "rbf"), pixels=None):
    pixels = ds.mask if pixels is None else pixels
    return {m: float(np.mean([np.abs(vc.relight(ds, [vc.DirectionalLight(d, 1.0)], method=m) - truth(d, scale))
                              [pixels].mean() for d in dirs])) for m in methods}


def test_weights_reproduce_linear_functions_and_sum_to_one():
    dirs = cone_directions() * DILIGENT_TO_SCENE
    q = np.array([0.1, -0.2, -0.97])
    q /= np.linalg.norm(q)
    nb = np.argsort(-(dirs @ q))[:9]
    w = solve_weights(dirs[nb], q, 0.26, RBFParams())
    assert abs(w.sum() - 1) < 1e-9
    # the polynomial part is linear in the tangent plane: a linear function of the direction is reproduced
    # to the kernel's ridge-smoothed residual of the curvature (directions lie on a sphere, not a plane)
    assert abs(w @ (dirs[nb] @ [0.3, -0.5, 0.2]) - q @ [0.3, -0.5, 0.2]) < 0.02


def test_noisy_capture_rbf_beats_barycentric(tmp_path):
    make_capture(tmp_path / "cap", noise=0.02)
    import_dataset(tmp_path / "cap", tmp_path / "ds")
    ds = vc.load_dataset(tmp_path / "ds")
    e = errors(ds, between_directions(), 0.8)
    assert e["rbf"] * RBF_NOISE_GAIN < e["barycentric"], e
    p = rbf_model(ds).params
    assert p.k in PARAM_GRID["k"] and p.ridge in PARAM_GRID["ridge"] and np.isfinite(p.cv_error)


def test_clipped_samples_are_left_out(tmp_path):
    # a bright capture: near the highlight, samples clip at 65535 in the brighter lights
    dirs, inten, unit = make_capture(tmp_path / "cap", scale=2.2, intensities=np.ones((31, 3)))
    import_dataset(tmp_path / "cap", tmp_path / "with")
    import_dataset(tmp_path / "cap", tmp_path / "without", saturation="none")
    with_sat, without = vc.load_dataset(tmp_path / "with"), vc.load_dataset(tmp_path / "without")
    assert with_sat.clipped.any() and without.clipped is None
    # per test light: pixels below the clip level under it, clipped in some dataset image
    clipped_somewhere = with_sat.clipped.any(axis=0) & with_sat.mask
    err = {"with": [], "without": []}
    for d in between_directions():
        t = truth(d, 2.2)
        px = clipped_somewhere & (t.max(axis=2) < 0.99)
        if px.sum() < 10:
            continue
        for name, ds in (("with", with_sat), ("without", without)):
            err[name].append(np.abs(vc.relight(ds, [vc.DirectionalLight(d, 1.0)], method="rbf") - t)[px].mean())
    assert len(err["with"]) >= 4
    e_with, e_without = float(np.mean(err["with"])), float(np.mean(err["without"]))
    assert e_with < RBF_CLIPPED_GAIN * e_without, (e_with, e_without)


def test_sample_between_lights_rbf_no_worse_than_barycentric():
    ds = vc.load_dataset(SAMPLE / "dataset")
    for name in ("between_0", "between_1", "between_2", "several"):
        lights = vc.load_lights(SAMPLE / "truth" / f"{name}.json")
        t = vc.read_image(SAMPLE / "truth" / f"{name}.exr")
        e = {m: gray_levels(vc.relight(ds, lights, method=m), t, ds.mask) for m in ("barycentric", "rbf")}
        assert e["rbf"] <= e["barycentric"], (name, e)


@pytest.mark.skipif(not (BALL / "light_directions.txt").is_file(), reason="DiLiGenT ball not present")
def test_real_photographs_rbf_beats_barycentric(tmp_path):
    """Held-out lights of the DiLiGenT ball (bench/real.py has the full protocol and the fits)."""
    import_dataset(BALL, tmp_path / "ball")
    doc = json.loads((tmp_path / "ball" / "dataset.json").read_text())
    test = list(range(3, 96, 4))  # the usual protocol: every 4th light held out
    held = [doc["lights"][i] for i in test]
    doc["lights"] = [e for i, e in enumerate(doc["lights"]) if i not in test]
    (tmp_path / "ball" / "dataset.json").write_text(json.dumps(doc))
    ds = vc.load_dataset(tmp_path / "ball")
    for e in doc["lights"]:
        e.pop("saturation")
    (tmp_path / "ball" / "dataset.json").write_text(json.dumps(doc))
    unclipped = vc.load_dataset(tmp_path / "ball")
    mae = {}
    for m, d in (("barycentric", ds), ("rbf", ds), ("rbf, clipped samples kept", unclipped)):
        err = []
        for e in held:
            photo = vc.read_image(tmp_path / "ball" / e["image"], transfer="linear") / np.array(e["intensity"])
            img = vc.relight(d, [vc.DirectionalLight(np.array(e["direction"]), 1.0)], method=m.split(",")[0])
            err.append(gray_levels(img * 2.4, photo * 2.4, ds.mask))
        mae[m] = float(np.mean(err))
    assert mae["rbf"] * RBF_REAL_GAIN < mae["barycentric"], mae
    assert mae["rbf"] < mae["rbf, clipped samples kept"], mae
