"""The one place vidcomp's stages are wired: source -> lights -> relight -> ratio and composite -> sink.

Each command is a job here; ``vidcomp.cli`` only parses arguments into one.

* :func:`composite` -- the main job.  A decode thread keeps a bounded queue
  of the next video frames; the lights come from a lighting file or from the
  probe stage (:class:`vidcomp.probe.ProbeStage`), frame by frame; the
  object and background datasets are relit (once per change of the lights)
  by the backend chosen once; the regularised ratio and the composite are
  one pass; the sink writes each frame.  Memory is flat in the video's
  length.  Ctrl-C stops after the current frame and flushes the encoder, so
  the output holds every finished frame and plays.
* :func:`relight_image` -- one relit image (``vidcomp relight``).
* :func:`detect_lights` -- the probe's lights per frame (``vidcomp lights``).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import logging
import math
import os
import shutil
import signal
import sys
import threading
import time
import types
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from tqdm import tqdm

from .backend import make_relighter, resolve_device
from ._jit import cache_is_cold
from .composite import COMPILED as COMPOSITING_COMPILED
from .composite import composite_float, composite_fused, decode_float, feather
from .dataset import decode_stack, learned, load_dataset, match_background, pack_compressed, pack_dataset
from .dataset.importer import import_capture
from .errors import InputError, interrupts_unmasked
from .io.images import (WRITE_FORMATS, atomic_path, check_exr_compression, check_output, check_written,
                        image_complete, read_image, write_image)
from .io.jsonfile import read_json
from .io.ocio import OWN as OWN_TRANSFERS
from .io.ocio import convert, from_working, resolve_space, to_working
from .io.sequence import find_frames, parse_pattern, stale_temporaries
from .io.video import Prefetcher, check_sink, is_pattern, open_sink, open_source
from .lights import DirectionalLight, PointLight, load_lights, load_lights_jsonl
from .probe import ProbeStage, load_lens, save_lens
from .probe.calibrate import calibrate, match_rotation
from .probe.detect import LUMA, LightDetector
from .probe.triangulate import TwoViews
from .relight import AUTO_TOLERANCE, METHODS
from .relight.kernels import SUPERPOSE_COMPILED
from .relight.lightset import refuse_point_lights
from .relight.rbf import rbf_model
from .relight.validate import method_errors
from .shadow import active_region, estimate_noise, shadow_ratio
from .shape import MIN_CONFIDENCE, MIN_SAMPLES, check_pair, recover_depth, relighting_depth

__all__ = ["import_dataset", "PlacedLights", "calibrate_gain", "Compositor", "CompositeJob", "composite",
           "composite_video", "RunStats", "relight_image", "detect_lights", "lights_source", "calibrate_lens",
           "calibrate_orientation", "pack"]

log = logging.getLogger("vidcomp")


def _lights_key(lights):
    return tuple((type(l).__name__,) + tuple(np.concatenate([np.ravel(getattr(l, k)) for k in
                 ("position", "direction", "center", "u", "v", "intensity") if getattr(l, k, None) is not None]
                 ).tolist()) for l in lights)


class Compositor:
    """Everything per dataset that frames share: matte, active region, noise floor, relighters, a one-frame cache.

    Parameters
    ----------
    dataset, background : Dataset       object and background datasets (same camera, same lights)
    active : (H, W) bool or None        active region; computed from the datasets when None
    method : str                        relighting method (both datasets use the same)
    tolerance : float                   auto's tolerance (8-bit gray levels)
    device : str                        'cpu' (numpy/numba) or a torch device: the backend, chosen once
    """

    def __init__(self, dataset, background, *, active=None, method="auto", tolerance=AUTO_TOLERANCE, device="cpu"):
        # the background is relit through the object's own triangulation (its lights matched to the
        # object's), so the two interpolate alike and their ratio has no seams
        self.bg_of = match_background(dataset, background)  # the background image of each object light
        background = background.relit_through(dataset, self.bg_of)
        self.ds, self.bg = dataset, background
        self.method, self.tolerance = method, tolerance
        sample = np.linspace(0, len(background.images) - 1, min(8, len(background.images))).astype(int)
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
        self.device = device
        self.relighters = (make_relighter(dataset, device=device), make_relighter(background, device=device))
        self._dev_masks = None

    def _mask_from_data(self):
        """No mask given: pixels where the object dataset differs from the background under most lights
        (the object, not its shadows)."""
        n = len(self.ds.images)
        votes = np.zeros((self.ds.height, self.ds.width), np.int32)
        for i in range(n):
            d = np.abs(decode_stack(self.ds.images[i]) - decode_stack(self.bg.images[self.bg_of[i]])).max(axis=2)
            votes += d > 3 * self.noise
        return votes > 0.9 * n

    def relit(self, lights):
        """(relit object, relit background) for a frame's lights, reused while the lights do not change.

        Backend arrays, (H, W, 3) float32 linear.
        """
        key = _lights_key(lights)
        if key != self._key:
            r_obj, r_bg = self.relighters
            obj, info = r_obj.relight(lights, method=self.method, tolerance=self.tolerance)
            bg_method = info.method
            if bg_method == "depth" and self.bg.points is None:
                bg_method = "barycentric"  # the background dataset has no depth map (noted once, below)
                if not self.notes:
                    self.notes.append("the background dataset has no depth map: it is relit with 'barycentric'")
            if bg_method == "rbf":  # the background interpolates with the object's parameters: no seams in P
                rbf_model(self.bg, params=rbf_model(self.ds).params)
            bg, _ = r_bg.relight(lights, method=bg_method)
            if obj.shape[2] == 1:
                obj = _repeat3(obj)
            if bg.shape[2] == 1:
                bg = _repeat3(bg)
            self._cached = (obj, bg)
            self._key = key
            self.recomputed += 1
            self.last_method = info.method
        return self._cached

    def layers(self, lights):
        """(relit object, P) for a frame's lights, numpy."""
        obj, bg = (self.relighters[0].to_numpy(a) for a in self.relit(lights))
        return obj, shadow_ratio(obj, bg, self.noise)

    def frame(self, frame_u8, lights, *, transfer="srgb"):
        """The composited frame, encoded like the input: (H, W, 3) uint8, or float32 for a float frame
        (EXR, float or 16-bit plates: kept float end to end, :func:`vidcomp.composite.composite_float`)."""
        obj, bg = self.relit(lights)
        ocio = transfer not in OWN_TRANSFERS  # an OpenColorIO space: composite in linear Rec.709, convert back
        if ocio or frame_u8.dtype != np.uint8:
            obj, bg = (r.to_numpy(a) for r, a in zip(self.relighters, (obj, bg)))
            if not ocio:
                return composite_float(frame_u8, obj, bg, self.noise, self.alpha, self.region, transfer=transfer)
            comp = composite_float(to_working(_plate_values(frame_u8), transfer), obj, bg, self.noise, self.alpha,
                                   self.region, transfer="linear")
            enc = from_working(comp, transfer)
            if frame_u8.dtype == np.uint8:
                enc = np.clip(np.rint(enc * 255.0), 0, 255).astype(np.uint8)
            return np.where(self.region[..., None], enc, frame_u8)  # untouched pixels: the plate's own values
        if self.relighters[0].backend == "numpy":
            return composite_fused(frame_u8, obj, bg, self.noise, self.alpha, self.region, transfer=transfer)
        import torch  # the torch backend: ratio and composite on its device too

        from .backend.torch import torch_composite
        if self._dev_masks is None:
            self._dev_masks = (torch.as_tensor(self.alpha, device=obj.device),
                               torch.as_tensor(self.region, device=obj.device))
        f = torch.as_tensor(np.ascontiguousarray(frame_u8), device=obj.device)
        return torch_composite(f, obj.contiguous(), bg.contiguous(), self.noise, *self._dev_masks,
                               transfer=transfer).cpu().numpy()


