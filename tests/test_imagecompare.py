"""The tests' image comparison (tests/imagecompare.py): the threshold, fail-fraction and hard-limit rule."""

import imagecompare
import numpy as np
import pytest
from imagecompare import assert_images_close

import vidcomp as vc


@pytest.fixture
def failures(tmp_path, monkeypatch):
    monkeypatch.setattr(imagecompare, "FAILURES", tmp_path)
    return tmp_path


def _pair(dtype=np.uint8):
    rng = np.random.default_rng(0)
    ref = rng.integers(10, 240, (20, 30, 3)).astype(dtype)
    return ref.copy(), ref


def test_passes_within_threshold(failures):
    got, ref = _pair()
    got[::2] += 1                                     # every pixel of half the rows off by one level
    assert_images_close(got, ref, threshold=1, name="within")
    assert_images_close(got.astype(np.float32) / 255, ref.astype(np.float32) / 255, threshold=1.5 / 255,
                        name="within_float")
    assert not any(failures.iterdir())


def test_fails_beyond_the_fail_fraction(failures):
    got, ref = _pair()
    got[0, :6, 1] += 5                                # 6 of 600 pixels (1%) over the threshold
    assert_images_close(got, ref, threshold=1, fail_fraction=0.01, name="at_fraction")
    got[1, 0, 0] += 5                                 # 7 of 600
    with pytest.raises(AssertionError, match=r"7 of 600 pixels .* max difference 5"):
        assert_images_close(got, ref, threshold=1, fail_fraction=0.01, name="beyond_fraction")
    mask = np.zeros(ref.shape[:2], bool)
    mask[2:] = True                                   # the failing pixels are outside the mask
    assert_images_close(got, ref, threshold=1, mask=mask, name="masked")


def test_fails_on_the_hard_limit(failures):
    got, ref = _pair()
    got[5, 5, 2] += 4                                 # one pixel, well within the fraction, but past the hard limit
    assert_images_close(got, ref, threshold=1, fail_fraction=0.01, hard_limit=4, name="at_limit")
    with pytest.raises(AssertionError, match="hard limit 3"):
        assert_images_close(got, ref, threshold=1, fail_fraction=0.01, hard_limit=3, name="hard")


@pytest.mark.parametrize("dtype, ext", [(np.uint8, ".png"), (np.float32, ".exr")])
def test_writes_the_three_images_on_failure(failures, dtype, ext):
    got, ref = _pair(dtype)
    got[3, 4] += 9
    with pytest.raises(AssertionError, match=str(failures / "frame_3")):
        assert_images_close(got, ref, threshold=1, name="frame 3")
    out = failures / "frame_3"
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}{ext}" for n in ("difference", "reference", "result"))
    diff = vc.read_image(out / f"difference{ext}", raw=True)
    scale = 255 if dtype == np.uint8 else 1
    assert np.array_equal(np.rint(diff[..., :3] * scale), np.abs(got.astype(float) - ref.astype(float)))
