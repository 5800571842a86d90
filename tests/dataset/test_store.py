"""The packed store (``vidcomp pack``): float16 and 8-bit stores are used while fresh and read as their values."""

import json
import os
import shutil

import numpy as np
import pytest
from tolerances import F16_ABS, F16_REL, STORE8_LEVELS, STORE8_SIZE_RATIO

import vidcomp as vc
from vidcomp import InputError, PointLight, load_dataset, pack_dataset
from vidcomp.dataset.stack import Stack8


@pytest.fixture
def ds_dir(small_dataset_dir, tmp_path):
    d = tmp_path / "ds"
    shutil.copytree(small_dataset_dir, d)
    return d


@pytest.mark.slow
def test_pack_is_used_and_matches(ds_dir):
    ref = load_dataset(ds_dir)
    pack_dataset(ds_dir)
    packed = load_dataset(ds_dir)
    assert isinstance(packed.images, np.memmap) and packed.images.dtype == np.uint16
    assert np.allclose(packed.image(5), ref.image(5), rtol=F16_REL, atol=F16_ABS)
    from vidcomp import PointLight, relight
    light = [PointLight(ref.center + 0.3 * np.array([0.2, -0.6, -0.7]), 1.0)]
    for m in ("barycentric", "depth"):
        a, b = relight(ref, light, method=m), relight(packed, light, method=m)
        assert np.allclose(a, b, rtol=F16_REL, atol=F16_REL * a.max())
    # a changed source image makes the store stale: it is not used
    os.utime(ds_dir / "lights" / "0001.exr", ns=(1, 1))
    assert not isinstance(load_dataset(ds_dir).images, np.memmap)


def test_pack_hdr_goes_float32(ds_dir):
    from vidcomp.io import write_image
    write_image(ds_dir / "lights" / "0003.exr", np.full((48, 64, 1), 1e6), pixel_format="float")
    pack_dataset(ds_dir)
    ds = load_dataset(ds_dir)
    assert ds.images.dtype == np.float32 and ds.images[3].max() == 1e6


@pytest.mark.slow
def test_pack_8bit_is_used_and_close(ds_dir):
    from conftest import gray_levels
    ref = load_dataset(ds_dir)
    pack_dataset(ds_dir, bits=8)
    packed = load_dataset(ds_dir)
    assert isinstance(packed.images, Stack8) and packed.images.codes.dtype == np.uint8
    assert json.loads((ds_dir / "vidcomp.pack" / "manifest.json").read_text())["dtype"] == "srgb8"
    assert (ds_dir / "vidcomp.pack" / "images.npy").stat().st_size < ref.images.nbytes / STORE8_SIZE_RATIO  # float32 source
    light = [PointLight(ref.center + 0.3 * np.array([0.2, -0.6, -0.7]), 1.0)]
    for m in ("nearest", "barycentric", "depth"):
        a, b = vc.relight(ref, light, method=m), vc.relight(packed, light, method=m)
        # each image is off by at most half a code of its own scale (its peak), i.e. 0.45% of the peak
        # at the top code and less below it; a relit pixel is a weighted mean of such values, so
        # under 1 gray level on average
        assert gray_levels(a, b, ref.mask) < STORE8_LEVELS


def test_damaged_8bit_store_is_an_input_error(ds_dir):
    pack_dataset(ds_dir, bits=8)
    np.save(ds_dir / "vidcomp.pack" / "scale.npy", np.zeros(3, np.float32))
    with pytest.raises(InputError, match="scale.npy.*damaged"):
        load_dataset(ds_dir)


def test_pack_bits_cli(ds_dir, capsys):
    from vidcomp.cli import main
    assert main(["pack", str(ds_dir), "--bits", "8"]) == 0
    assert isinstance(load_dataset(ds_dir).images, Stack8)
    assert main(["pack", str(ds_dir)]) == 0
    assert load_dataset(ds_dir).images.dtype == np.uint16
    assert main(["pack", str(ds_dir), "--bits", "12"]) == 2
    assert "--bits" in capsys.readouterr().err
