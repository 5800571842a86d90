"""vidcomp import: DiLiGenT-style folders and RTI .lp files into distant-light datasets (docs/formats.md 2).

The capture is made here: a Lambertian sphere seen orthographically under distant lights on a
cone in front of it (as a photometric-stereo dome holds them), each light with its own RGB
intensity, stored as 16-bit PNG, so every unit-light image is known exactly.
"""

import json

import numpy as np
import pytest
from capture import SIZE, cone_directions, make_capture, sphere_normals
from tolerances import IMPORT_16BIT_REL

import vidcomp as vc
from vidcomp.pipeline import import_dataset
from vidcomp.cli import main
from vidcomp.dataset.importer import DILIGENT_TO_SCENE
from vidcomp.io import write_image

def test_diligent_folder_becomes_a_distant_dataset(tmp_path):
    dirs, inten, unit = make_capture(tmp_path / "cap")
    assert main(["import", str(tmp_path / "cap"), "-o", str(tmp_path / "ds")]) == 0
    doc = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert doc["light_surface"] == {"kind": "distant"} and doc["color"] == "linear" and "intrinsics" not in doc
    assert doc["lights"][0]["saturation"] == 65535
    ds = vc.load_dataset(tmp_path / "ds")
    assert ds.distant and ds.K is None and ds.points is None and ds.mask.sum() > 0.6 * SIZE * SIZE
    np.testing.assert_allclose(ds.positions, dirs * DILIGENT_TO_SCENE, atol=1e-6)
    np.testing.assert_allclose(ds.intensity, inten, rtol=1e-6)
    # images divided by their intensity: the unit-light images, to 16-bit quantisation
    for k in (0, 7, 20):
        np.testing.assert_allclose(ds.image(k), unit[k], atol=IMPORT_16BIT_REL * unit.max())
    assert not ds.clipped.any()


def test_lp_file_and_its_relative_paths(tmp_path):
    dirs, inten, unit = make_capture(tmp_path / "cap", intensities=np.ones((31, 3)))
    lines = [f"{len(dirs)}"] + [f"cap/{k + 1:03d}.png {d[0]:.6f} {d[1]:.6f} {d[2]:.6f}" for k, d in enumerate(dirs)]
    (tmp_path / "dome.lp").write_text("\n".join(lines) + "\n")
    assert main(["import", str(tmp_path / "dome.lp"), "-o", str(tmp_path / "ds"),
                 "--mask", str(tmp_path / "cap" / "mask.png")]) == 0
    ds = vc.load_dataset(tmp_path / "ds")
    np.testing.assert_allclose(ds.positions, dirs * DILIGENT_TO_SCENE, atol=1e-6)
    assert ds.intensity is None and ds.mask is not None
    np.testing.assert_allclose(ds.image(3), unit[3], atol=IMPORT_16BIT_REL * unit.max())


def _lp(tmp_path, body):
    make_capture(tmp_path / "cap", dirs=cone_directions()[:8], intensities=np.ones((8, 3)))
    (tmp_path / "x.lp").write_text(body)
    return tmp_path / "x.lp"


GOOD = "".join(f"cap/{k + 1:03d}.png 0.{k} 0.1 0.9\n" for k in range(8))


@pytest.mark.parametrize("body, where, what", [
    ("9\n" + GOOD, "x.lp:1", "says 9 lights"),
    ("8\n" + GOOD.replace("cap/004.png", "cap/none.png"), "x.lp:5", "does not exist"),
    ("8\n" + GOOD.replace("0.3 0.1 0.9", "nan 0.1 0.9"), "x.lp:5", "not finite"),
    ("8\n" + GOOD.replace("0.3 0.1 0.9", "0 0 0"), "x.lp:5", "zero"),
    ("8\n" + GOOD.replace("0.3 0.1 0.9", "0.3 0.1"), "x.lp:5", "expected 'image x y z'"),
    ("eight\n" + GOOD, "x.lp:1", "number of lights"),
])
def test_bad_lp_files_are_refused_naming_file_and_line(tmp_path, capsys, body, where, what):
    lp = _lp(tmp_path, body)
    assert main(["import", str(lp), "-o", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and where in err and what in err, err
    assert not (tmp_path / "ds").exists() and not list(tmp_path.glob(".ds.*"))


def test_bad_intensities_sizes_and_outputs_are_refused(tmp_path, capsys):
    make_capture(tmp_path / "cap")
    bad = tmp_path / "bad.txt"
    bad.write_text("1 1 1\n" * 30 + "1 -1 1\n")
    assert main(["import", str(tmp_path / "cap"), "-o", str(tmp_path / "ds"), "--intensities", str(bad)]) == 2
    assert "bad.txt:31" in capsys.readouterr().err
    write_image(tmp_path / "cap" / "005.png", np.zeros((SIZE, SIZE + 2, 3), np.float32), pixel_format="uint16", transfer="linear")
    assert main(["import", str(tmp_path / "cap"), "-o", str(tmp_path / "ds")]) == 2
    assert "005.png" in capsys.readouterr().err and not (tmp_path / "ds").exists()
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    assert main(["import", str(tmp_path / "cap"), "-o", str(tmp_path / "full")]) == 2
    assert "not an empty directory" in capsys.readouterr().err


@pytest.fixture(scope="module")
def distant(tmp_path_factory):
    root = tmp_path_factory.mktemp("distant")
    make_capture(root / "cap")
    import_dataset(root / "cap", root / "ds")
    return vc.load_dataset(root / "ds")


def test_distant_dataset_relights_directional_area_and_refuses_point_and_depth(distant):
    d = np.array([0.2, -0.25, -0.95])
    d /= np.linalg.norm(d)
    truth = np.clip(np.einsum("hwc,c->hw", np.nan_to_num(sphere_normals()) * DILIGENT_TO_SCENE, d), 0, None)[..., None] \
        * np.array([0.5, 0.4, 0.3]) * 0.8
    for method in ("barycentric", "rbf", "nearest"):
        img = vc.relight(distant, [vc.DirectionalLight(d, 1.0)], method=method)
        assert np.abs(img - truth)[distant.mask].mean() < (0.02 if method == "nearest" else 0.004), method
    # an area light is a bundle of directions from the object: a tiny one is its centre's direction
    area = vc.AreaLight(d * 10, [0.01, 0, 0], [0, 0.01, 0], 1.0)
    np.testing.assert_allclose(vc.relight(distant, [area], method="barycentric"),
                               vc.relight(distant, [vc.DirectionalLight(d, 1.0)], method="barycentric"), atol=1e-4)
    with pytest.raises(vc.InputError, match="point light"):
        vc.relight(distant, [vc.PointLight(d, 1.0)], method="barycentric")
    with pytest.raises(vc.InputError, match="distant"):
        vc.relight(distant, [vc.DirectionalLight(d, 1.0)], method="depth")
