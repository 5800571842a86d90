"""The frame-by-frame compositing pipeline: source -> relight + shadow ratio -> composite -> sink.

Streaming: a decode thread keeps a bounded queue of the next frames; the
relit object and P are recomputed only when a frame's lights differ from the
previous frame's; memory is flat in the video's length.  Ctrl-C (or any
stop) flushes the encoder so the output holds every finished frame and plays.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from .composite import composite_fused, feather
from .errors import InputError
from .relight import relight
from .shadow import active_region, estimate_noise, shadow_ratio

__all__ = ["Compositor", "composite_video", "RunStats"]

log = logging.getLogger("vidcomp")


def _lights_key(lights):
    return tuple((type(l).__name__,) + tuple(np.concatenate([np.ravel(getattr(l, k)) for k in
                 ("position", "direction", "center", "u", "v", "intensity") if getattr(l, k, None) is not None]
                 ).tolist()) for l in lights)


class Compositor:
    """Everything per dataset that frames share: matte, active region, noise floor, a one-frame cache.

    Parameters
    ----------
    dataset, background : Dataset       object and background datasets (same camera, same lights)
    active : (H, W) bool or None        active region; computed from the datasets when None
    method : str                        relighting method (both datasets use the same)
    """

    def __init__(self, dataset, background, *, active=None, method="auto", tolerance=1.0, device="cpu"):
        from .dataset.format import match_background
        background = dataclasses.replace(background)  # a view of it: its triangulation is set below
        self.ds, self.bg = dataset, background
        self.method, self.tolerance = method, tolerance
        # background image of each object light (spec 2: matched by position, any order); the
        # background is relit through the object's own triangulation, renumbered, so the two
        # interpolate alike and their ratio has no seams where two triangulations would differ
        self.bg_of = match_background(dataset, background)
        tri = dataset.triangulation
        rel = background.positions - tri.center
        background.__dict__["triangulation"] = dataclasses.replace(
            tri, tris=np.ascontiguousarray(self.bg_of[tri.tris].astype(np.int32)), rel=rel,
            dirs=rel / np.linalg.norm(rel, axis=1, keepdims=True))
        sample = np.linspace(0, len(background.images) - 1, min(8, len(background.images))).astype(int)
        from .dataset.format import decode_stack
        self.noise = estimate_noise(np.stack([decode_stack(background.images[self.bg_of[i]]) for i in sample]))
        mask = dataset.mask
        if mask is None:
            mask = self._mask_from_data()
        self.mask = mask
        self.alpha = feather(mask)
        if active is None:
            active = active_region(dataset.images, background.images, self.noise, mask=mask, pairs=self.bg_of)
        self.active = active & ~mask
        self.region = (self.alpha > 0) | self.active
        self._key = None
        self._cached = None
        self.recomputed = 0
        self.last_method = None
        self.notes = []
        # backend chosen once: numpy/numba ('cpu') or torch on a GPU ('cuda'); never a silent fallback
        self.device = device
        self._torch = None
        if device != "cpu":
            from .backend.torch_backend import TorchRelighter
            self._torch = (TorchRelighter(dataset, device), TorchRelighter(self.bg, device))

    def _mask_from_data(self):
        """No mask given: pixels with depth nearer than the background's, else where the object
        dataset differs from the background under most lights (the object, not its shadows)."""
        from .dataset.format import decode_stack
        n = len(self.ds.images)
        votes = np.zeros((self.ds.height, self.ds.width), np.int32)
        for i in range(n):
            d = np.abs(decode_stack(self.ds.images[i]) - decode_stack(self.bg.images[self.bg_of[i]])).max(axis=2)
            votes += d > 3 * self.noise
        return votes > 0.9 * n

    def relit(self, lights):
        """(relit object, relit background) for a frame's lights, reused while the lights do not change."""
        key = _lights_key(lights)
        if key != self._key:
            obj, info = relight(self.ds, lights, method=self.method, tolerance=self.tolerance, return_info=True)
            bg_method = info.method
            if bg_method == "depth" and self.bg.points is None:
                bg_method = "barycentric"  # the background dataset has no depth map (noted once, below)
                if not self.notes:
                    self.notes.append("the background dataset has no depth map: it is relit with 'barycentric'")
            bg = relight(self.bg, lights, method=bg_method)
            if obj.shape[2] == 1:
                obj = np.repeat(obj, 3, axis=2)
            if bg.shape[2] == 1:
                bg = np.repeat(bg, 3, axis=2)
            self._cached = (obj, bg)
            self._key = key
            self.recomputed += 1
            self.last_method = info.method
        return self._cached

    def layers(self, lights):
        """(relit object, P) for a frame's lights."""
        obj, bg = self.relit(lights)
        return obj, shadow_ratio(obj, bg, self.noise)

    def frame(self, frame_u8, lights, *, transfer="srgb"):
        """The composited frame, (H, W, 3) uint8 encoded like the input."""
        if self._torch is not None:
            return self._frame_torch(frame_u8, lights, transfer)
        obj, bg = self.relit(lights)
        return composite_fused(frame_u8, obj, bg, self.noise, self.alpha, self.region, transfer=transfer)

    def _frame_torch(self, frame_u8, lights, transfer):
        import torch
        from .backend.torch_backend import torch_composite
        key = _lights_key(lights)
        t_obj, t_bg = self._torch
        if key != self._key:
            method = self.method
            if method == "auto":  # the choice is made by the reference path, on a sub-sampled grid
                _, info = relight(self.ds, lights, method="auto", tolerance=self.tolerance, return_info=True)
                method = info.method
            bg_method = "barycentric" if method == "depth" and self.bg.points is None else method
            obj = t_obj.relight(lights, method=method)
            bg = t_bg.relight(lights, method=bg_method)
            if obj.shape[2] == 1:
                obj, bg = obj.expand(-1, -1, 3), bg.expand(-1, -1, 3)
            self._cached = (obj.contiguous(), bg.contiguous())
            self._key, self.last_method = key, method
            self.recomputed += 1
            if not hasattr(self, "_dev_masks"):
                dev = obj.device
                self._dev_masks = (torch.as_tensor(self.alpha, device=dev), torch.as_tensor(self.region, device=dev))
        obj, bg = self._cached
        alpha, region = self._dev_masks
        f = torch.as_tensor(np.ascontiguousarray(frame_u8), device=obj.device)
        return torch_composite(f, obj, bg, self.noise, alpha, region, transfer=transfer).cpu().numpy()