def _plate_values(frame):
    """A frame's stored values as float32 (8-bit codes scaled to [0, 1])."""
    return frame.astype(np.float32) / 255.0 if frame.dtype == np.uint8 else frame


def _repeat3(img):
    if isinstance(img, np.ndarray):
        return np.repeat(img, 3, axis=2)
    return img.expand(-1, -1, 3)


@dataclass
class RunStats:
    frames: int = 0
    recomputed: int = 0
    dropped: int = 0
    seconds: float = 0.0
    interrupted: bool = False
    notes: list = field(default_factory=list)


class _LightsFile(list):
    """The lights of every frame from a lights.jsonl (docs/formats.md section 3.2): a list, its length known."""

    @property
    def frames(self):
        return len(self)


def lights_source(*, lights=None, probe=None, calib=None, probe_gain=None, probe_color="srgb", track=True,
                  need_gain=False, device="cpu"):
    """The lights stage: a lights.jsonl file, or a probe video detected frame by frame (``device``: where
    the detector filters, thresholds and labels: 'cpu', OpenCV, or a torch device, through kornia).

    ``probe_gain`` None: the lens file's ``gain``.  ``need_gain``: compositing needs intensities in
    dataset-light units, so a probe with no gain at all is refused (an object lit in probe units comes
    out black or white, silently).  Returns an iterable of per-frame light lists with ``frames``
    (the count, None while unknown).
    """
    if probe is None:
        return _LightsFile(load_lights_jsonl(lights))
    if not calib:
        raise InputError("--probe", "needs --calib LENS.yaml")
    lens = load_lens(calib)
    if need_gain and probe_gain is None and lens.gain is None:
        raise InputError(calib, "has no 'gain' and --probe-gain is not given: the probe's intensities need a "
                                "gain into dataset-light units (measure one with 'vidcomp calibrate-gain')")
    return ProbeStage(probe, lens, color=probe_color, gain=probe_gain, track=track,
                      detector=LightDetector(lens, device=device))


class PlacedLights:
    """A probe's lights placed where compositing needs them (docs/formats.md 3.1).

    A light seen in a probe has a direction and no distance.  By default it goes on the dataset's light
    surface (the paper's assumption, and what ``nearest`` and ``barycentric`` assume): a point light at
    ``center + radius * direction``, of the same intensity.  ``distance`` (metres from the object's
    centre) places it there instead, its intensity times ``(distance / radius)^2`` so that it lights the
    object as the probe saw; ``inf`` keeps it directional.  Distant-light datasets keep directions.
    """

    def __init__(self, stage, dataset, distance=None):
        self.stage, self.dataset, self.distance = stage, dataset, distance

    def __getattr__(self, name):  # frames, fps: the stage's
        return getattr(self.stage, name)

    def __iter__(self):
        ds = self.dataset
        keep = ds.distant or self.distance == math.inf
        d = ds.radius if self.distance is None else self.distance
        for lights in self.stage:
            if keep:
                yield lights
                continue
            yield [PointLight(ds.center + d * light.direction, light.intensity * (d / ds.radius) ** 2)
                   if isinstance(light, DirectionalLight) else light for light in lights]


