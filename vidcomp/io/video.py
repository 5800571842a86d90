"""Video sources and sinks: files and streams through PyAV (FFmpeg), image sequences through OpenImageIO.

Why PyAV rather than OpenCV's VideoCapture: PyAV exposes each frame's colour
matrix and range (``colorspace``, ``color_range``) so YUV is converted to RGB
with the stream's own BT.601/BT.709 coefficients and limited/full range
instead of a guess; it gives presentation timestamps (variable frame rate
streams keep their timing and frames are counted, not assumed); and it
encodes with tagged colour metadata.  OpenCV converts with fixed
coefficients, hides the range, and its frame count is an estimate.

Frames are (H, W, 3) uint8, encoded as stored (sRGB for video); the
pipeline decodes them to linear light once.
"""

from __future__ import annotations

import os
import queue
import re
import threading
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from ..errors import InputError
from .images import check_output, read_image, write_image

__all__ = ["open_source", "open_sink", "VideoSource", "is_pattern", "LIVE_PREFIXES"]

LIVE_PREFIXES = ("rtsp://", "rtmp://", "udp://", "tcp://", "http://", "https://", "srt://", "pipe:")
_VIDEO_EXT = {".mp4", ".mov", ".mkv", ".avi", ".webm", ".m4v"}


def is_pattern(spec: str) -> bool:
    return bool(re.search(r"%0?\d*d", str(spec)))


@dataclass
class VideoSource:
    """Iterate over frames.  ``live``: frames arrive in real time (devices, network, pipes)."""
    name: str
    width: int
    height: int
    fps: Fraction
    frames: int | None
    live: bool
    _iter: object = None
    _close: object = None

    def __iter__(self):
        return self._iter

    def close(self):
        if self._close:
            self._close()


def _rgb(frame):
    """A decoded PyAV frame as RGB uint8 with the stream's own matrix and range."""
    kw = {}
    cs = int(getattr(frame, "colorspace", 2) or 2)
    if cs not in (2,):  # 2: unspecified
        kw["src_colorspace"] = cs
    elif frame.height >= 720:
        kw["src_colorspace"] = 1  # BT.709: FFmpeg's own convention for unspecified HD
    rng = int(getattr(frame, "color_range", 0) or 0)
    if rng:
        kw["src_color_range"] = rng
    try:
        return frame.reformat(format="rgb24", **kw).to_ndarray()
    except (TypeError, ValueError):
        return frame.to_ndarray(format="rgb24")


def open_source(spec: str) -> VideoSource:
    """Open a video: a file, an image sequence (printf pattern), a capture device or a stream URL."""
    spec = str(spec)
    if is_pattern(spec):
        return _open_sequence(spec)
    live = spec.startswith(LIVE_PREFIXES) or spec.startswith("/dev/video") or spec.isdigit() or spec == "-"
    options = {}
    fmt = None
    target = spec
    if spec.startswith("/dev/video") or spec.isdigit():
        fmt, target = "v4l2", (spec if not spec.isdigit() else f"/dev/video{spec}")
    elif spec == "-":
        target = "pipe:0"
    elif not live and not os.path.isfile(spec):
        raise InputError(spec, "no such video file")
    if spec.startswith("rtsp://"):
        options["rtsp_transport"] = "tcp"
    try:
        container = av.open(target, format=fmt, options=options, timeout=10.0 if live else None)
    except Exception as exc:  # av raises many types; all mean "cannot open"
        raise InputError(spec, f"cannot open video ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
    if not container.streams.video:
        container.close()
        raise InputError(spec, "has no video stream")
    stream = container.streams.video[0]
    stream.thread_type = "AUTO"
    fps = stream.average_rate or stream.guessed_rate or Fraction(25)
    frames = stream.frames or None

    def gen():
        try:
            for frame in container.decode(stream):
                yield _rgb(frame)
        except av.error.InvalidDataError as exc:
            raise InputError(spec, f"corrupt or truncated video ({exc})") from None
    return VideoSource(spec, stream.codec_context.width, stream.codec_context.height, Fraction(fps),
                       None if live else frames, live, gen(), container.close)


def sequence_files(pattern) -> list:
    """The files of an image sequence (a printf pattern), numbered from 0 or from 1, in order."""
    files = []
    i = 0
    while True:
        p = pattern % i
        if not os.path.isfile(p):
            if i == 0 and os.path.isfile(pattern % 1):
                i = 1
                continue
            break
        files.append(p)
        i += 1
    if not files:
        raise InputError(pattern, "image sequence has no frames (tried frame 0 and 1)")
    return files


def _open_sequence(pattern):
    files = sequence_files(pattern)
    first = read_image(files[0], raw=True)
    h, w = first.shape[:2]

    def gen():
        for p in files:
            img = read_image(p, raw=True)
            if img.shape[:2] != (h, w):
                raise InputError(p, f"frame is {img.shape[1]}x{img.shape[0]}, the first frame is {w}x{h}")
            if img.shape[2] == 1:
                img = np.repeat(img, 3, axis=2)
            yield np.clip(np.rint(img[:, :, :3] * 255.0), 0, 255).astype(np.uint8)
    return VideoSource(pattern, w, h, Fraction(24), len(files), False, gen(), None)


class _VideoSink:
    """H.264 (libx264, yuv420p, BT.709 tagged) into a temporary file renamed on close."""

    def __init__(self, path: Path, width, height, fps, crf):
        self.path = path
        self.tmp = path.with_name(f".{path.stem}.part{path.suffix}")
        self.container = av.open(str(self.tmp), "w")
        codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
        self.stream = self.container.add_stream(codec, rate=fps)
        self.stream.width, self.stream.height = width, height
        self.stream.pix_fmt = "yuv420p"
        if codec == "libx264":
            self.stream.options = {"crf": str(crf), "preset": "veryfast"}
        cc = self.stream.codec_context
        for attr, val in (("colorspace", 1), ("color_range", 1), ("color_primaries", 1), ("color_trc", 13)):
            try:
                setattr(cc, attr, val)
            except (AttributeError, TypeError, ValueError):
                pass
        self.count = 0

    def write(self, frame_u8):
        f = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame_u8), format="rgb24")
        f = f.reformat(format="yuv420p", dst_colorspace=1, dst_color_range=1)
        for pkt in self.stream.encode(f):
            self.container.mux(pkt)
        self.count += 1

    def close(self, ok=True):
        try:
            if ok:
                for pkt in self.stream.encode():
                    self.container.mux(pkt)
        finally:
            self.container.close()
        if ok and self.count:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


