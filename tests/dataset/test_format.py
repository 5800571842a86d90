"""dataset.json validation (spec section 2): every violation is one clear InputError."""

import json
import os
import shutil

import numpy as np
import pytest
from tolerances import SPHERE_FIT_M

from vidcomp import InputError, load_dataset
from vidcomp.dataset import fit_sphere


@pytest.fixture
def ds_dir(small_dataset_dir, tmp_path):
    d = tmp_path / "ds"
    shutil.copytree(small_dataset_dir, d)
    return d


def _edit(d, fn):
    p = d / "dataset.json"
    doc = json.loads(p.read_text())
    fn(doc)
    p.write_text(json.dumps(doc))


def test_loads(ds_dir):
    ds = load_dataset(ds_dir)
    assert ds.images.shape == (len(ds.positions), 48, 64, 1)
    assert ds.depth is not None and ds.mask is not None and ds.mask.any()
    assert not ds.surface_fitted


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.pop("width"), "missing required key 'width'"),
    (lambda d: d.pop("lights"), "missing required key 'lights'"),
    (lambda d: d.update(format="vidcomp.dataset/2"), "'format' must be"),
    (lambda d: d.update(width=0), "'width' must be a positive integer"),
    (lambda d: d["intrinsics"].update(fx=-1), "'fx' must be positive"),
    (lambda d: d.update(color="gamma22"), "unknown transfer function 'gamma22'; valid: linear, srgb"),
    (lambda d: d.update(lights=d["lights"][:2]), "at least 3 lights"),
    (lambda d: d["lights"][3].update(position=[float("nan"), 0, 0]), r"lights\[3\].*not finite"),
    (lambda d: d["lights"][3].update(position=[1, 2]), r"lights\[3\].*3 numbers"),
    (lambda d: d["lights"][3].update(position=[10 ** 400, 0, 0]), r"lights\[3\].*not finite"),  # beyond float64
    (lambda d: d["intrinsics"].update(fx=10 ** 400), "'fx' must be a finite number"),
    (lambda d: d["lights"][5].update(position=d["lights"][4]["position"]), r"lights\[4\] and lights\[5\] have the same position"),
    (lambda d: d["lights"][0].update(image="../escape.exr"), "leads outside the dataset directory"),
    (lambda d: d["lights"][0].update(image="/etc/passwd"), "absolute path"),
    (lambda d: d["lights"][0].update(image="lights/missing.exr"), "missing.exr: no such file"),
    (lambda d: d.update(light_surface={"kind": "cube"}), "'kind' must be 'sphere'"),
    (lambda d: d.update(depth="../d.exr"), "'depth'.*outside"),
    (lambda d: d.update(background="nowhere"), "not a dataset directory"),
])
def test_violations(ds_dir, edit, match):
    _edit(ds_dir, edit)
    with pytest.raises(InputError, match=match):
        load_dataset(ds_dir)


def test_wrong_size_and_unreadable_image(ds_dir):
    from vidcomp.io import write_image
    write_image(ds_dir / "lights" / "0002.exr", np.zeros((10, 10, 1)))
    with pytest.raises(InputError, match=r"0002.exr: image is 10x10, dataset.json says 64x48"):
        load_dataset(ds_dir)
    (ds_dir / "lights" / "0002.exr").write_bytes(b"not an image")
    with pytest.raises(InputError, match="0002.exr: cannot read image"):
        load_dataset(ds_dir)


def test_link_out_is_rejected(ds_dir, tmp_path):
    outside = tmp_path / "outside.exr"
    shutil.copy(ds_dir / "lights" / "0000.exr", outside)
    os.symlink(outside, ds_dir / "lights" / "link.exr")
    _edit(ds_dir, lambda d: d["lights"][0].update(image="lights/link.exr"))
    with pytest.raises(InputError, match="outside the dataset directory"):
        load_dataset(ds_dir)


def test_not_json_and_missing(tmp_path):
    with pytest.raises(InputError, match="no such dataset directory"):
        load_dataset(tmp_path / "nope")
    (tmp_path / "dataset.json").write_text("{oops")
    with pytest.raises(InputError, match="not valid JSON"):
        load_dataset(tmp_path)


def test_unknown_keys_ignored_and_sphere_fitted(ds_dir):
    def edit(d):
        d["rig"] = {"exposure": 3}
        d["lights"][0]["theta"] = 12.0
        d.pop("light_surface")
    _edit(ds_dir, edit)
    ds = load_dataset(ds_dir)
    assert ds.surface_fitted
    assert np.allclose(ds.center, [0, 0, 1], atol=SPHERE_FIT_M) and abs(ds.radius - 0.6) < SPHERE_FIT_M


def test_fit_sphere_rejects_coplanar():
    with pytest.raises(ValueError, match="coplanar"):
        fit_sphere(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]]))
