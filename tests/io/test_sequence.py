"""Image sequences as VFX tools name them (%04d, ####, @@@@, $F4), any start number, and files on pipes."""

import shutil
import subprocess
import sys

import av
import numpy as np
import pytest
from conftest import ROOT, SAMPLE

from vidcomp.cli import main
from vidcomp.errors import InputError
from vidcomp.io import read_image
from vidcomp.io.sequence import find_frames, parse_pattern
from vidcomp.io.video import open_source

FRAMES = SAMPLE / "video" / "frames"
LIGHTS = str(SAMPLE / "video" / "lights.jsonl")


@pytest.mark.parametrize("token, pad", [("%04d", 4), ("%d", 0), ("####", 4), ("@@@", 3), ("$F4", 4), ("$F", 0)])
def test_tokens(token, pad):
    p = parse_pattern(f"/plates/shot.{token}.exr")
    assert p.pad == pad and p.path(1001) == "/plates/shot.1001.exr"
    assert p.path(7) == f"/plates/shot.{'7'.zfill(pad)}.exr"
    assert parse_pattern("/plates/shot.exr") is None


@pytest.mark.parametrize("spec, what", [("a_%04d_%04d.png", "more than one"), ("a_%4d.png", "pads with spaces"),
                                        ("a_####_$F.png", "more than one")])
def test_bad_tokens(spec, what):
    with pytest.raises(InputError, match=what):
        parse_pattern(spec)


def test_frames_are_found_in_the_directory_with_gaps_and_wide_numbers(tmp_path):
    for n in (1001, 1002, 1004, 12345):
        (tmp_path / f"s.{n:04d}.exr").write_bytes(b"")
    (tmp_path / "s.01003.exr").write_bytes(b"")  # five digits with a leading zero: not this pattern's
    (tmp_path / "t.1003.exr").write_bytes(b"")
    assert find_frames(parse_pattern(str(tmp_path / "s.####.exr"))) == [1001, 1002, 1004, 12345]
    with pytest.raises(InputError, match="no frames"):
        find_frames(parse_pattern(str(tmp_path / "u.####.exr")))


def _composite(video, out, *extra):
    return main(["composite", "--dataset", str(SAMPLE / "dataset"), "--video", str(video), "--lights", LIGHTS,
                 "--method", "barycentric", "--no-progress", "-o", str(out), *extra])


def test_a_plate_from_1001_keeps_its_frame_numbers(tmp_path):
    plate = tmp_path / "plate"
    plate.mkdir()
    for i in range(24):
        shutil.copyfile(FRAMES / f"{i:04d}.png", plate / f"shot.{1001 + i}.png")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    assert _composite(plate / "shot.####.png", tmp_path / "a" / "comp.$F4.png", "--fps", "25") == 0
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [f"comp.{1001 + i}.png" for i in range(24)]
    assert _composite(FRAMES / "%04d.png", tmp_path / "b" / "%04d.png") == 0
    # lights are per frame position: the same pictures as the plate numbered from 0
    for i in (0, 11, 23):
        assert np.array_equal(read_image(tmp_path / "a" / f"comp.{1001 + i}.png", raw=True),
                              read_image(tmp_path / "b" / f"{i:04d}.png", raw=True))
    assert open_source(str(plate / "shot.@@@@.png"), fps=25).fps == 25


def test_a_file_on_a_pipe_is_every_frame(tmp_path):
    """``cat shot.ts | vidcomp composite --video -`` composites all 24 frames, in order."""
    ts = tmp_path / "shot.ts"
    with av.open(str(ts), "w", format="mpegts") as c:
        s = c.add_stream("mpeg2video", rate=24)
        s.width, s.height, s.pix_fmt = 128, 96, "yuv420p"
        s.options = {"qscale": "1"}
        for i in range(24):
            f = av.VideoFrame.from_ndarray(np.ascontiguousarray(
                np.clip(read_image(FRAMES / f"{i:04d}.png", raw=True) * 255 + 0.5, 0, 255).astype(np.uint8)),
                format="rgb24")
            for pkt in s.encode(f):
                c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)
    (tmp_path / "pipe").mkdir()
    with open(ts, "rb") as stdin:
        r = subprocess.run([sys.executable, "-m", "vidcomp", "composite", "--dataset", str(SAMPLE / "dataset"),
                            "--video", "-", "--lights", LIGHTS, "--method", "barycentric", "--no-progress",
                            "-o", str(tmp_path / "pipe" / "%04d.png")], stdin=stdin, capture_output=True,
                           text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "pipe").iterdir()) == [f"{i:04d}.png" for i in range(24)]
    (tmp_path / "file").mkdir()
    assert _composite(ts, tmp_path / "file" / "%04d.png") == 0
    for i in (0, 23):
        assert np.array_equal(read_image(tmp_path / "pipe" / f"{i:04d}.png", raw=True),
                              read_image(tmp_path / "file" / f"{i:04d}.png", raw=True))


def test_frames_writes_exactly_that_range_identical_to_the_full_run(tmp_path):
    plate = tmp_path / "plate"
    plate.mkdir()
    for i in range(24):
        shutil.copyfile(FRAMES / f"{i:04d}.png", plate / f"shot.{1001 + i}.png")
    full, part = tmp_path / "full", tmp_path / "part"
    full.mkdir(), part.mkdir()
    assert _composite(plate / "shot.####.png", full / "c.####.png") == 0
    assert _composite(plate / "shot.####.png", part / "c.####.png", "--frames", "1006-1010") == 0
    assert sorted(p.name for p in part.iterdir()) == [f"c.{n}.png" for n in range(1006, 1011)]
    for n in range(1006, 1011):
        assert np.array_equal(read_image(part / f"c.{n}.png", raw=True), read_image(full / f"c.{n}.png", raw=True))
    assert _composite(plate / "shot.####.png", part / "c.####.png", "--frames", "10-5") == 2
