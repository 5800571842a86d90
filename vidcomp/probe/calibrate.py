"""Checkerboard calibration of the probe lens (``cv2.fisheye`` or ``cv2.omnidir``) and its orientation.

OpenCV's fisheye calibration fails in practice in three ways, each handled:

* the board is not found in a view (distorted edges, blur): the view is
  skipped and named;
* a view makes the problem ill-conditioned (``CALIB_CHECK_COND``: OpenCV
  names the array) or breaks the extrinsic initialisation: the view is
  dropped and the calibration retried, and the dropped views are reported;
* too few usable views: a clear error (at least ``MIN_VIEWS``).

The orientation ``R`` (probe frame -> scene frame) cannot come from a
checkerboard: :func:`fit_rotation` finds it from directions measured in the
probe (detected lights) and the same lights' known scene directions (the
Wahba problem, solved by SVD: Kabsch).
"""

from __future__ import annotations

import itertools
import logging
import math
import re
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError
from .lens import Lens

__all__ = ["find_corners", "calibrate", "fit_rotation", "CalibrationResult", "MIN_VIEWS"]

log = logging.getLogger("vidcomp")
MIN_VIEWS = 4


@dataclass
class CalibrationResult:
    lens: Lens
    rms: float                 # pixels
    per_view: dict             # image name -> RMS reprojection error (pixels)
    skipped: dict              # image name -> why it was not used