@dataclass
class RunStats:
    frames: int = 0
    recomputed: int = 0
    dropped: int = 0
    seconds: float = 0.0
    interrupted: bool = False
    notes: list = field(default_factory=list)


def composite_video(compositor, source, lights_per_frame, sink, *, offset=0, transfer="srgb", progress=True,
                    layers_pattern=None, start=0):
    """Run the pipeline; returns :class:`RunStats`.

    ``lights_per_frame[i + offset]`` lights video frame ``i``.  Frames before
    ``start`` are skipped (``--resume``).  The sink is closed in every case: on
    KeyboardInterrupt it keeps the frames done (a valid, playable file).
    """
    from .io.video import Prefetcher
    stats = RunStats()
    pre = Prefetcher(source)
    bar = None
    if progress:
        try:
            from tqdm import tqdm
            total = None if source.frames is None else max(0, min(source.frames, len(lights_per_frame) - offset))
            bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)
        except ImportError:
            bar = None
    t0 = time.perf_counter()
    ok = False
    try:
        for i, frame in enumerate(pre):
            if i < start:
                continue
            j = i + offset
            if j < 0:
                continue
            if j >= len(lights_per_frame):
                stats.notes.append(f"the lights cover {len(lights_per_frame)} frames; the video has more: "
                                   f"stopped at frame {i}")
                break
            if frame.shape[:2] != (compositor.ds.height, compositor.ds.width):
                raise InputError(source.name, f"frame is {frame.shape[1]}x{frame.shape[0]}, the dataset is "
                                              f"{compositor.ds.width}x{compositor.ds.height}")
            out = compositor.frame(frame, lights_per_frame[j], transfer=transfer)
            sink.write(out)
            if layers_pattern:
                _write_layers(layers_pattern % i, compositor, lights_per_frame[j], out, transfer)
            stats.frames += 1
            if bar is not None:
                bar.update(1)
        else:
            if source.frames is not None and len(lights_per_frame) - offset > stats.frames + start:
                stats.notes.append(f"the video ended after {stats.frames + start} frames; the lights cover "
                                   f"{len(lights_per_frame) - offset}")
        ok = True
    except KeyboardInterrupt:
        stats.interrupted = True
        ok = True  # keep what is done: the encoder is flushed below
    finally:
        pre.close()
        sink.close(ok=ok)
        if bar is not None:
            bar.close()
    stats.seconds = time.perf_counter() - t0
    stats.recomputed = compositor.recomputed
    stats.dropped = pre.dropped
    return stats


def _write_layers(path, compositor, lights, out_u8, transfer):
    """Multi-layer EXR for Nuke/Blender: composite, object, P, matte, active region (linear, 32-bit float)."""
    import OpenImageIO as oiio
    from .composite import decode_u8
    from .io.images import atomic_path
    obj, P = compositor.layers(lights)
    comp = decode_u8(out_u8, transfer)
    h, w = comp.shape[:2]
    planes = [("", comp, ("R", "G", "B")), ("", compositor.alpha[..., None], ("A",)),
              ("object.", obj, ("R", "G", "B")), ("P.", P, ("R", "G", "B")),
              ("active.", compositor.active[..., None].astype(np.float32), ("Y",))]
    names, data = [], []
    for prefix, arr, chans in planes:
        names += [prefix + c for c in chans]
        data.append(arr.astype(np.float32))
    pix = np.ascontiguousarray(np.concatenate(data, axis=2))
    spec = oiio.ImageSpec(w, h, len(names), "float")
    spec.channelnames = tuple(names)
    spec.alpha_channel = 3
    spec.attribute("compression", "zip")
    with atomic_path(path) as tmp:
        o = oiio.ImageOutput.create(str(tmp))
        if not (o and o.open(str(tmp), spec) and o.write_image(pix)):
            raise OSError(f"{path}: cannot write EXR layers ({oiio.geterror()})")
        o.close()
