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