def find_corners(gray_u8, board):
    """Inner-corner pixels (M, 2) of a ``board = (cols, rows)`` checkerboard, refined to sub-pixel, or None."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(gray_u8, board, flags=flags)
    if not ok:
        try:
            ok, corners = cv2.findChessboardCornersSB(gray_u8, board, flags=cv2.CALIB_CB_EXHAUSTIVE)
        except cv2.error:
            ok = False
        if not ok:
            return None
        return corners.reshape(-1, 2).astype(np.float64)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    corners = cv2.cornerSubPix(gray_u8, corners, (5, 5), (-1, -1), crit)
    return corners.reshape(-1, 2).astype(np.float64)


def calibrate(images, names, *, model="fisheye", board=(9, 6), square=0.03) -> CalibrationResult:
    """Calibrate from checkerboard images.

    Parameters
    ----------
    images : list of (H, W) uint8 gray images, all the same size
    names : list of str, for messages
    model : 'fisheye' or 'omnidir';  board : (cols, rows) inner corners;  square : metres
    """
    h, w = images[0].shape[:2]
    obj = np.zeros((board[0] * board[1], 3), np.float64)
    obj[:, :2] = np.mgrid[0:board[0], 0:board[1]].T.reshape(-1, 2) * square
    views, skipped = [], {}
    for img, name in zip(images, names):
        if img.shape[:2] != (h, w):
            raise InputError(name, f"image is {img.shape[1]}x{img.shape[0]}, the first is {w}x{h}")
        c = find_corners(img, board)
        if c is None:
            skipped[name] = f"no {board[0]}x{board[1]} board found"
        else:
            views.append((name, c))
    while True:
        if len(views) < MIN_VIEWS:
            raise InputError(names[0] if names else "images", f"only {len(views)} usable views "
                             f"(at least {MIN_VIEWS} needed; {len(skipped)} skipped)")
        try:
            lens, rms, per_view = _run(model, obj, views, (w, h))
            break
        except cv2.error as exc:
            bad = _bad_view(str(exc), len(views))
            name = views[bad][0]
            skipped[name] = "ill-conditioned (dropped by CALIB_CHECK_COND / extrinsic initialisation)"
            log.info("%s: dropped (%s), retrying", name, str(exc).strip().splitlines()[-1][:80])
            del views[bad]
    return CalibrationResult(lens, rms, per_view, skipped)


def _bad_view(msg, n):
    m = re.search(r"input array (\d+)", msg)
    if m and int(m.group(1)) < n:
        return int(m.group(1))
    return n - 1  # OpenCV did not say which: drop the last and retry


def _run(model, obj, views, size):
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-10)
    w, h = size
    if model == "fisheye":
        op = [obj.reshape(-1, 1, 3) for _ in views]
        ip = [c.reshape(-1, 1, 2) for _, c in views]
        K = np.array([[w / 3.2, 0, (w - 1) / 2], [0, w / 3.2, (h - 1) / 2], [0, 0, 1.0]])
        D = np.zeros((4, 1))
        flags = (cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_CHECK_COND | cv2.fisheye.CALIB_FIX_SKEW
                 | cv2.fisheye.CALIB_USE_INTRINSIC_GUESS)
        rms, K, D, rvecs, tvecs = cv2.fisheye.calibrate(op, ip, (w, h), K, D, flags=flags, criteria=crit)
        lens = Lens("fisheye", np.asarray(K, float), np.asarray(D, float).ravel(), (w, h))
        per_view = {}
        for (name, c), rv, tv in zip(views, rvecs, tvecs):
            proj, _ = cv2.fisheye.projectPoints(obj.reshape(-1, 1, 3), rv, tv, K, D)
            per_view[name] = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - c) ** 2, 1))))
        return lens, float(rms), per_view
    op = [obj.reshape(1, -1, 3) for _ in views]
    ip = [c.reshape(1, -1, 2) for _, c in views]
    K = np.zeros((3, 3))
    xi = np.zeros((1, 1))
    D = np.zeros((1, 4))
    rms, K, xi, D, rvecs, tvecs, idx = cv2.omnidir.calibrate(op, ip, (w, h), K, xi, D,
                                                             cv2.omnidir.CALIB_FIX_SKEW, crit)
    used = np.asarray(idx).ravel().tolist() if idx is not None else list(range(len(views)))
    lens = Lens("omnidir", np.asarray(K, float), np.asarray(D, float).ravel(), (w, h), float(np.ravel(xi)[0]))
    per_view = {}
    for k, rv, tv in zip(used, rvecs, tvecs):
        name, c = views[k]
        proj, _ = cv2.omnidir.projectPoints(obj.reshape(1, -1, 3), rv, tv, K, float(np.ravel(xi)[0]), D)
        per_view[name] = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - c) ** 2, 1))))
    return lens, float(rms), per_view


def fit_rotation(probe_dirs, scene_dirs, weights=None):
    """Rotation R with ``scene ~ R @ probe`` (least squares over unit vectors; Kabsch / Wahba).

    Parameters
    ----------
    probe_dirs, scene_dirs : (M, 3), M >= 2 non-parallel directions

    Returns
    -------
    R : (3, 3) rotation;  residual : (M,) angles in degrees
    """
    a = np.asarray(probe_dirs, float)
    b = np.asarray(scene_dirs, float)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    wts = np.ones(len(a)) if weights is None else np.asarray(weights, float)
    if len(a) < 2 or np.linalg.matrix_rank(a, tol=1e-6) < 2:
        raise ValueError("at least two non-parallel directions are needed")
    H = (wts[:, None] * b).T @ a
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    R = U @ np.diag([1, 1, d]) @ Vt
    res = np.degrees(np.arccos(np.clip(np.sum((a @ R.T) * b, 1), -1, 1)))
    return R, res


def match_rotation(pairs_probe, pairs_scene, where):
    """R from per-frame detections matched to known directions: the permutation per frame with the smallest
    mean residual (exhaustive; ``where`` names the known lights in errors).  Returns (R, residuals in degrees)."""
    n_perms = int(np.prod([math.factorial(len(f)) for f in pairs_probe], dtype=float))
    if n_perms > 5000:
        raise InputError(where, f"{n_perms} ways to match the detections to the known lights: "
                                "use fewer lights per frame (one or two) and more frames")
    best = None
    b = np.concatenate([np.asarray(t) for t in pairs_scene])
    for perms in itertools.product(*[list(itertools.permutations(range(len(f)))) for f in pairs_probe]):
        a = np.concatenate([np.asarray(f)[list(pm)] for f, pm in zip(pairs_probe, perms)])
        try:
            R, res = fit_rotation(a, b)
        except ValueError:
            continue
        if best is None or res.mean() < best[1].mean():
            best = (R, res)
    if best is None:
        raise InputError(where, "the known directions are all parallel: R is not determined")
    return best
