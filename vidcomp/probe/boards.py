"""Synthetic checkerboard views through a lens model (for tests and for checking a calibration)."""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["board_image", "board_poses"]


def board_image(lens, rvec, tvec, board=(9, 6), square=0.03, ss=2):
    """(H, W) uint8: a checkerboard of ``board`` inner corners at pose (rvec, tvec), seen through ``lens``.

    The board's origin is its first inner corner, x along the columns, y along
    the rows (OpenCV's object-point convention); ``ss`` x ``ss`` supersampling.
    """
    w, h = lens.size
    u, v = np.meshgrid((np.arange(w * ss) + 0.5) / ss - 0.5, (np.arange(h * ss) + 0.5) / ss - 0.5)
    d = lens.unproject(np.stack([u, v], -1))
    R = cv2.Rodrigues(np.asarray(rvec, float))[0]
    t = np.asarray(tvec, float)
    n = R[:, 2]
    denom = d @ n
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (t @ n) / np.where(np.abs(denom) > 1e-9, denom, np.nan)
    X = d * s[..., None] - t
    bx, by = X @ R[:, 0], X @ R[:, 1]
    ok = (s > 0) & np.isfinite(s)
    i, j = np.floor(bx / square + 1), np.floor(by / square + 1)
    inb = ok & (i >= 0) & (i < board[0] + 1) & (j >= 0) & (j < board[1] + 1)
    val = np.where(inb, np.where(((i + j) % 2) == 0, 0.1, 0.9), np.where(ok, 0.6, 0.0))
    val = np.nan_to_num(val).reshape(h, ss, w, ss).mean((1, 3))
    return (val * 255).astype(np.uint8)


def board_poses(n, rng, *, max_off_axis=1.2, board=(9, 6), square=0.03):
    """``n`` (rvec, tvec) poses of the board around the lens, up to ``max_off_axis`` radians off its axis."""
    out = []
    half = np.array([(board[0] - 1) * square / 2, (board[1] - 1) * square / 2, 0])
    for _ in range(n):
        ang, off = rng.uniform(0, 2 * math.pi), rng.uniform(0, max_off_axis)
        c = np.array([math.sin(off) * math.cos(ang), math.sin(off) * math.sin(ang), math.cos(off)])
        c *= rng.uniform(0.18, 0.3)
        rvec = rng.normal(0, 0.3, 3)
        R = cv2.Rodrigues(rvec)[0]
        out.append((rvec, c - R @ half))
    return out
