import numpy as np
import pytest

from vidcomp import InputError, read_image, write_image
from vidcomp.colour import eotf_inverse_sRGB, eotf_sRGB


def test_srgb_known_values_and_round_trip():
    # IEC 61966-2-1: 0.5 encoded is 0.2140 linear; the linear segment below 0.04045
    assert abs(float(eotf_sRGB(0.5)) - 0.21404) < 1e-4
    assert abs(float(eotf_sRGB(0.04)) - 0.04 / 12.92) < 1e-7
    x = np.linspace(0, 4, 1001, dtype=np.float32)  # HDR above 1 survives
    assert np.allclose(eotf_sRGB(eotf_inverse_sRGB(x)), x, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("ext, tol", [(".exr", 1e-3), (".tif", 1e-7), (".png", 0.5 / 255), (".hdr", 1e-2)])
def test_round_trip(tmp_path, ext, tol):
    rng = np.random.default_rng(1)
    img = rng.random((6, 7, 3)).astype(np.float32)
    write_image(tmp_path / f"a{ext}", img)
    back = read_image(tmp_path / f"a{ext}")
    if ext == ".png":  # 8-bit sRGB: compare encoded values
        assert np.abs(eotf_inverse_sRGB(back) - eotf_inverse_sRGB(img)).max() <= tol + 1e-6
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