def ignore_interrupts() -> None:
    """From now on SIGINT and SIGTERM are ignored (main thread only): a command that is already ending
    because of one finishes its outputs and exits 130, whatever arrives after."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


@contextlib.contextmanager
def _interrupts_held():
    """SIGINT and SIGTERM recorded, not raised, inside the block (main thread only); yields the list of
    signals received."""
    received = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return
    previous = {sig: signal.signal(sig, lambda signum, frame: received.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def composite_video(compositor, source, lights_per_frame, sink, *, offset=0, transfer="srgb", progress=True,
                    layers_pattern=None, done=frozenset(), frames=None, output_space=None):
    """The frame loop: returns :class:`RunStats`.

    ``lights_per_frame`` (any iterable of per-frame light lists; its ``frames``
    or ``len`` is used when known) lights the ``i``-th video frame with its entry
    ``i + offset``.  Each output frame carries its input frame's number (an image
    sequence's own, else the frame's index from 0); numbers in ``done`` are
    skipped (``--resume``), and so are numbers outside ``frames`` ((first, last), ``--frames``; the source
    may yield None for those).  The sink is closed in every case: on
    KeyboardInterrupt it keeps the frames done (a valid, playable file).
    """
    stats = RunStats()
    total_lights = getattr(lights_per_frame, "frames", None)
    if total_lights is None and hasattr(lights_per_frame, "__len__"):
        total_lights = len(lights_per_frame)
    pre = Prefetcher(source)
    bar = None
    if progress:
        total = None if source.frames is None or total_lights is None else \
            max(0, min(source.frames, total_lights - offset))
        bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)
    lights_iter = iter(lights_per_frame)
    for _ in range(max(0, offset)):  # the first lights entries light no frame
        if next(lights_iter, None) is None:
            break
    layers = parse_pattern(layers_pattern) if layers_pattern else None
    t0 = time.perf_counter()
    ok = False
    seen = 0
    try:
        with interrupts_unmasked():
            for i, frame in enumerate(pre):
                seen += 1
                j = i + offset
                if j < 0:
                    continue
                lights = next(lights_iter, None)
                if lights is None:
                    stats.notes.append(f"the lights cover {j} frames; the video has more: stopped at frame {i}")
                    break
                number = source.numbers[i] if source.numbers is not None else i
                if number in done:  # this frame's output is there already (--resume)
                    continue
                if frames is not None and not frames[0] <= number <= frames[1]:
                    if number > frames[1]:
                        break  # past the range: nothing more to read
                    continue
                _composite_frame(compositor, source.name, frame, lights, number, sink, layers, transfer, output_space)
                stats.frames += 1
                if bar is not None:
                    if stats.frames == 1:  # the first frame may have compiled: its time says nothing of the rest
                        bar.reset(total=bar.total)
                    bar.update(1)
            else:
                if seen == 0:  # nothing to composite: an error, not an empty success
                    raise InputError(source.name, "has no decodable frame")
                if source.frames is not None and total_lights is not None and total_lights - offset > seen:
                    stats.notes.append(f"the video ended after {seen} frames; the lights cover "
                                       f"{total_lights - offset}")
        ok = True
    except KeyboardInterrupt:
        stats.interrupted = True
        ok = True  # keep what is done: the encoder is flushed below
        ignore_interrupts()  # the run is ending: a second Ctrl-C or SIGTERM must not cut that short
    finally:
        with _interrupts_held() as held:  # a second Ctrl-C must not cut the file's finishing short
            pre.close()
            sink.close(ok=ok)
        stats.interrupted |= bool(held)
        if bar is not None:
            bar.close()
    stats.seconds = time.perf_counter() - t0
    stats.recomputed = compositor.recomputed
    stats.dropped = pre.dropped
    return stats


def _composite_frame(compositor, source_name, frame, lights, number, sink, layers, transfer, output_space):
    """One frame of :func:`composite_video`: composited, converted, given the plate's alpha, and written."""
    if frame.shape[:2] != (compositor.ds.height, compositor.ds.width):
        raise InputError(source_name, f"frame is {frame.shape[1]}x{frame.shape[0]}, the dataset is "
                                      f"{compositor.ds.width}x{compositor.ds.height}")
    plate_alpha = None
    if frame.shape[2] == 4:  # the plate's alpha: kept, with the object over it
        plate_alpha, frame = frame[..., 3], np.ascontiguousarray(frame[..., :3])
    out = compositor.frame(frame, lights, transfer=transfer)
    if output_space is not None and output_space != transfer:  # --output-color: the whole frame
        conv = convert(_plate_values(out), transfer, output_space)
        out = np.clip(np.rint(conv * 255.0), 0, 255).astype(np.uint8) if out.dtype == np.uint8 else conv
    if plate_alpha is not None:
        out = np.concatenate([out, over_alpha(compositor.alpha, plate_alpha)[..., None]], axis=2)
    sink.write(out, number)
    if layers is not None:
        _write_layers(layers.path(number), compositor, lights, frame, out[..., :3], transfer)


