"""Fisheye lens models (docs/formats.md section 4): OpenCV's Kannala-Brandt ``fisheye`` and Mei's ``omnidir``.

Both map a direction in the probe camera's frame (OpenCV: x right, y down,
z forward) to a pixel and back.  The inverse is the model's own, not
``undistortPoints`` (which returns ``x/z``, undefined at 90 degrees off-axis
and sign-flipped beyond): directions 90 degrees and more off the axis are
valid wherever the model reaches them.

Kannala-Brandt (``cv2.fisheye``): ``theta_d = theta (1 + k1 theta^2 + k2 theta^4
+ k3 theta^6 + k4 theta^8)``, pixel ``= K [theta_d x/r, theta_d y/r, 1]`` with
``theta`` the angle off the axis; inverted by Newton's method on theta.

Mei (``cv2.omnidir``): the direction on the unit sphere is projected from a
point ``xi`` behind the centre, ``m = (X, Y) / (Z + xi)``, then
radial-tangential distortion ``(k1, k2, p1, p2)`` and ``K`` (with skew
``K[0][1]``); inverted by fixed-point undistortion and the closed-form lift
``f = (xi + sqrt(1 + (1 - xi^2) r^2)) / (1 + r^2)``, ``X = (f x, f y, f - xi)``.

References
----------
J. Kannala, S. Brandt, "A generic camera model and calibration method for
conventional, wide-angle, and fish-eye lenses", PAMI 2006.
C. Mei, P. Rives, "Single view point omnidirectional camera calibration from
planar grids", ICRA 2007.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..io.images import MAX_PIXELS, atomic_path
from ..io.jsonfile import read_text

__all__ = ["Lens", "load_lens", "save_lens", "MODELS"]

MODELS = ("fisheye", "omnidir")


@dataclass
class Lens:
    """A calibrated probe lens.

    model : 'fisheye' or 'omnidir';  K : (3, 3);  D : (4,);  xi : float (omnidir)
    R : (3, 3) probe frame -> scene frame;  size : (width, height) pixels
    circle : ((u, v), radius) pixels, or None
    gain : float or None             detected intensities times this are in dataset-light units
    """
    model: str
    K: np.ndarray
    D: np.ndarray
    size: tuple
    xi: float = 0.0
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    circle: tuple | None = None
    gain: float | None = None  # probe units -> dataset-light units (vidcomp calibrate-gain), when measured

    # ----- forward: directions -> pixels -------------------------------------------------------
    def project(self, dirs):
        """(M, 3) directions in the probe frame -> (M, 2) pixels (NaN where the model cannot see)."""
        d = np.asarray(dirs, np.float64)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        if self.model == "fisheye":
            r = np.hypot(x, y)
            theta = np.arctan2(r, z)
            k1, k2, k3, k4 = self.D
            t2 = theta * theta
            td = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
            with np.errstate(invalid="ignore", divide="ignore"):
                s = np.where(r > 1e-12, td / np.maximum(r, 1e-300), 1.0)
            a, b = x * s, y * s
        else:
            den = z + self.xi
            with np.errstate(invalid="ignore", divide="ignore"):
                a = np.where(den > 1e-12, x / den, np.nan)
                b = np.where(den > 1e-12, y / den, np.nan)
            k1, k2, p1, p2 = self.D
            r2 = a * a + b * b
            rad = 1 + k1 * r2 + k2 * r2 * r2
            a, b = (a * rad + 2 * p1 * a * b + p2 * (r2 + 2 * a * a),
                    b * rad + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b)
        K = self.K
        u = K[0, 0] * a + K[0, 1] * b + K[0, 2]
        v = K[1, 1] * b + K[1, 2]
        return np.stack([u, v], axis=-1)

    # ----- inverse: pixels -> directions -------------------------------------------------------
    def unproject(self, pixels):
        """(M, 2) pixels -> (M, 3) unit directions in the probe frame (NaN outside the model's reach)."""
        p = np.asarray(pixels, np.float64)
        K = self.K
        b = (p[..., 1] - K[1, 2]) / K[1, 1]
        a = (p[..., 0] - K[0, 2] - K[0, 1] * b) / K[0, 0]
        if self.model == "fisheye":
            td = np.hypot(a, b)
            theta = _kb_inverse(td, self.D)
            with np.errstate(invalid="ignore", divide="ignore"):
                s = np.where(td > 1e-12, np.sin(theta) / np.maximum(td, 1e-300), 1.0)
            out = np.stack([a * s, b * s, np.cos(theta)], axis=-1)
        else:
            x, y = _undistort_radtan(a, b, self.D)
            r2 = x * x + y * y
            xi = self.xi
            disc = 1 + (1 - xi * xi) * r2
            with np.errstate(invalid="ignore"):
                f = (xi + np.sqrt(np.where(disc >= 0, disc, np.nan))) / (1 + r2)
            out = np.stack([f * x, f * y, f - xi], axis=-1)
        return out / np.linalg.norm(out, axis=-1, keepdims=True)

    def to_scene(self, dirs):
        """Probe-frame directions -> scene-frame directions (rotated by R)."""
        return np.asarray(dirs) @ self.R.T

    def max_angle(self) -> float:
        """Largest angle off the axis the model maps monotonically (radians)."""
        if self.model == "fisheye":
            th = np.linspace(0, math.pi, 2000)
            k1, k2, k3, k4 = self.D
            t2 = th * th
            td = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
            bad = np.nonzero(np.diff(td) <= 0)[0]
            return float(th[bad[0]]) if len(bad) else math.pi
        # Mei: x = sin(a) / (cos(a) + xi) grows while 1 + xi cos(a) > 0 (and is seen while cos(a) > -xi)
        if self.xi >= 1.0:
            return math.acos(-1.0 / self.xi)
        return math.acos(-self.xi)

    def image_circle(self):
        """((u, v), radius): from the file, else where the model's field of view (up to 180 deg) ends."""
        if self.circle is not None:
            return self.circle
        ang = min(self.max_angle(), math.radians(179.0)) - 1e-6
        c = (float(self.K[0, 2]), float(self.K[1, 2]))
        ring = np.array([[math.sin(ang) * math.cos(t), math.sin(ang) * math.sin(t), math.cos(ang)]
                         for t in np.linspace(0, 2 * math.pi, 16, endpoint=False)])
        px = self.project(ring)
        r = float(np.nanmin(np.hypot(px[:, 0] - c[0], px[:, 1] - c[1])))
        return c, r

    def solid_angle_map(self):
        """(H, W) float64 steradians per pixel (NaN outside the model), from the mapping's Jacobian."""
        w, h = self.size
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        d = self.unproject(np.stack([u, v], -1))
        du = self.unproject(np.stack([u + 0.5, v], -1)) - self.unproject(np.stack([u - 0.5, v], -1))
        dv = self.unproject(np.stack([u, v + 0.5], -1)) - self.unproject(np.stack([u, v - 0.5], -1))
        return np.abs(np.einsum("...i,...i", d, np.cross(du, dv)))


def _kb_inverse(td, D, iters=20):
    """Solve theta_d = theta (1 + k1 t^2 + ...) for theta by Newton (theta = theta_d at the centre)."""
    k1, k2, k3, k4 = D
    th = np.array(td, dtype=np.float64, copy=True)
    for _ in range(iters):
        t2 = th * th
        f = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - td
        df = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        step = f / np.where(np.abs(df) > 1e-12, df, 1e-12)
        th = th - step
        if np.nanmax(np.abs(step)) < 1e-14:
            break
    return np.clip(th, 0.0, math.pi)


def _undistort_radtan(a, b, D, iters=30):
    k1, k2, p1, p2 = D
    x, y = np.array(a, float), np.array(b, float)
    for _ in range(iters):
        r2 = x * x + y * y
        rad = 1 + k1 * r2 + k2 * r2 * r2
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x = (a - dx) / rad
        y = (b - dy) / rad
    return x, y


# ----- the YAML file (OpenCV FileStorage) --------------------------------------------------------

_NUM = r"[-+]?(?:\d+(?:\.\d*)?(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|\.(?:inf|Inf|INF|nan|NaN|NAN))"
_LIST = rf"{_NUM}(?:[ \t]*,[ \t]*{_NUM}){{0,63}}"  # numbers separated by commas: one way to match each line
# The lines a lens file may hold (what cv2.FileStorage writes, and the plain lists docs/formats.md allows).
# OpenCV's YAML parser can corrupt the heap on malformed text (glibc then aborts the process), so text is
# only given to it once every line is one of these.
_LENS_LINE = re.compile(rf"""
    %YAML[ :]1\.\d | ---
  | [ \t]*(?:\#.*)?
  | [A-Za-z_]\w{{0,63}}:[ \t]*(?:{_NUM}|!!opencv-matrix|"?[A-Za-z][\w.\-]{{0,63}}"?
                              |\[[ \t]*(?:{_LIST})?[ \t]*\])?[ \t]*(?:\#.*)?
  | [ \t]+(?:rows|cols):[ \t]*\d{{1,2}}
  | [ \t]+dt:[ \t]*[a-z]
  | [ \t]+data:[ \t]*\[[ \t]*(?:{_LIST})?[ \t]*,?[ \t]*\]?
  | [ \t]+{_LIST}[ \t]*,?[ \t]*\]?
""", re.X)
MAX_LENS_BYTES = 65536
MAX_LENS_LINE = 256  # characters (OpenCV writes lines under 100)


def _check_lens_text(text: str, path) -> None:
    if len(text) > MAX_LENS_BYTES or not text.isascii():
        raise InputError(path, f"not a lens file: over {MAX_LENS_BYTES:,} bytes or not ASCII text")
    for n, line in enumerate(text.splitlines(), 1):
        if len(line) > MAX_LENS_LINE or not _LENS_LINE.fullmatch(line):
            raise InputError(path, f"line {n} is not a line of a lens file ({line[:60]!r})")


def load_lens(path) -> Lens:
    """Read a lens calibration (docs/formats.md 4); accepts what OpenCV writes and reads."""
    path = Path(path)
    text = read_text(path)
    _check_lens_text(text, path)
    text = re.sub(r"^%YAML[ :]1\.\d", "%YAML:1.0", text.lstrip(), count=1)
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError):  # (OpenCV's parser raises either on malformed text)
        raise InputError(path, "not an OpenCV FileStorage YAML file") from None
    reading = ["the file"]  # the key being read, for the error when a node has the wrong type or value
    try:
        def node(key, required=True):
            reading[0] = f"'{key}'"
            n = fs.getNode(key)
            if n.empty() or n.isNone():
                if required:
                    raise InputError(path, f"missing '{key}'")
                return None
            return n

        model = node("model").string()
        if model not in MODELS:
            raise InputError(path, f"unknown model {model!r}; valid: {', '.join(MODELS)}")
        w, h = node("image_width").real(), node("image_height").real()
        if not (0 < w and 0 < h and w * h <= MAX_PIXELS):
            raise InputError(path, f"image size {w} x {h} must be positive and at most {MAX_PIXELS:,} pixels")
        size = (int(w), int(h))
        K = node("K").mat()
        if K is None or K.shape != (3, 3):
            raise InputError(path, f"'K' must be a 3x3 matrix, got {None if K is None else K.shape}")
        D = node("D").mat()
        if D is None or D.size != 4 or not np.all(np.isfinite(D)):
            raise InputError(path, f"'D' must hold 4 finite coefficients, got {None if D is None else D.size}")
        xi = 0.0
        if model == "omnidir":
            n = node("xi")
            xi = float(n.real()) if n.isReal() or n.isInt() else float(np.asarray(n.mat()).ravel()[0])
            if not (math.isfinite(xi) and xi >= 0):
                raise InputError(path, f"'xi' must be finite and non-negative, got {xi}")
        R = np.eye(3)
        n = node("R", required=False)
        if n is not None:
            R = n.mat()
            if R is None or R.shape != (3, 3) or not np.all(np.isfinite(R)) \
                    or not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
                raise InputError(path, "'R' must be a 3x3 rotation matrix")
        circle = None
        c, r = node("circle_center", required=False), node("circle_radius", required=False)
        if c is not None and r is not None:
            # an opencv-matrix (what save_lens writes) or a plain [u, v] list
            cc = np.ravel(c.mat()) if c.isMap() else np.array([c.at(0).real(), c.at(1).real()])
            if cc.size != 2 or not np.all(np.isfinite(cc)) or not 0 < r.real() < math.inf:
                raise InputError(path, "'circle_center' must be [u, v] and 'circle_radius' positive")
            circle = ((float(cc[0]), float(cc[1])), float(r.real()))
        gain = None
        g = node("gain", required=False)
        if g is not None:
            gain = float(g.real())
            if not (math.isfinite(gain) and 0 < gain <= 1e12):
                raise InputError(path, f"'gain' must be a positive number, got {gain}")
    except (cv2.error, SystemError, TypeError, ValueError, OverflowError, IndexError, AttributeError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(path, f"{reading[0]} has the wrong type or value ({exc.__class__.__name__})") from None
    finally:
        fs.release()
    K = np.asarray(K, np.float64)
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(path, "'K' must be finite with positive focal lengths")
    return Lens(model, K, np.asarray(D, np.float64).ravel(), size, xi, np.asarray(R, np.float64), circle, gain)


def save_lens(path, lens: Lens, *, extra: dict | None = None) -> None:
    """Write the lens YAML (docs/formats.md section 4), atomically, readable by cv2.FileStorage."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
        fs.write("model", lens.model)
        fs.write("image_width", int(lens.size[0]))
        fs.write("image_height", int(lens.size[1]))
        fs.write("K", np.asarray(lens.K, np.float64))
        fs.write("D", np.asarray(lens.D, np.float64).reshape(1, 4))
        if lens.model == "omnidir":
            fs.write("xi", float(lens.xi))
        fs.write("R", np.asarray(lens.R, np.float64))
        if lens.circle is not None:
            fs.write("circle_center", np.asarray(lens.circle[0], np.float64).reshape(1, 2))
            fs.write("circle_radius", float(lens.circle[1]))
        if lens.gain is not None:
            fs.write("gain", float(lens.gain))
        for k, v in (extra or {}).items():
            fs.write(k, v)
        fs.release()
