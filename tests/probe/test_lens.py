import math

import cv2
import numpy as np
import pytest
from tolerances import LENS_CENTRE_ABS, LENS_OMNIDIR_ABS, LENS_ROUND_TRIP_DEG

from vidcomp import InputError
from vidcomp.probe import load_lens, save_lens
from vidcomp.probe.synthetic import fisheye_lens


@pytest.mark.parametrize("model", ["fisheye", "omnidir"])
def test_round_trip_centre_edge_and_beyond_90(model):
    lens = fisheye_lens(model=model)
    angles = np.radians([0.0, 1e-7, 0.5, 30.0, 89.9, 90.0, 94.0])
    az = np.radians(37.0)
    d = np.stack([np.sin(angles) * np.cos(az), np.sin(angles) * np.sin(az), np.cos(angles)], 1)
    px = lens.project(d)
    back = lens.unproject(px)
    err = np.degrees(np.arccos(np.clip(np.sum(back * d, 1), -1, 1)))
    assert np.all(err < LENS_ROUND_TRIP_DEG)
    assert np.allclose(lens.unproject(lens.K[:2, 2][None])[0], [0, 0, 1], atol=LENS_CENTRE_ABS)   # the centre exactly
    assert lens.unproject(px)[-1, 2] < 0                                                # past 90 degrees: z < 0


def test_omnidir_beyond_180_field():
    lens = fisheye_lens(model="omnidir", fov_deg=200.0, xi=1.5)
    d = np.array([[math.sin(math.radians(99)), 0, math.cos(math.radians(99))]])
    assert np.allclose(lens.unproject(lens.project(d)), d, atol=LENS_OMNIDIR_ABS)


def test_yaml_round_trip_and_opencv_forms(tmp_path):
    lens = fisheye_lens(model="omnidir")
    lens.R = cv2.Rodrigues(np.array([0.1, -0.2, 0.3]))[0]
    p = tmp_path / "lens.yaml"
    save_lens(p, lens)
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    assert fs.getNode("model").string() == "omnidir" and fs.getNode("K").mat().shape == (3, 3)
    fs.release()
    back = load_lens(p)
    assert back.model == "omnidir" and np.allclose(back.K, lens.K) and np.allclose(back.R, lens.R)
    assert back.xi == pytest.approx(lens.xi)
    text = p.read_text().replace("%YAML:1.0", "%YAML 1.2")
    text = text.replace("rows: 1\n   cols: 4", "rows: 4\n   cols: 1")
    text = text.replace(f"xi: {back.xi:.16g}", "xi: !!opencv-matrix\n   rows: 1\n   cols: 1\n   dt: d\n   data: [ 1.2 ]")
    (tmp_path / "b.yaml").write_text(text)
    b = load_lens(tmp_path / "b.yaml")
    assert np.allclose(b.D, lens.D) and b.xi == pytest.approx(1.2)


@pytest.mark.parametrize("edit, match", [
    (lambda t: t.replace("model: fisheye", "model: pinhole"), "unknown model 'pinhole'"),
    (lambda t: t.replace("K:", "Kx:"), "missing 'K'"),
])
def test_yaml_errors(tmp_path, edit, match):
    p = tmp_path / "l.yaml"
    save_lens(p, fisheye_lens())
    p.write_text(edit(p.read_text()))
    with pytest.raises(InputError, match=match):
        load_lens(p)


def test_image_circle_from_the_file(tmp_path):
    lens = fisheye_lens(size=320)
    lens.circle = ((160.0, 158.0), 150.0)
    save_lens(tmp_path / "a.yaml", lens)
    assert load_lens(tmp_path / "a.yaml").circle == ((160.0, 158.0), 150.0)
    text = (tmp_path / "a.yaml").read_text()
    start = text.index("circle_center")
    end = text.index("circle_radius")
    (tmp_path / "b.yaml").write_text(text[:start] + "circle_center: [ 161.0, 157.0 ]\n" + text[end:])
    assert load_lens(tmp_path / "b.yaml").circle == ((161.0, 157.0), 150.0)


SAMPLE_LENS = __import__("conftest").ROOT / "calib" / "statue_probe.yaml"


@pytest.mark.parametrize("edit, match", [
    (lambda t: t.replace("K: !!opencv-matrix", "K_old: !!opencv-matrix") + "K: [1, 2, 3]\n", "'K'"),
    (lambda t: t.replace("image_width: 256", "image_width: .inf"), "image size"),
    (lambda t: t.replace("image_width: 256", "image_width: .nan"), "image size"),
    (lambda t: t.replace("image_width: 256", "image_width: 1e9"), "image size"),
    (lambda t: t.replace("model: fisheye", "model: omnidir") + "xi: []\n", "'xi'"),
    (lambda t: t.replace("model: fisheye", "model: omnidir") + "xi: -1.0\n", "'xi' must be finite"),
    (lambda t: t.replace("-0.02,", ".nan,"), "'D' must hold 4 finite"),
    (lambda t: t.replace("model: fisheye", "model: [fisheye]"), "model"),
    (lambda t: "{{{{ not yaml", "is not a line of a lens file"),
])
def test_malformed_lens_files_are_input_errors(tmp_path, edit, match):
    """Nodes of the wrong type or value are refused naming the file, never an exception from OpenCV or numpy."""
    bad = tmp_path / "lens.yaml"
    bad.write_text(edit(SAMPLE_LENS.read_text()))
    with pytest.raises(InputError, match=f"lens.yaml: .*({match})"):
        load_lens(bad)


def test_mutated_lens_files_load_or_are_refused(tmp_path):
    """A small mutation fuzz (OpenEXR's style: bytes overwritten in a sliding window, up to 10 % of the file):
    every mutant either loads or raises InputError."""
    rng = np.random.default_rng(7)
    good = SAMPLE_LENS.read_bytes()
    outcomes = {"loaded": 0, "refused": 0}
    for case in range(300):
        data = bytearray(good)
        n = int(rng.integers(1, max(2, len(data) // 10)))
        start = int(rng.integers(0, len(data) - n))
        data[start:start + n] = rng.integers(0, 256, n, dtype=np.uint8).tobytes() if case % 2 else \
            bytes(rng.choice(list(b"0123456789.-+eE:[], \n!abcinfn"), n))
        p = tmp_path / f"m{case}.yaml"
        p.write_bytes(bytes(data))
        try:
            load_lens(p)
            outcomes["loaded"] += 1
        except InputError:
            outcomes["refused"] += 1
    assert outcomes["refused"] > 0 and sum(outcomes.values()) == 300
