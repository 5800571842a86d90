"""``dataset.json`` (docs/formats.md section 2): read it, check every rule once, here.

Inner code trusts a :class:`Dataset`: sizes agree, positions are finite and
distinct, paths stay inside the directory, images are linear float.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ..check import MAX_METRES, MAX_PIXELS_ALONG, finite_number
from ..lights import MAX_INTENSITY
from ..colour import to_linear, validate_transfer
from ..errors import InputError
from ..io.images import image_size, read_image
from ..io.jsonfile import read_json
from ..relight.triangulation import triangulate_lights
from .clipping import clipped_samples
from .stack import decode_stack
from .store import open_compressed, open_pack

__all__ = ["Dataset", "load_dataset", "fit_sphere", "match_background", "DATASET_FORMAT", "DUPLICATE_TOLERANCE_M", "DUPLICATE_TOLERANCE_RAD",
           "BACKGROUND_TOLERANCE_M"]

log = logging.getLogger("vidcomp")

DATASET_FORMAT = "vidcomp.dataset/1"
# Two lights closer than this are the same position (a rig repeats a sample or a
# file lists one twice); 0.1 mm is far below any rig's positioning accuracy.
DUPLICATE_TOLERANCE_M = 1e-4
# Two distant lights closer than this (radians, 0.006 degrees) are the same direction: a dome's
# calibration is good to a tenth of a degree at best.
DUPLICATE_TOLERANCE_RAD = 1e-4
# Spec 2: background lights are matched to the object's by position within 1 mm.
BACKGROUND_TOLERANCE_M = 1e-3
# A light this far off the light surface (relative to its radius) is reported:
# the fixed-distance methods assume every light at the surface.
OFF_SURFACE_WARN = 0.05


@dataclass
class Dataset:
    """An illumination dataset in memory (images possibly memory-mapped).

    Attributes
    ----------
    root : Path                      the dataset directory
    width, height : int              pixels
    K : (3, 3) float64               pinhole intrinsics
    center : (3,) float64, metres    light-surface centre (the object's centre)
    radius : float, metres           light-surface radius
    surface_fitted : bool            True when the sphere was fitted to the lights
    positions : (N, 3) float64       light positions, scene frame, metres
    images : (N, H, W, C) array      linear values: float32, or float16 bits as uint16 (packed stores)
    depth : (H, W) float32 or None   z-depth in metres, NaN where there is no geometry
    mask : (H, W) bool or None       the object's pixels
    background : Path or None        the background dataset's directory
    distant : bool                   a distant-light dataset (docs/formats.md 2): its lights are directions,
                                     held as points of a unit sphere about ``center``; no depth method
    intensity : (N, C) or None       each light's recorded relative intensity; ``images`` are divided by it
    clipped : (N, H, W) bool or None samples at or above their light's ``saturation`` in any channel
                                     (None when no light gives one): methods that can leave samples out do
    """
    root: Path
    width: int
    height: int
    K: np.ndarray
    center: np.ndarray
    radius: float
    surface_fitted: bool
    positions: np.ndarray
    images: np.ndarray
    depth: np.ndarray | None = None
    mask: np.ndarray | None = None
    background: Path | None = None
    image_paths: list = field(default_factory=list)
    compressed: object = None  # PCAImages: the fixed-distance methods relight from it (compress.py)
    color: str = "linear"      # the transfer function of the files' values (docs/formats.md 2); images are linear
    light_surface: object = field(default=None, repr=False)  # a LightTriangulation to use instead of the own
    distant: bool = False      # a distant-light dataset: directions only, ``positions`` = ``center + direction``
    intensity: np.ndarray | None = None  # (N, C) each light's recorded intensity (the images are divided by it)
    clipped: np.ndarray | None = None    # (N, H, W) bool: a sample at or above its light's saturation (any channel)
    saturation: np.ndarray | None = None  # (N,) each light's ``saturation`` as written, NaN where none

    @property
    def channels(self) -> int:
        return int(self.images.shape[3])

    @cached_property
    def triangulation(self):
        """The light surface: :attr:`light_surface` when set, else the triangulation of :attr:`positions`."""
        if self.light_surface is not None:
            return self.light_surface
        return triangulate_lights(self.positions, self.center, self.radius)

    def relit_through(self, dataset, order) -> "Dataset":
        """This dataset (a background) relit through ``dataset``'s triangulation, its light ``order[i]``
        matched to ``dataset``'s light ``i`` (:func:`match_background`).

        Both datasets then interpolate alike and their ratio has no seams where
        two triangulations would differ (:meth:`LightTriangulation.renumbered`).
        """
        return dataclasses.replace(self, light_surface=dataset.triangulation.renumbered(order, self.positions))

    @cached_property
    def points(self):
        """(H, W, 3) float32 surface points from the depth map (NaN without depth), or None."""
        if self.depth is None or self.K is None:
            return None
        return backproject(self.depth, self.K)

    @property
    def points_planar(self):
        """:attr:`points` as three planes, (3, H, W) float32 (the depth kernel's vectorised loop reads these).

        Made once for each points array (a caller may set another).
        """
        pts = self.points
        made = self.__dict__.get("_points_planar")
        if made is None or made[0] is not pts:
            made = (pts, None if pts is None else np.ascontiguousarray(pts.transpose(2, 0, 1)))
            self.__dict__["_points_planar"] = made
        return made[1]

    def image(self, i) -> np.ndarray:
        """Dataset image ``i`` as (H, W, C) float32, linear."""
        return decode_stack(self.images[i])


def backproject(depth, K) -> np.ndarray:
    """3-D points ``depth * K^-1 [u, v, 1]`` : (H, W, 3) float32, metres (docs/formats.md 1)."""
    h, w = depth.shape
    kinv = np.linalg.inv(K)
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ kinv.T
    return (rays * depth[:, :, None]).astype(np.float32)


def fit_sphere(positions) -> tuple[np.ndarray, float]:
    """Least-squares sphere through points: ``|p|^2 = 2 c.p + (r^2 - |c|^2)``.

    Returns (center (3,), radius); raises ValueError if the points do not
    determine a sphere (fewer than 4, coplanar).
    """
    p = np.asarray(positions, dtype=np.float64)
    if len(p) < 4:
        raise ValueError("fewer than 4 lights do not determine a sphere")
    a = np.hstack([2 * p, np.ones((len(p), 1))])
    b = np.sum(p * p, axis=1)
    sol, _, rank, sv = np.linalg.lstsq(a, b, rcond=None)
    if rank < 4 or sv[-1] < 1e-9 * sv[0]:
        raise ValueError("the light positions are coplanar and do not determine a sphere")
    c = sol[:3]
    r2 = sol[3] + c @ c
    if not r2 > 0:
        raise ValueError("the light positions do not determine a sphere")
    return c, float(math.sqrt(r2))


def _number(doc, key, where, *, positive=False, limit=float("inf")):
    v = doc.get(key)
    if not finite_number(v, limit):
        raise InputError(where, f"'{key}' must be a finite number of magnitude at most {limit:g}, got {v!r}")
    if positive and v <= 0:
        raise InputError(where, f"'{key}' must be positive, got {v!r}")
    return float(v)


def _inside(root: Path, rel, where, key) -> Path:
    if not isinstance(rel, str) or not rel:
        raise InputError(where, f"'{key}' must be a relative path, got {rel!r}")
    if os.path.isabs(rel):
        raise InputError(where, f"'{key}' is an absolute path ({rel}); paths must stay inside the dataset")
    p = root / rel
    real_root = root.resolve()
    real = p.resolve()
    if real != real_root and real_root not in real.parents:
        raise InputError(where, f"'{key}' ({rel}) leads outside the dataset directory")
    return p


def load_dataset(path, *, images: bool = True, use_pack: bool = True, compressed: bool = False) -> Dataset:
    """Load and validate an illumination dataset directory (docs/formats.md section 2).

    Parameters
    ----------
    path : path-like
        The directory holding ``dataset.json`` (or the file itself).
    images : bool
        Read the images (False: only the description, for quick checks).
    use_pack : bool
        Memory-map the packed store written by ``vidcomp pack`` when it is
        present and up to date, instead of reading every image.
    compressed : bool
        Also load the PCA written by ``vidcomp pack --compress pca:K``; the
        fixed-distance methods then relight from it (an error when absent).

    Raises
    ------
    InputError
        Naming the file and what is wrong with it.
    """
    root = Path(path)
    if root.name == "dataset.json" and root.is_file():
        root = root.parent
    jpath = root / "dataset.json"
    if not root.is_dir():
        raise InputError(root, "no such dataset directory")
    doc = read_json(jpath, missing="no such file (a dataset directory holds dataset.json)")
    w = str(jpath)
    if not isinstance(doc, dict):
        raise InputError(w, "must be a JSON object")
    surface = doc.get("light_surface")
    distant = isinstance(surface, dict) and surface.get("kind") == "distant"
    for key in ("format", "width", "height", "lights") + (() if distant else ("intrinsics",)):
        if key not in doc:
            raise InputError(w, f"missing required key '{key}'")
    if doc["format"] != DATASET_FORMAT:
        raise InputError(w, f"'format' must be {DATASET_FORMAT!r}, got {doc['format']!r}")
    width, height = doc["width"], doc["height"]
    for key, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise InputError(w, f"'{key}' must be a positive integer, got {v!r}")
    K = _intrinsics(doc["intrinsics"], w) if doc.get("intrinsics") is not None else None
    color = validate_transfer(doc.get("color", "linear"), f"{w}: color")

    lights = doc["lights"]
    if not isinstance(lights, list):
        raise InputError(w, "'lights' must be a list")
    if len(lights) < 3:
        raise InputError(w, f"at least 3 lights are needed to triangulate, got {len(lights)}")
    positions = np.empty((len(lights), 3))
    image_paths = []
    key = "direction" if distant else "position"
    for k, e in enumerate(lights):
        where = f"{w}: lights[{k}]"
        if not isinstance(e, dict) or "image" not in e or key not in e:
            raise InputError(where, f"needs 'image' and '{key}'")
        positions[k] = _vec3(e[key], where, key, MAX_METRES)
        image_paths.append(_inside(root, e["image"], where, "image"))
    intensity, saturation = _light_extras(lights, w)

    if distant:
        norms = np.linalg.norm(positions, axis=1)
        bad = np.nonzero(~(norms > 1e-6))[0]
        if len(bad):
            raise InputError(f"{w}: lights[{bad[0]}]", "'direction' is zero")
        center, radius, fitted = np.zeros(3), 1.0, False
        positions = positions / norms[:, None]  # unit directions about the nominal centre
        _check_duplicates(positions, w, DUPLICATE_TOLERANCE_RAD, "direction")
    else:
        _check_duplicates(positions, w, DUPLICATE_TOLERANCE_M, "position")
        center, radius, fitted = _sphere(surface, positions, w, jpath)
    depth = mask = None
    if doc.get("depth") is not None and distant:
        log.warning("%s: a distant-light dataset has no light distances: its 'depth' is not used", jpath)
    elif doc.get("depth") is not None:
        dpath = _inside(root, doc["depth"], w, "depth")
        depth = _read_single(dpath, height, width, "depth")
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan).astype(np.float32)
    if doc.get("mask") is not None:
        mpath = _inside(root, doc["mask"], w, "mask")
        mask = _read_single(mpath, height, width, "mask") > 0
    background = None
    if doc.get("background") is not None:
        b = doc["background"]
        if not isinstance(b, str) or not b:
            raise InputError(w, f"'background' must be a path, got {b!r}")
        background = (root / b) if not os.path.isabs(b) else Path(b)
        if not (background / "dataset.json").is_file():
            raise InputError(w, f"'background' ({b}) is not a dataset directory (no dataset.json)")

    stack = np.zeros((0, height, width, 1), np.float32)
    clipped = None
    if images:
        stack, clipped = _load_images(root, image_paths, height, width, color, use_pack, intensity, saturation)
    ds = Dataset(root, width, height, K, center, float(radius), fitted, positions, stack, depth, mask,
                 background, image_paths, color=color, distant=distant, clipped=clipped, saturation=saturation,
                 intensity=intensity)
    if compressed:
        ds.compressed = open_compressed(root, image_paths, intensity=intensity, saturation=saturation)
        if ds.compressed is None:
            raise InputError(root, "no up-to-date compressed store: run 'vidcomp pack --compress pca:K' first")
    if images:
        try:
            ds.triangulation  # noqa: B018  (validates the sampling now, at the boundary)
        except ValueError as exc:
            raise InputError(w, str(exc)) from None
    return ds


def _intrinsics(intr, w):
    if not isinstance(intr, dict):
        raise InputError(w, "'intrinsics' must be an object with fx, fy, cx, cy")
    fx, fy = (_number(intr, k, f"{w}: intrinsics", positive=True, limit=MAX_PIXELS_ALONG) for k in ("fx", "fy"))
    cx, cy = (_number(intr, k, f"{w}: intrinsics", limit=MAX_PIXELS_ALONG) for k in ("cx", "cy"))
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _vec3(v, where, key, limit):
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        raise InputError(where, f"'{key}' must be 3 numbers, got {v!r}")
    if not all(finite_number(x, limit) for x in v):
        raise InputError(where, f"'{key}' is not finite or larger than {limit:g}: {v!r}")
    return v


def _light_extras(lights, w):
    """The lights' optional ``intensity`` ((N, 1) or (N, 3), or None) and ``saturation`` ((N,), NaN where none)."""
    given = [e.get("intensity") for e in lights]
    intensity = None
    if any(g is not None for g in given):
        width = 3 if any(isinstance(g, list) for g in given) else 1
        intensity = np.ones((len(lights), width))
        for k, g in enumerate(given):
            if g is None:
                continue
            vals = g if isinstance(g, list) else [g]
            if (len(vals) not in (1, 3) or not all(finite_number(x, MAX_INTENSITY) and x > 0 for x in vals)):
                raise InputError(f"{w}: lights[{k}]", f"'intensity' must be a positive number or RGB triple "
                                                     f"of at most {MAX_INTENSITY:g}, got {g!r}")
            intensity[k] = vals
    saturation = np.full(len(lights), np.nan)
    for k, e in enumerate(lights):
        v = e.get("saturation")
        if v is None:
            continue
        if not finite_number(v, MAX_INTENSITY) or v <= 0:
            raise InputError(f"{w}: lights[{k}]", f"'saturation' must be a positive number, got {v!r}")
        saturation[k] = v
    return intensity, saturation


def _sphere(surface, positions, w, jpath):
    """The light sphere: ``light_surface``'s, or fitted to the positions; (center, radius, fitted)."""
    if surface is None:
        try:
            center, radius = fit_sphere(positions)
        except ValueError as exc:
            raise InputError(w, f"no 'light_surface' and {exc}; give light_surface") from None
        fitted = True
    else:
        ws = f"{w}: light_surface"
        if not isinstance(surface, dict) or surface.get("kind") != "sphere":
            kind = surface.get("kind") if isinstance(surface, dict) else surface
            raise InputError(ws, f"'kind' must be 'sphere' or 'distant', got {kind!r}")
        c = surface.get("center")
        if not isinstance(c, list) or len(c) != 3 or not all(finite_number(x, MAX_METRES) for x in c):
            raise InputError(ws, f"'center' must be 3 finite numbers within {MAX_METRES:g} m, got {c!r}")
        center = np.array(c, dtype=np.float64)
        radius = _number(surface, "radius", ws, positive=True, limit=MAX_METRES)
        fitted = False
    dist = np.linalg.norm(positions - center, axis=1)
    if np.any(dist < 1e-9):
        raise InputError(w, "a light position coincides with the light-surface centre")
    off = np.abs(dist - radius) / radius
    if off.max() > OFF_SURFACE_WARN:
        log.warning("%s: %d lights lie more than %.0f%% off the light surface (worst %.1f%%)",
                    jpath, int(np.sum(off > OFF_SURFACE_WARN)), 100 * OFF_SURFACE_WARN, 100 * off.max())
    return center, float(radius), fitted


def _check_duplicates(positions, where, tolerance, what):
    pairs = cKDTree(positions).query_pairs(tolerance)
    if pairs:
        i, j = sorted(min(pairs))
        within = f"{tolerance * 1000:g} mm" if what == "position" else f"{math.degrees(tolerance):g} degrees"
        raise InputError(where, f"lights[{i}] and lights[{j}] have the same {what} (within {within})")


def _read_single(path, height, width, what):
    w, h, _ = image_size(path)  # from the header: a wrong size is refused before decoding
    if (h, w) != (height, width):
        raise InputError(path, f"{what} is {w}x{h}, dataset is {width}x{height}")
    return read_image(path, raw=True)[:, :, 0]


def _load_images(root, image_paths, height, width, color, use_pack, intensity, saturation):
    """The unit-light stack ((N, H, W, C), images divided by their ``intensity``) and the clipped samples."""
    has_sat = bool(np.any(np.isfinite(saturation)))
    if use_pack:
        packed = open_pack(root, image_paths, intensity=intensity, saturation=saturation)
        if packed is not None:
            images, clipped = packed
            if images.shape[1:3] != (height, width):
                raise InputError(root, "packed store size differs from dataset.json; run 'vidcomp pack' again")
            return images, clipped
    first = None
    stack = clipped = None
    for k, p in enumerate(image_paths):
        w, h, c, fmt = image_size(p, format=True)  # from the header: a wrong size is refused before decoding
        if (h, w) != (height, width):
            raise InputError(p, f"image is {w}x{h}, dataset.json says {width}x{height}")
        if c not in (1, 3, 4):
            raise InputError(p, f"image has {c} channels; 1 or 3 expected")
        img = read_image(p, raw=True)
        img = img[:, :, :3] if img.shape[2] == 4 else img
        if first is None:
            first = img.shape[2]
            stack = np.empty((len(image_paths), height, width, first), np.float32)
            if has_sat:
                clipped = np.zeros((len(image_paths), height, width), bool)
            if intensity is not None and intensity.shape[1] == 3 and first == 1:
                raise InputError(root / "dataset.json", "RGB light intensities for single-channel images")
        elif img.shape[2] != first:
            raise InputError(p, f"image has {img.shape[2]} channels, the first image has {first}")
        if not np.all(np.isfinite(img)):
            raise InputError(p, "image holds NaN or infinite values")
        if has_sat and np.isfinite(saturation[k]):
            clipped[k] = clipped_samples(img, saturation[k], fmt)
        stack[k] = to_linear(img, color)
        if intensity is not None:
            stack[k] /= intensity[k].astype(np.float32)
    return stack, clipped


def match_background(dataset: Dataset, background: Dataset) -> np.ndarray:
    """For each of the object dataset's lights, the index of the background light at its position.

    Spec 2: matched by position (tolerance 1 mm), in any order; the two
    datasets must also share the camera (size).  Raises InputError naming the
    background's dataset.json and the first light that has no match.
    """
    where = background.root / "dataset.json"
    if (background.width, background.height) != (dataset.width, dataset.height):
        raise InputError(where, f"is {background.width}x{background.height}, the object dataset is "
                                f"{dataset.width}x{dataset.height}")
    dist, idx = cKDTree(background.positions).query(dataset.positions)
    bad = np.nonzero(dist > BACKGROUND_TOLERANCE_M)[0]
    if len(bad):
        raise InputError(where, f"has no light within {BACKGROUND_TOLERANCE_M * 1000:g} mm of the object "
                                f"dataset's lights[{bad[0]}] ({len(bad)} unmatched)")
    if len(background.positions) != len(dataset.positions):
        raise InputError(where, f"has {len(background.positions)} lights, the object dataset "
                                f"{len(dataset.positions)}: the same light positions are needed")
    return idx
