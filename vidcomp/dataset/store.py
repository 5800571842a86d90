"""Packed image stores: one memory-mapped array per dataset for per-pixel access.

``vidcomp pack DATASET`` writes ``DATASET/vidcomp.pack/``:

* ``images.npy`` : (N, H, W, C), light-major, linear values as float16 (stored
  as their uint16 bits, which the kernels decode) or float32 when a value
  exceeds float16's range (65504: HDR captures).
  With ``--bits 8`` (``pack_dataset(..., bits=8)``) it holds 8-bit sRGB codes
  instead, each image scaled to its own peak (``scale.npy``): half the size and
  half the bytes every method reads, at a quantisation error measured in
  bench/tradeoff.md.  An 8-bit sRGB source (PNG) whose images peak at code 255
  round-trips exactly.
* ``manifest.json`` : source image paths, sizes and modification times, so a
  store that no longer matches its images is not used.

Light-major suits every method: superposition reads whole images at memory
speed, and the depth method reads, for each pixel row, only the rows of the
few images whose lights surround that row's rays, so a relight of a 4 GB
dataset touches (and keeps resident) a few tens of MB.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..colour import to_linear
from ..errors import InputError
from ..io.images import atomic_path, image_size, read_image
from .clipping import clipped_samples
from .compress import PCAImages, pca_fit
from .stack import F16_MAX, Stack8, encode8

__all__ = ["pack_dataset", "open_pack", "pack_compressed", "open_compressed", "PACK_DIR"]

log = logging.getLogger("vidcomp")
PACK_DIR = "vidcomp.pack"
_MANIFEST_FORMAT = "vidcomp.pack/1"


def _manifest_entries(root: Path, image_paths):
    out = []
    for p in image_paths:
        st = os.stat(p)
        out.append([os.path.relpath(p, root), st.st_size, st.st_mtime_ns])
    return out


def _extras(intensity, saturation):
    """The lights' intensities and saturations as the manifest records them (a change makes the store stale)."""
    return {"intensity": None if intensity is None else np.asarray(intensity).tolist(),
            "saturation": [None if not np.isfinite(s) else float(s) for s in np.asarray(saturation, float)]}


def _saturations(ds):
    return ds.saturation if ds.saturation is not None else np.full(len(ds.image_paths), np.nan)


def _fresh(manifest, root, image_paths, intensity, saturation) -> bool:
    """The manifest describes these images, intensities and saturations."""
    nan = [np.nan] * len(image_paths)
    return (manifest.get("format") == _MANIFEST_FORMAT
            and manifest.get("images") == _manifest_entries(Path(root), image_paths)
            and manifest.get("lights", _extras(None, nan)) == _extras(intensity, saturation if len(saturation) else nan))


def open_pack(root: Path, image_paths, *, intensity=None, saturation=()):
    """Memory-map the store of ``root`` if present and up to date: (images, clipped or None), else None."""
    d = Path(root) / PACK_DIR
    mpath = d / "manifest.json"
    if not mpath.is_file():
        return None
    try:
        manifest = json.loads(mpath.read_text())
        fresh = _fresh(manifest, root, image_paths, intensity, saturation)
    except (OSError, ValueError):
        fresh = False
    if not fresh:
        log.warning("%s: packed store is out of date, reading the images instead (run 'vidcomp pack' again)", d)
        return None
    try:
        images = np.load(d / "images.npy", mmap_mode="r")
        clipped = np.load(d / "clipped.npy", mmap_mode="r") if (d / "clipped.npy").is_file() else None
        if manifest.get("dtype") != "srgb8":
            return images, clipped
        scale = np.load(d / "scale.npy")
    except (OSError, ValueError) as exc:
        raise InputError(d / "images.npy", f"cannot map packed store ({exc})") from None
    if images.dtype != np.uint8 or scale.shape != (len(images),) or not np.all(np.isfinite(scale) & (scale > 0)):
        raise InputError(d / "scale.npy", "8-bit store's codes or scales are damaged; run 'vidcomp pack' again")
    return Stack8(images, scale), clipped


