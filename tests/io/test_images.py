import numpy as np
import pytest
from tolerances import ENCODED_ROUNDING, IMAGE_ROUND_TRIP

from vidcomp import InputError, read_image, write_image
from vidcomp.colour import eotf_inverse_sRGB


@pytest.mark.parametrize("ext, tol", list(IMAGE_ROUND_TRIP.items()))
def test_round_trip(tmp_path, ext, tol):
    rng = np.random.default_rng(1)
    img = rng.random((6, 7, 3)).astype(np.float32)
    write_image(tmp_path / f"a{ext}", img)
    back = read_image(tmp_path / f"a{ext}")
    if ext == ".png":  # 8-bit sRGB: compare encoded values
        assert np.abs(eotf_inverse_sRGB(back) - eotf_inverse_sRGB(img)).max() <= tol + ENCODED_ROUNDING
    else:
        assert np.allclose(back, img, rtol=tol, atol=tol)


def test_write_refuses_nonfinite_and_leaves_nothing(tmp_path):
    img = np.ones((4, 4, 3), np.float32)
    img[1, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        write_image(tmp_path / "x.exr", img)
    assert list(tmp_path.iterdir()) == []


def test_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_image(tmp_path / "none.exr")
    with pytest.raises(InputError, match="unknown output format .xyz"):
        write_image(tmp_path / "a.xyz", np.zeros((2, 2)))
    with pytest.raises(InputError, match="output directory"):
        write_image(tmp_path / "no" / "a.png", np.zeros((2, 2)))


def test_exr_keeps_hdr_values(tmp_path):
    img = np.array([[[1e6, 7e4, 0.5]]], np.float32)
    write_image(tmp_path / "h.exr", img)
    assert np.array_equal(read_image(tmp_path / "h.exr"), img)
