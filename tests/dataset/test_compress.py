"""PCA-compressed datasets: relighting without decompressing, error against the full dataset."""

import numpy as np
import pytest
from conftest import SAMPLE, gray_levels
from tolerances import PCA_64_LEVELS, PCA_ALL_COMPONENTS_REL, PCA_SUPERPOSITION_ABS, PCA_SUPERPOSITION_REL

import vidcomp as vc
from vidcomp.dataset.compress import pca_fit


def test_exact_with_all_components(phong10):
    n = len(phong10.positions)
    pca = pca_fit(phong10.images, n - 1)
    assert np.allclose(pca.image(7), phong10.images[7], atol=PCA_ALL_COMPONENTS_REL * phong10.images.max())


def test_superposition_matches_reconstruction(phong10):
    pca = pca_fit(phong10.images, 12)
    idx = np.array([3, 9, 40])
    coef = np.array([[0.2], [0.5], [1.3]], np.float32)
    stack, c = pca.superposition(idx, coef)
    got = np.tensordot(c[:, 0], stack, axes=1)
    want = sum(coef[j, 0] * pca.image(i) for j, i in enumerate(idx))
    assert np.allclose(got, want, rtol=PCA_SUPERPOSITION_REL, atol=PCA_SUPERPOSITION_ABS)


def test_relight_from_pca_converges_with_k():
    ds = vc.load_dataset(SAMPLE / "dataset")
    lights = vc.load_lights(SAMPLE / "truth" / "several.json")
    full = vc.relight(ds, lights, method="barycentric")
    errs = []
    for k in (4, 16, 64):
        ds.compressed = pca_fit(ds.images, k)
        errs.append(gray_levels(vc.relight(ds, lights, method="barycentric"), full, ds.mask))
    ds.compressed = None
    assert errs[0] > errs[1] > errs[2] and errs[2] < PCA_64_LEVELS, errs


def test_bad_k(phong10):
    with pytest.raises(ValueError, match="k must be in"):
        pca_fit(phong10.images, len(phong10.positions))


def test_pack_compress_cli(small_dataset_dir, tmp_path, capsys):
    import json
    import shutil

    from vidcomp.cli import main
    d = tmp_path / "d"
    shutil.copytree(small_dataset_dir, d)
    assert main(["pack", str(d), "--compress", "pca:8"]) == 0
    assert (d / "vidcomp.pack" / "pca.npz").is_file()
    pos = json.loads((d / "dataset.json").read_text())["lights"][5]["position"]
    (tmp_path / "l.json").write_text(json.dumps({"lights": [{"type": "point", "position": pos}]}))
    assert main(["relight", str(d), "--lights", str(tmp_path / "l.json"), "--method", "barycentric",
                 "--compressed", "-o", str(tmp_path / "o.exr")]) == 0
    assert main(["pack", str(d), "--compress", "svd"]) == 2
    assert main(["relight", str(small_dataset_dir), "--lights", str(tmp_path / "l.json"), "--compressed",
                 "-o", str(tmp_path / "o2.exr")]) == 2
    assert "no up-to-date compressed store" in capsys.readouterr().err
