"""One image comparison for the tests, after OpenImageIO's testsuite rule (``idiff -fail -failpercent -hardfail``).

A pixel's difference is the largest absolute difference over its channels.  A pixel fails when its difference
exceeds ``threshold``; the comparison fails when more than ``fail_fraction`` of the (masked) pixels fail, or when
any pixel's difference exceeds ``hard_limit``.  On failure the result, the reference and |result - reference| are
written to ``tests/failures/<name>/`` (EXR for float images, PNG for uint8) and an AssertionError says how many
pixels failed, the largest difference and where the images are.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

FAILURES = Path(__file__).resolve().parent / "failures"


def _pixel_differences(result, reference):
    if np.issubdtype(result.dtype, np.integer) and np.issubdtype(reference.dtype, np.integer):
        d = np.abs(result.astype(np.int64) - reference.astype(np.int64))
    else:
        d = np.abs(result.astype(np.float64) - reference.astype(np.float64))
    return d.max(axis=2) if d.ndim == 3 else d


def _write(path: Path, img):
    from vidcomp.io import write_image
    if img.dtype == np.uint8:
        write_image(path.with_suffix(".png"), img.astype(np.float32) / 255, pixel_format="uint8", transfer="linear")
    else:
        write_image(path.with_suffix(".exr"), np.nan_to_num(img.astype(np.float32)), pixel_format="float")


def _write_failure(name, result, reference) -> Path:
    out = FAILURES / re.sub(r"[^A-Za-z0-9_.-]+", "_", name)
    out.mkdir(parents=True, exist_ok=True)
    if result.dtype == np.uint8 and reference.dtype == np.uint8:
        diff = np.abs(result.astype(np.int16) - reference.astype(np.int16)).astype(np.uint8)
    else:
        result, reference = result.astype(np.float32), reference.astype(np.float32)
        diff = np.abs(result - reference)
    for stem, img in (("result", result), ("reference", reference), ("difference", diff)):
        _write(out / stem, img)
    return out


def assert_images_close(result, reference, *, threshold, fail_fraction=0.0, hard_limit=None, mask=None, name):
    """Raise AssertionError unless ``result`` matches ``reference`` under the rule above.

    Parameters
    ----------
    result, reference : (H, W) or (H, W, C) arrays of one shape (uint8 levels, or float)
    threshold : a pixel fails when its difference is above this
    fail_fraction : the fraction of (masked) pixels allowed to fail
    hard_limit : no pixel's difference may be above this (None: no such limit)
    mask : (H, W) bool, the pixels compared (None: all)
    name : the folder under tests/failures/ the images are written to on failure
    """
    result, reference = np.asarray(result), np.asarray(reference)
    if result.shape != reference.shape:
        raise AssertionError(f"{name}: shapes differ: {result.shape} against {reference.shape}")
    d = _pixel_differences(result, reference)
    if mask is not None:
        d = d[np.asarray(mask, bool)]
    n = d.size
    failed = int(np.count_nonzero(d > threshold))
    worst = d.max() if n else 0
    too_many = n > 0 and failed > fail_fraction * n
    too_far = hard_limit is not None and worst > hard_limit
    if not (too_many or too_far):
        return
    where = _write_failure(name, result, reference)
    limit = "" if hard_limit is None else f", hard limit {hard_limit}"
    raise AssertionError(f"{name}: {failed} of {n} pixels ({100 * failed / max(n, 1):.3f}%) differ by more than "
                         f"{threshold} (allowed {100 * fail_fraction:.3f}%), max difference {worst}{limit}; "
                         f"result, reference and difference written to {where}")
