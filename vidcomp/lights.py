"""Light sources (docs/formats.md section 3.1) and the lighting-file reader.

Positions and directions are in the scene frame (OpenCV camera frame, metres).
Intensities are relative to one dataset light: a point light of intensity 1 at
a dataset light's position reproduces that dataset image.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .check import MAX_METRES, finite_number
from .errors import InputError
from .io.jsonfile import read_json, read_text


def _as_arrays(obj, **names):
    for key, value in names.items():
        object.__setattr__(obj, key, None if value is None else np.atleast_1d(np.asarray(value, dtype=np.float64)))


__all__ = ["PointLight", "DirectionalLight", "AreaLight", "EnvironmentLight", "parse_lights",
           "load_lights", "LIGHT_TYPES"]


@dataclass(frozen=True)
class PointLight:
    """Isotropic point light.

    position : (3,) metres.  intensity : (3,) or (1,) relative to a dataset light.
    emission_normal : (3,) unit vector or None.  When set the light is a
    one-sided Lambertian emitter of the same total power (radiant intensity
    ``4 * intensity * max(0, cos)`` about the normal); used by area lights.
    """
    position: np.ndarray
    intensity: np.ndarray
    emission_normal: np.ndarray | None = None

    def __post_init__(self):
        _as_arrays(self, position=self.position, intensity=self.intensity, emission_normal=self.emission_normal)


@dataclass(frozen=True)
class DirectionalLight:
    """Light at infinity.  direction : (3,) unit, from the object towards the light."""
    direction: np.ndarray
    intensity: np.ndarray

    def __post_init__(self):
        d = np.asarray(self.direction, dtype=np.float64)
        _as_arrays(self, direction=d / np.linalg.norm(d), intensity=self.intensity)


@dataclass(frozen=True)
class AreaLight:
    """Parallelogram ``center +- u/2 +- v/2`` (metres); see :func:`AreaLight.samples`."""
    center: np.ndarray
    u: np.ndarray
    v: np.ndarray
    intensity: np.ndarray
    emission: str = "isotropic"

    def __post_init__(self):
        _as_arrays(self, center=self.center, u=self.u, v=self.v, intensity=self.intensity)

    def samples(self, origin, spacing_rad: float, *, max_per_side: int = 32) -> list[PointLight]:
        """Point lights that integrate the parallelogram (midpoint rule).

        The count per side is chosen from the angle the side subtends at
        ``origin`` (the object's centre): samples are at most half the dataset's
        angular light spacing apart, so the sum of interpolated images is
        converged to the dataset's own resolution; 1 to ``max_per_side``.
        """
        origin = np.asarray(origin, float)
        dist = max(float(np.linalg.norm(self.center - origin)), 1e-9)
        step = max(spacing_rad / 2.0, 1e-6)

        def count(vec):
            angle = 2.0 * math.atan(0.5 * float(np.linalg.norm(vec)) / dist)
            return int(min(max_per_side, max(1, math.ceil(angle / step))))

        nu, nv = count(self.u), count(self.v)
        normal = None
        if self.emission == "lambertian":
            n = np.cross(self.u, self.v)
            normal = n / np.linalg.norm(n)
        share = self.intensity / (nu * nv)
        out = []
        for i in range(nu):
            for j in range(nv):
                p = self.center + ((i + 0.5) / nu - 0.5) * self.u + ((j + 0.5) / nv - 0.5) * self.v
                out.append(PointLight(p, share, normal))
        return out


@dataclass(frozen=True)
class EnvironmentLight:
    """A fisheye radiance map used as the whole incident field (docs/formats.md 4)."""
    image: Path
    calib: Path
    intensity: np.ndarray = field(default_factory=lambda: np.ones(1))


LIGHT_TYPES = ("point", "directional", "area", "environment")
# The largest intensity a light may have, in dataset-light units (docs/formats.md section 3.1): a million
# dataset lights is brighter than any scene a dataset's exposure can record, and keeps every relit
# value and the shadow ratio's products finite in float32.
MAX_INTENSITY = 1e6


def _vec3(entry, key, where, *, nonzero=False):
    v = entry.get(key)
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise InputError(where, f"'{key}' must be a list of 3 numbers, got {v!r}")
    try:
        a = np.array([float(x) for x in v], dtype=np.float64)
    except (TypeError, ValueError, OverflowError):  # (an int beyond float64's range is not finite)
        raise InputError(where, f"'{key}' must be a list of 3 numbers, got {v!r}") from None
    if not np.all(np.isfinite(a)) or np.any(np.abs(a) > MAX_METRES):
        raise InputError(where, f"'{key}' is not finite or beyond {MAX_METRES:g} m: {v!r}")
    if nonzero and np.linalg.norm(a) == 0:
        raise InputError(where, f"'{key}' must not be the zero vector")
    return a


def _intensity(entry, where):
    v = entry.get("intensity", 1.0)
    scalar = isinstance(v, (int, float)) and not isinstance(v, bool)
    if not scalar and not (isinstance(v, (list, tuple)) and len(v) == 3
                           and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        raise InputError(where, f"'intensity' must be a number or 3 numbers, got {v!r}")
    values = [v] if scalar else v
    a = np.array([float(x) if finite_number(x) else np.inf for x in values])
    if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > MAX_INTENSITY):
        raise InputError(where, f"'intensity' must be finite, non-negative and at most {MAX_INTENSITY:g} (dataset "
                                f"lights), got {v!r}")
    return a


def parse_lights(entries, where: str = "lights", base_dir: Path | None = None) -> list:
    """Light objects from the JSON list of docs/formats.md 3.1 (``{"lights": [...]}``'s list)."""
    if not isinstance(entries, list):
        raise InputError(where, "'lights' must be a list")
    out = []
    for k, e in enumerate(entries):
        w = f"{where}: lights[{k}]"
        if not isinstance(e, dict):
            raise InputError(w, "must be an object")
        kind = e.get("type")
        if kind not in LIGHT_TYPES:
            raise InputError(w, f"unknown light type {kind!r}; valid: {', '.join(LIGHT_TYPES)}")
        inten = _intensity(e, w)
        if kind == "point":
            out.append(PointLight(_vec3(e, "position", w), inten))
        elif kind == "directional":
            d = _vec3(e, "direction", w, nonzero=True)
            out.append(DirectionalLight(d / np.linalg.norm(d), inten))
        elif kind == "area":
            u, v = _vec3(e, "u", w, nonzero=True), _vec3(e, "v", w, nonzero=True)
            if np.linalg.norm(np.cross(u, v)) <= 1e-12 * np.linalg.norm(u) * np.linalg.norm(v):
                raise InputError(w, "'u' and 'v' are parallel: the area light has no area")
            emission = e.get("emission", "isotropic")
            if emission not in ("isotropic", "lambertian"):
                raise InputError(w, f"unknown emission {emission!r}; valid: isotropic, lambertian")
            out.append(AreaLight(_vec3(e, "center", w), u, v, inten, emission))
        else:
            for key in ("image", "calib"):
                if not isinstance(e.get(key), str):
                    raise InputError(w, f"environment light needs '{key}' (a path)")
            base = base_dir or Path(".")
            out.append(EnvironmentLight(base / e["image"], base / e["calib"], inten))
    return out


def load_lights(path) -> list:
    """Read a lighting file (docs/formats.md 3.1)."""
    path = Path(path)
    doc = read_json(path)
    if not isinstance(doc, dict) or "lights" not in doc:
        raise InputError(path, "expected an object with a 'lights' list")
    return parse_lights(doc["lights"], str(path), path.parent)



def load_lights_jsonl(path) -> list:
    """Lights per frame (docs/formats.md 3.2): a list, one list of lights per frame, in frame order."""
    path = Path(path)
    lines = read_text(path).splitlines()
    frames = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        where = f"{path}: line {n}"
        try:
            doc = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(where, f"not valid JSON ({exc.msg})") from None
        if not isinstance(doc, dict) or not isinstance(doc.get("lights"), list):
            raise InputError(where, "expected {\"frame\": N, \"lights\": [...]}")
        frame = doc.get("frame", len(frames))
        if frame != len(frames):
            raise InputError(where, f"frame {frame!r} out of order (expected {len(frames)})")
        frames.append(parse_lights(doc["lights"], where, path.parent))
    if not frames:
        raise InputError(path, "holds no frames")
    return frames