def over_alpha(matte, plate_alpha):
    """The composite's alpha: the object's matte over the plate's alpha (``m + (1 - m) a``), in the
    plate's samples (uint8 codes or floats); where the matte is 0 it is the plate's, bit for bit."""
    if plate_alpha.dtype == np.uint8:
        a = matte * 255.0 + (1.0 - matte) * plate_alpha
        return np.where(matte > 0, np.clip(np.rint(a), 0, 255), plate_alpha).astype(np.uint8)
    return np.where(matte > 0, matte + (1.0 - matte) * plate_alpha, plate_alpha).astype(plate_alpha.dtype)


# Rec.709 / sRGB primaries and D65 white, as OpenEXR's chromaticities attribute holds them
REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)


def _write_layers(path, compositor, lights, frame, out, transfer):
    """Multi-layer EXR for Nuke and Blender (linear, 32-bit float, Rec.709 chromaticities).

    ======================  =================================================================
    ``R G B A``             the composite, opaque (A = 1): the frame as delivered
    ``object.R G B A``      the relit object premultiplied by its matte, and the matte
    ``shadow.R G B``        the shadow ratio P the plate is multiplied by (1 outside the region)
    ``plate.R G B``         the input frame, linear
    ``active.Y``            the active region (where the object may change the scene)
    ======================  =================================================================

    The composite is ``object + (1 - object.A) * plate * shadow``: an "over" of the object onto
    the plate multiplied by the shadow (docs/compositing.md shows it in Nuke and Blender).
    """
    obj, P = compositor.layers(lights)
    decode = decode_float if transfer in OWN_TRANSFERS else to_working
    comp, plate = decode(_plate_values(out), transfer), decode(_plate_values(frame), transfer)
    alpha = compositor.alpha[..., None]
    shadow = np.where(compositor.region[..., None], P, np.float32(1.0))
    h, w = comp.shape[:2]
    one = np.ones((h, w, 1), np.float32)
    planes = [("", comp, ("R", "G", "B")), ("", one, ("A",)),
              ("object.", obj * alpha, ("R", "G", "B")), ("object.", alpha, ("A",)),
              ("shadow.", shadow, ("R", "G", "B")), ("plate.", plate, ("R", "G", "B")),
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
    spec.attribute("chromaticities", oiio.TypeDesc("float[8]"), REC709_CHROMATICITIES)
    with atomic_path(path) as tmp:
        o = oiio.ImageOutput.create(str(tmp))
        if not (o and o.open(str(tmp), spec) and o.write_image(pix) and o.close()):
            raise InputError(path, f"cannot write EXR layers ({oiio.geterror()})")
        check_written(tmp, path, w, h, len(names))


@dataclass
class CompositeJob:
    """What ``vidcomp composite`` does (docs/formats.md section 5); see :func:`composite`."""
    dataset: str
    video: str
    output: str
    lights: str | None = None
    probe: str | None = None
    calib: str | None = None
    probe_gain: float | None = None   # None: the lens file's gain (compositing refuses a probe with none)
    light_distance: float | None = None  # probe lights' distance from the object; None: the light surface
    probe_color: str = "srgb"
    active_region: str | None = None
    method: str = "auto"
    tolerance: float = AUTO_TOLERANCE
    video_color: str | None = None  # the plate's transfer; None: linear for float plates, else srgb
    offset: int = 0
    device: str = "cpu"
    crf: int = 18
    codec: str | None = None  # a video output's codec (io/video.py CODECS); None: the extension's
    exr_layers: str | None = None
    resume: bool = False
    progress: bool = True
    fps: float | None = None    # an image sequence's rate (default 24)
    live: bool | None = None    # the source arrives in real time (default: devices and network streams)
    frames: tuple | None = None  # (first, last) input frame numbers to write (--frames); None: all
    output_color: str | None = None  # the output's colour space; None: the plate's (--video-color)
    exr_pixel: str | None = None    # an EXR sequence's samples: half, float; None: half for a half plate, else float
    exr_compression: str = "zip"    # an EXR sequence's compression (io/images.py EXR_COMPRESSIONS)


def composite(job: CompositeJob, *, reuse: dict | None = None):
    """Run a composite job: returns (RunStats, Compositor).

    ``reuse``: a dict that keeps the loaded datasets and compositor from one call to the next of the same
    job's chunks (:mod:`vidcomp.farm`: a worker loads them once)."""
    if job.progress and str(job.output) == "-":
        job = dataclasses.replace(job, progress=False)  # standard output carries the stream
    if job.resume and not is_pattern(job.output):
        raise InputError(job.output, "--resume needs an image-sequence output (out/%04d.png)")
    check_sink(job.output, job.codec)  # before any work: the output must be writable where it can be told
    exr_out = is_pattern(job.output) and os.path.splitext(str(job.output))[1].lower() == ".exr"
    if (job.exr_pixel is not None or job.exr_compression != "zip") and not exr_out:
        raise InputError(job.output, "--exr-pixel and --exr-compression are for an EXR sequence output")
    if job.exr_pixel not in (None, "half", "float"):
        raise InputError("--exr-pixel", f"must be half or float, got {job.exr_pixel!r}")
    check_exr_compression(job.exr_compression)
    if job.method not in METHODS:
        raise InputError("--method", f"unknown method {job.method!r}; valid: {', '.join(METHODS)}")
    space = resolve_space(job.video_color) if job.video_color is not None else None  # refused before any work
    out_space = resolve_space(job.output_color, "--output-color") if job.output_color is not None else None
    device = resolve_device(job.device)
    stage = lights_source(lights=job.lights, probe=job.probe, calib=job.calib, probe_gain=job.probe_gain,
                          probe_color=job.probe_color, need_gain=True, device=device)
    key = (str(job.dataset), job.active_region, job.method, job.tolerance, str(device))
    comp = None
    if reuse is not None and key in reuse:
        comp, bg_files, stamp = reuse[key]
        if stamp != (learned.fingerprint(comp.ds), learned.fingerprint(bg_files)):
            comp = None  # a dataset changed on disk since this worker loaded it (a long-lived Dask worker)
    if comp is None:
        ds = load_dataset(job.dataset)
        if ds.background is None:
            raise InputError(Path(job.dataset) / "dataset.json", "has no 'background' dataset: compositing needs one")
        bg = load_dataset(ds.background)
        active = None
        if job.active_region:
            a = read_image(job.active_region, raw=True)
            if a.shape[:2] != (ds.height, ds.width):
                raise InputError(job.active_region, f"is {a.shape[1]}x{a.shape[0]}, the dataset is "
                                                    f"{ds.width}x{ds.height}")
            active = a.max(axis=2) > 0
    else:
        ds = comp.ds
    if job.probe is not None:
        stage = PlacedLights(stage, ds, job.light_distance)
    if job.fps is not None and not (0 < job.fps <= 1000):
        raise InputError("--fps", f"must be a positive rate of at most 1000, got {job.fps}")
    if job.frames is not None and not (0 <= job.frames[0] <= job.frames[1]):
        raise InputError("--frames", f"must be FIRST-LAST with 0 <= FIRST <= LAST, got {job.frames}")
    wanted = None if job.frames is None else (lambda n: job.frames[0] <= n <= job.frames[1])
    source = open_source(job.video, fps=job.fps, live=job.live, wanted=wanted)
    if (source.width, source.height) != (ds.width, ds.height):
        source.close()
        raise InputError(job.video, f"video is {source.width}x{source.height}, the dataset is {ds.width}x{ds.height}")
    probe_fps = getattr(stage, "fps", None)
    if probe_fps and not is_pattern(job.video) and abs(float(source.fps) - probe_fps) > 1e-3 * probe_fps:
        log.warning("%s runs at %.3f frames/s, the probe %s at %.3f: frames are paired by index (--offset %d)",
                    job.video, float(source.fps), job.probe, probe_fps, job.offset)
    if source.frames is not None and stage.frames is not None and source.frames != stage.frames - job.offset:
        log.warning("%s has %d frames, %s lights %d (offset %d): compositing the frames both cover",
                    job.video, source.frames, job.lights, stage.frames, job.offset)
    for pattern in [job.output, job.exr_layers]:
        if pattern and is_pattern(pattern):
            # a killed run's, never finished (of this run's frames only: chunks run side by side on a farm)
            for path in stale_temporaries(parse_pattern(pattern), job.frames):
                with contextlib.suppress(OSError):
                    os.unlink(path)
    done = frozenset()
    if job.resume:
        pattern = parse_pattern(job.output)
        try:
            found = find_frames(pattern)
        except InputError:  # nothing written yet
            found = []
        done = frozenset(n for n in found if image_complete(pattern.path(n), ds.width, ds.height))
        log.info("resuming: %d frames are written already%s", len(done),
                 f"; {len(found) - len(done)} unreadable or of another size are written again"
                 if len(found) > len(done) else "")
    if cache_is_cold(COMPOSITING_COMPILED[0], SUPERPOSE_COMPILED[0]):
        log.info("compiling the relighting and compositing kernels for this machine: the first frame takes a "
                 "minute or two, once (later runs load them from numba's cache)")
    if comp is None:
        comp = Compositor(ds, bg, active=active, method=job.method, tolerance=job.tolerance, device=device)
        if reuse is not None:
            # the background's files, to tell it changed (the compositor holds it relit through the object's
            # lights, not as loaded)
            bg_files = types.SimpleNamespace(root=bg.root, image_paths=list(bg.image_paths), images=None)
            reuse[key] = comp, bg_files, (learned.fingerprint(ds), learned.fingerprint(bg_files))
    transfer = space or ("linear" if source.pixel_format in ("half", "float", "double") else "srgb")
    sink = open_sink(job.output, ds.width, ds.height, source.fps, crf=job.crf, plate_format=source.pixel_format,
                     codec=job.codec, space=out_space or transfer, alpha=source.alpha, exr_pixel=job.exr_pixel,
                     exr_compression=job.exr_compression)
    stats = composite_video(comp, source, stage, sink, offset=job.offset, transfer=transfer,
                            progress=job.progress, layers_pattern=job.exr_layers, done=done, frames=job.frames,
                            output_space=out_space)
    return stats, comp


def relight_image(dataset, lights, output, *, method="auto", tolerance=AUTO_TOLERANCE, device="cpu",
                  compressed=False, flags=None, explain=False):
    """``vidcomp relight``: relight a dataset under a lighting file and write the image (and its flags).

    ``explain``: also report each fixed-distance method's leave-one-light-out error on the dataset
    (:func:`vidcomp.relight.validate.method_errors`) and ``rbf``'s cross-validated parameters.
    Returns the RelightInfo.
    """
    out = Path(output)
    if out.suffix.lower() not in WRITE_FORMATS:
        raise InputError(out, f"unknown output format {out.suffix or '(none)'}; valid: {', '.join(WRITE_FORMATS)}")
    for path in (out, flags) if flags else (out,):
        check_output(path)
    if flags and Path(flags).suffix.lower() not in (".png", ".tif", ".tiff"):
        raise InputError(flags, "flags image must be .png or .tif")
    if not (tolerance >= 0):
        raise InputError("--tolerance", f"must be a non-negative number, got {tolerance}")
    light_list = load_lights(lights)
    device = resolve_device(device)
    t0 = time.perf_counter()
    ds = load_dataset(dataset, compressed=compressed)
    if ds.distant:
        refuse_point_lights(light_list, lights)  # here, to name the lighting file
    if compressed and METHODS.get(method) is not None and METHODS[method].needs_depth:
        raise InputError("--compressed", "the depth method needs the full images (use nearest or barycentric)")
    t1 = time.perf_counter()
    if explain:
        log.info("%s: %s", ds.root, method_errors(ds).describe())
        p = rbf_model(ds).params
        log.info("%s: rbf: k=%d, eps=%g, ridge=%g (cross-validated, %.2f levels)", ds.root, p.k, p.eps, p.ridge,
                 p.cv_error)
    r = make_relighter(ds, device=device)
    img, info = r.relight(light_list, method=method, tolerance=tolerance)
    img = r.to_numpy(img)
    t2 = time.perf_counter()
    for note in info.notes:
        log.info("%s", note)
    write_image(out, img)
    if flags:
        f = info.flags if info.flags is not None else np.zeros((ds.height, ds.width), np.uint8)
        write_image(flags, f.astype(np.float32) / 255.0, pixel_format="uint8", transfer="linear")
    log.info("%s: %dx%d, method %s, %d lights; load %.2f s, relight %.3f s", out, ds.width, ds.height,
             info.method, len(info.light_outside), t1 - t0, t2 - t1)
    return info


def detect_lights(probe, calib, output, *, gain=None, color="srgb", track=True, second=None, calib2=None,
                  baseline=None, dataset=None, device="cpu"):
    """``vidcomp lights``: the probe's lights per frame into a lights.jsonl (docs/formats.md section 3.2).

    With ``second`` (a second view of the same lights, ``baseline`` metres from the first in the scene frame,
    through ``calib2``, by default ``calib``), the lights both views see are triangulated into point lights
    (:mod:`vidcomp.probe.triangulate`); ``dataset`` gives the first view's place and the light surface the
    gains refer to.
    """
    t0 = time.perf_counter()
    device = resolve_device(device)
    lens = load_lens(calib)
    stage = ProbeStage(probe, lens, color=color, gain=gain, track=track, detector=LightDetector(lens, device=device))
    counts = collections.Counter()
    if second is None:
        frames = ((i, [d.to_json(stage.gain) for d in dets]) for i, dets, _ in stage.detections())
    else:
        views, stage2 = _two_views(stage, second, calib2 or calib, baseline, dataset, color, track)
        frames1, frames2 = stage.detections(), stage2.detections()

        def triangulated():
            for (i, dets1, _), (_, dets2, _) in zip(frames1, frames2):
                lights, c = views.frame(dets1, dets2)
                counts.update(c)
                yield i, lights
        frames = triangulated()
    lines, n = [], 0
    with _image_bar("lights", unit="frame") as bar:
        for i, lights in frames:
            lines.append(json.dumps({"frame": i, "lights": lights}))
            n += len(lights)
            bar(len(lines), None)
    if second is not None:
        # zip stopped at the shorter probe; one more frame of either (not the rest: each is a detection) tells
        if next(frames1, None) is not None or next(frames2, None) is not None:
            log.warning("%s, %s: the two probes differ in length; the frames past the shorter's %d were left out",
                        probe, second, len(lines))
        log.info("%s: %d lights triangulated, %d farther than the baseline resolves (directional), %d seen by the "
                 "first view only (on the light surface)", output, counts["points"], counts["far"], counts["placed"])
    if not lines:
        raise InputError(probe, "no probe frames")
    with atomic_path(output) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    log.info("%s: %d frames, %d lights (%.1f per frame), %.1f ms per frame", output, len(lines), n,
             n / len(lines), 1e3 * (time.perf_counter() - t0) / len(lines))
    return len(lines)


def _two_views(stage, second, calib2, baseline, dataset, color, track):
    """The matcher of ``detect_lights``'s two views, and the second view's stage."""
    if baseline is None or dataset is None:
        raise InputError("--second", "needs --baseline X Y Z (the second probe's place minus the first's) and "
                                     "--dataset (the first probe's place and light surface)")
    baseline = np.asarray(baseline, np.float64)
    if baseline.shape != (3,) or not np.all(np.isfinite(baseline)) or not 1e-3 <= np.linalg.norm(baseline) <= 100:
        raise InputError("--baseline", f"must be three finite numbers, 1 mm to 100 m long, got {baseline.tolist()}")
    ds = load_dataset(dataset, images=False)
    if ds.distant:
        raise InputError(Path(dataset) / "dataset.json", "its lights are directions (a distant-light dataset): "
                                                         "triangulated lights need a dataset with light positions")
    lens2 = load_lens(calib2)
    gain2 = lens2.gain if lens2.gain is not None else stage.gain
    stage2 = ProbeStage(second, lens2, color=color, gain=gain2, track=track)
    return TwoViews(ds.center, ds.radius, baseline, stage.gain, stage2.gain), stage2


def calibrate_lens(images, output, *, model="fisheye", board=(9, 6), square=0.03):
    """``vidcomp calibrate``: a lens calibration from checkerboard images, written to ``output``."""
    grays = []
    for p in images:  # through OpenImageIO, as every image is: its checks, and no C library's own lines
        img = np.clip(read_image(p, raw=True), 0.0, 1.0)
        gray = img[:, :, :3] @ np.float32([0.299, 0.587, 0.114]) if img.shape[2] >= 3 else img[:, :, 0]
        grays.append(np.round(gray * 255.0).astype(np.uint8))
    res = calibrate(grays, images, model=model, board=board, square=square)
    for name, why in res.skipped.items():
        log.warning("%s: skipped: %s", name, why)
    for name, e in res.per_view.items():
        log.info("%s: %.3f px", name, e)
    save_lens(output, res.lens, extra={"rms_px": res.rms, "views_used": len(res.per_view)})
    log.info("%s: %s model, RMS reprojection error %.3f px over %d views (%d skipped)", output, model,
             res.rms, len(res.per_view), len(res.skipped))
    return res


def calibrate_orientation(calib, probe, known, *, output=None, center=None, color="srgb"):
    """``vidcomp calibrate-orientation``: fit the lens's R from lights at known directions, write the lens."""
    lens = load_lens(calib)
    lens.R = np.eye(3)  # detect in the probe's own frame
    truth = load_lights_jsonl(known)
    pairs_p, pairs_s = [], []
    for i, dets, _ in ProbeStage(probe, lens, color=color, track=False).detections():
        if i >= len(truth):
            break
        dirs = []
        for light in truth[i]:
            if isinstance(light, DirectionalLight):
                dirs.append(light.direction)
            elif isinstance(light, PointLight):
                if center is None:
                    raise InputError(known, "point lights need --center (the object's centre)")
                v = light.position - np.asarray(center)
                dirs.append(v / np.linalg.norm(v))
        if not dirs:
            continue
        if len(dets) < len(dirs):
            raise InputError(probe, f"frame {i}: {len(dets)} lights detected, {len(dirs)} known")
        if len(dirs) > 6:
            raise InputError(known, f"frame {i}: at most 6 known lights per frame (matching is exhaustive)")
        pairs_p.append([d.direction for d in dets[:len(dirs)]])
        pairs_s.append(dirs)
    if not pairs_p:
        raise InputError(known, "no frame with known lights")
    R, res = match_rotation(pairs_p, pairs_s, known)
    lens = load_lens(calib)
    lens.R = R
    save_lens(output or calib, lens)
    log.info("%s: R fitted from %d lights, residual mean %.3f deg, max %.3f deg", output or calib,
             len(res), res.mean(), res.max())
    return R, res


@contextlib.contextmanager
def _image_bar(what, unit="image"):
    """A progress callback ``(done, total)`` drawing a bar on a terminal (nothing when stderr is not one)."""
    bar = tqdm(unit=unit, desc=what, file=sys.stderr, leave=False, disable=not sys.stderr.isatty())

    def update(done, total):
        bar.total = total
        bar.update(done - bar.n)
    try:
        yield update
    finally:
        bar.close()


def pack(dataset, *, bits=16, compress=None):
    """``vidcomp pack``: the packed store (and, with ``compress`` = K, a K-component PCA) of a dataset."""
    t0 = time.perf_counter()
    with _image_bar("packing") as bar:
        path = pack_dataset(dataset, bits=bits, progress=bar)
    log.info("%s: packed in %.1f s", path, time.perf_counter() - t0)
    if compress is not None:
        p = pack_compressed(load_dataset(dataset), compress)
        full = (path / "images.npy").stat().st_size
        log.info("%s: %d components, %.1f%% of the packed images", p, compress, 100 * p.stat().st_size / full)
    return path


def import_dataset(src, output, *, mask=None, intensities=None, saturation="auto"):
    """``vidcomp import``: a distant-light dataset from a DiLiGenT-style folder or an RTI ``.lp`` file.

    The dataset is read back as :func:`load_dataset` reads it (a dataset it refuses is removed) and the
    ``rbf`` method's cross-validated parameters reported.  Returns the dataset directory.
    """
    with _image_bar("importing") as bar:
        out = import_capture(src, output, mask=mask, intensities=intensities, saturation=saturation, progress=bar)
    try:
        ds = load_dataset(out)
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    clipped = int(ds.clipped.sum()) if ds.clipped is not None else 0
    log.info("%s: %d distant lights, %dx%d, %s, %d clipped samples%s", out, len(ds.positions), ds.width,
             ds.height, ds.color, clipped, ", with mask" if ds.mask is not None else "")
    return out


def depth_map(outer, inner, output, *, z_range=None, confidence=None, write_into=None,
              min_confidence=MIN_CONFIDENCE, fill=False):
    """``vidcomp depth``: the depth map at which two datasets of one object agree (:mod:`vidcomp.shape`).

    Writes ``output`` (single-channel float EXR, NaN where the data do not constrain a pixel), the
    confidence image when asked, and with ``write_into`` (a dataset directory of the same size) stores
    the depth as that dataset's ``depth`` (docs/formats.md 2).  ``fill``: the empty pixels of the outer
    dataset's mask (of the searched pixels without one) take their best-fitting depth where one was
    measured at any confidence, and are filled from their neighbours elsewhere
    (:func:`vidcomp.shape.relighting_depth`; their confidence stays what it was), for relighting.
    Returns the :class:`DepthResult` (its depth filled when asked).
    """
    targets = [Path(output)] + ([Path(confidence)] if confidence else [])
    for path in targets:
        if path.suffix.lower() not in (".exr", ".tif", ".tiff"):
            raise InputError(path, "must be .exr or .tif (float depth and confidence)")
        check_output(path)
    o = load_dataset(outer)
    i = load_dataset(inner)
    check_pair(o, i)
    target = None
    if write_into is not None:
        target = load_dataset(write_into, images=False)
        if (target.width, target.height) != (o.width, o.height):
            raise InputError(target.root / "dataset.json", f"is {target.width}x{target.height}, the depth map "
                                                           f"{o.width}x{o.height}")
        if target.distant:
            raise InputError(target.root / "dataset.json", "a distant-light dataset has no use for a depth map")
    with _image_bar("depth", unit="depth map") as bar:
        res = recover_depth(o, i, z_range=z_range, min_confidence=min_confidence, progress=bar)
    found = np.isfinite(res.depth)
    if fill:
        region = o.mask if o.mask is not None else np.isfinite(res.residual)
        res.depth = relighting_depth(res, region)
    write_image(output, res.depth[..., None], pixel_format="float", allow_nan=True)
    if confidence:
        write_image(confidence, res.confidence[..., None], pixel_format="float")
    where = o.mask if o.mask is not None else np.ones(found.shape, bool)
    log.info("%s: depth found for %d of %d pixels (%.1f%% of the %s)%s; %d lights outer, %d inner, %d depth "
             "maps evaluated in %.1f s", output, int(found.sum()), found.size,
             100 * found[where].mean() if where.any() else 0.0, "object mask" if o.mask is not None else "image",
             f", {int(np.isfinite(res.depth).sum() - found.sum())} more filled" if fill else "",
             len(o.positions), len(i.positions), res.evaluations, res.seconds)
    empty = ~found & where
    if empty.any():
        few = empty & (res.samples < MIN_SAMPLES)
        at_end = empty & ~few & ~np.isfinite(res.fit)
        log.info("%s: %d pixels of the %s have no measured depth: %d too few comparable samples (dark, clipped "
                 "or in shadow under the inner lights, or rays leaving the outer lights' sampled region), %d a "
                 "best fit at an end of the searched range, %d a confidence below %.2g (other depths fit as "
                 "well: near-mirror surfaces, noise)%s", output, int(empty.sum()),
                 "object mask" if o.mask is not None else "image", int(few.sum()), int(at_end.sum()),
                 int((empty & ~few & ~at_end).sum()), min_confidence,
                 "" if fill else "; the depth method relights them with fixed-distance weights (--fill "
                                 "interpolates them from their neighbours)")
    if target is not None:
        store_depth(target.root, res.depth)
    return res


def store_depth(root, depth):
    """Write ``depth`` as the dataset's ``depth.exr`` and name it in its dataset.json (both atomically)."""
    root = Path(root)
    jpath = root / "dataset.json"
    doc = read_json(jpath)
    write_image(root / "depth.exr", np.nan_to_num(depth, nan=0.0)[..., None].astype(np.float32), pixel_format="float")
    doc["depth"] = "depth.exr"
    with atomic_path(jpath) as tmp:
        tmp.write_text(json.dumps(doc, indent=1) + "\n")
    log.info("%s: depth stored as depth.exr", jpath)


def calibrate_gain(calib, probe, *, intensity=1.0, output=None):
    """``vidcomp calibrate-gain``: the probe gain from a probe frame of one light of known intensity.

    ``intensity``: the light's intensity in dataset-light units as it lights the object (a dataset light,
    seen in the probe from the object's place, is 1).  The brightest light of the probe's first frame is
    taken; the gain (dataset units per probe unit, luminance) is stored in the lens file (``output``, or
    ``calib`` in place).  Returns the gain.
    """
    if not (math.isfinite(intensity) and intensity > 0):
        raise InputError("--intensity", f"must be a positive number, got {intensity}")
    lens = load_lens(calib)
    stage = ProbeStage(probe, lens, gain=1.0, track=False)
    for _, dets, _ in stage.detections():
        break
    else:
        raise InputError(probe, "no probe frames")
    points = [d for d in dets if not d.extended]
    if not points:
        raise InputError(probe, "no light detected in the first frame")
    if len(points) > 1:
        log.warning("%s: %d lights detected; the brightest is taken as the known one", probe, len(points))
    bright = max(points, key=lambda d: float(d.intensity @ LUMA))
    measured = float(bright.intensity @ LUMA)
    if not measured > 0:
        raise InputError(probe, "the detected light has no intensity")
    if bright.saturated:
        log.warning("%s: the light is clipped; its intensity comes from its glow (expose the probe darker "
                    "for an exact gain)", probe)
    lens.gain = intensity / measured
    save_lens(output or calib, lens)
    log.info("%s: gain %.6g (a light of intensity %g measured %.6g probe units)", output or calib, lens.gain,
             intensity, measured)
    return lens.gain