def pack_dataset(ds, *, bits=16, progress=None) -> Path:
    """Write the packed store of a dataset (atomically); returns its directory.

    ds : Dataset, as :func:`vidcomp.dataset.load_dataset` reads it (``images=False`` is enough: the
    images are read from ``ds.image_paths`` one at a time, so packing needs memory for one image only).
    bits : 16 (float16; float32 where a value exceeds float16's range) or 8
    (:class:`Stack8` codes and ``scale.npy``).
    """
    if bits not in (8, 16):
        raise InputError("--bits", f"must be 8 or 16, got {bits}")
    color = ds.color
    final = ds.root / PACK_DIR
    tmp = Path(tempfile.mkdtemp(prefix=".vidcomp.pack.", dir=ds.root))
    try:
        for dtype in ((np.uint8,) if bits == 8 else (np.uint16, np.float32)):
            store = None
            overflow = False
            scale = np.ones(len(ds.image_paths), np.float32)
            sat = _saturations(ds)
            clipped = None
            for k, p in enumerate(ds.image_paths):
                fmt = image_size(p, format=True)[3]
                img = read_image(p, raw=True)
                if img.shape[:2] != (ds.height, ds.width):
                    raise InputError(p, f"image is {img.shape[1]}x{img.shape[0]}, dataset.json says "
                                        f"{ds.width}x{ds.height}")
                img = img[:, :, :3] if img.shape[2] == 4 else img
                if not np.all(np.isfinite(img)):
                    raise InputError(p, "image holds NaN or infinite values")
                if np.isfinite(sat[k]):
                    if clipped is None:
                        clipped = np.lib.format.open_memmap(tmp / "clipped.npy", mode="w+", dtype=bool,
                                                            shape=(len(ds.image_paths), ds.height, ds.width))
                    clipped[k] = clipped_samples(img, sat[k], fmt)
                img = to_linear(img, color)
                if ds.intensity is not None:
                    img = img / ds.intensity[k].astype(np.float32)
                if store is None:
                    store = np.lib.format.open_memmap(tmp / "images.npy", mode="w+", dtype=dtype,
                                                      shape=(len(ds.image_paths), ds.height, ds.width, img.shape[2]))
                elif img.shape[2] != store.shape[3]:
                    raise InputError(p, f"image has {img.shape[2]} channels, the first image has {store.shape[3]}")
                if dtype is np.uint8:
                    store[k], scale[k] = encode8(img)
                elif dtype is np.uint16:
                    if np.abs(img).max() > F16_MAX:
                        overflow = True
                        break
                    store[k] = img.astype(np.float16).view(np.uint16)
                else:
                    store[k] = img
                if progress:
                    progress(k + 1, len(ds.image_paths))
            if store is not None:
                store.flush()
                del store
            if clipped is not None:
                clipped.flush()
                del clipped
            if not overflow:
                break
            log.info("values above float16's range: packing as float32")
        names = {np.uint8: "srgb8", np.uint16: "float16", np.float32: "float32"}
        if dtype is np.uint8:
            np.save(tmp / "scale.npy", scale)
        manifest = {"format": _MANIFEST_FORMAT, "dtype": names[dtype],
                    "images": _manifest_entries(ds.root, ds.image_paths),
                    "lights": _extras(ds.intensity, sat)}
        (tmp / "manifest.json").write_text(json.dumps(manifest))
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def pack_compressed(ds, k: int) -> Path:
    """Write ``DATASET/vidcomp.pack/pca.npz``: a k-component PCA of a loaded dataset's images (compress.py)."""
    if not 1 <= k < len(ds.positions):
        raise InputError("--compress", f"pca:K needs 1 <= K < {len(ds.positions)} (the number of lights), got {k}")
    pca = pca_fit(ds.images, k)
    d = ds.root / PACK_DIR
    d.mkdir(exist_ok=True)
    with atomic_path(d / "pca.npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, mean=pca.mean, basis=pca.basis, coeff=pca.coeff,
                     manifest=json.dumps({"format": _MANIFEST_FORMAT,
                                          "images": _manifest_entries(ds.root, ds.image_paths),
                                          "lights": _extras(ds.intensity, _saturations(ds))}))
    return d / "pca.npz"


def open_compressed(root: Path, image_paths, *, intensity=None, saturation=()):
    """The PCA written by ``vidcomp pack --compress`` if present and up to date, else None."""
    p = Path(root) / PACK_DIR / "pca.npz"
    if not p.is_file():
        return None
    try:
        z = np.load(p)
        manifest = json.loads(str(z["manifest"]))
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(p, f"cannot read compressed store ({exc})") from None
    if not _fresh(manifest, root, image_paths, intensity, saturation):
        log.warning("%s: compressed store is out of date, using the full images (run 'vidcomp pack' again)", p)
        return None
    return PCAImages(z["mean"], z["basis"], z["coeff"])