class _SequenceSink:
    def __init__(self, pattern, start=0):
        self.pattern = pattern
        self.count = start

    def write(self, frame_u8):
        # the frames hold encoded values already: written as they are, bit for bit
        write_image(self.pattern % self.count, frame_u8.astype(np.float32) / 255.0, pixel_format="uint8",
                    transfer="linear")
        self.count += 1

    def close(self, ok=True):
        pass


def check_sink(spec: str) -> None:
    """Refuse an output a sink could not write, before any work is done: an unknown format, a missing
    directory, a path that is a directory."""
    spec = str(spec)
    if is_pattern(spec):
        d = os.path.dirname(spec) or "."
        if not os.path.isdir(d):
            raise InputError(spec, f"output directory {d} does not exist")
        return
    path = Path(spec)
    if path.suffix.lower() not in _VIDEO_EXT:
        raise InputError(spec, f"unknown video format {path.suffix or '(none)'}; valid: "
                               f"{', '.join(sorted(_VIDEO_EXT))} or an image pattern like out/%04d.png")
    check_output(path)


def open_sink(spec: str, width, height, fps, *, crf=18, start=0):
    """A video file (by extension) or an image sequence (printf pattern), checked by :func:`check_sink`."""
    check_sink(spec)
    if is_pattern(str(spec)):
        return _SequenceSink(str(spec), start)
    return _VideoSink(Path(spec), width, height, fps, crf)


class Prefetcher:
    """Decode the next frames in a thread while the current one is processed.

    Bounded queue.  For live sources, when processing is slower than capture,
    the oldest waiting frame is dropped (``dropped`` counts them) so the output
    follows the present; files are never dropped from.
    """

    def __init__(self, source: VideoSource, depth: int = 4):
        self.source = source
        self.q = queue.Queue(maxsize=depth)
        self.dropped = 0
        self.error = None
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    _END = object()

    def _run(self):
        try:
            for frame in self.source:
                if self._stop.is_set():
                    break
                while True:
                    try:
                        self.q.put(frame, timeout=0.1 if not self.source.live else 0)
                        break
                    except queue.Full:
                        if self._stop.is_set():
                            return
                        if self.source.live:
                            try:
                                self.q.get_nowait()
                                self.dropped += 1
                            except queue.Empty:
                                pass
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer
            self.error = exc
        finally:
            while True:
                try:
                    self.q.put(self._END, timeout=0.1)
                    break
                except queue.Full:
                    if self._stop.is_set():
                        break

    def __iter__(self):
        while True:
            item = self.q.get()
            if item is self._END:
                if self.error is not None:
                    raise self.error
                return
            yield item

    def close(self):
        self._stop.set()
        self.thread.join(timeout=2)
        self.source.close()
