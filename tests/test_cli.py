"""The relight and pack commands: exit codes, one-line errors, atomic outputs."""

import json
import subprocess
import sys

import numpy as np
import pytest
from tolerances import CLI_OUTPUT_REL, ENCODED_ROUNDING, IMAGE_ROUND_TRIP

from vidcomp import read_image
from vidcomp.cli import main


def _lights(tmp_path, lights):
    p = tmp_path / "lights.json"
    p.write_text(json.dumps({"lights": lights}))
    return p


def test_relight_writes_each_format(small_dataset_dir, tmp_path, capsys):
    pos = json.loads((small_dataset_dir / "dataset.json").read_text())["lights"][7]["position"]
    lf = _lights(tmp_path, [{"type": "point", "position": pos, "intensity": 1.0}])
    for ext in (".exr", ".png", ".tif"):
        out = tmp_path / f"out{ext}"
        assert main(["relight", str(small_dataset_dir), "--lights", str(lf), "--method", "nearest",
                     "-o", str(out)]) == 0
        img = read_image(out)
        ref = read_image(small_dataset_dir / "lights" / "0007.exr")
        if ext == ".png":  # 8-bit sRGB: within half a code value, encoded
            from vidcomp.colour import eotf_inverse_sRGB
            assert np.abs(eotf_inverse_sRGB(img) - eotf_inverse_sRGB(np.clip(ref, 0, 1))).max() <= IMAGE_ROUND_TRIP[".png"] + ENCODED_ROUNDING
        else:
            assert np.allclose(img, ref, atol=CLI_OUTPUT_REL, rtol=CLI_OUTPUT_REL)
    assert main(["relight", str(small_dataset_dir), "--lights", str(lf), "-o", str(tmp_path / "a.exr"),
                 "--flags", str(tmp_path / "f.png")]) == 0
    err = capsys.readouterr().err
    assert "auto chose" in err


@pytest.mark.parametrize("lights, match", [
    ([{"type": "spot", "position": [0, 0, 0]}], "unknown light type 'spot'; valid: point, directional"),
    ([{"type": "point", "position": [0, 0]}], r"lights\[0\]: 'position' must be a list of 3 numbers"),
    ([{"type": "point", "position": [0, 0, 1], "intensity": -1}], "non-negative"),
    ([{"type": "area", "center": [0, 0, 1], "u": [1, 0, 0], "v": [2, 0, 0]}], "parallel"),
])
def test_bad_lights_exit_2(small_dataset_dir, tmp_path, capsys, lights, match):
    out = tmp_path / "out.exr"
    rc = main(["relight", str(small_dataset_dir), "--lights", str(_lights(tmp_path, lights)), "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert len(err.strip().splitlines()) == 1 and "lights.json" in err
    import re
    assert re.search(match, err)


def test_bad_inputs_exit_2(small_dataset_dir, tmp_path, capsys):
    lf = _lights(tmp_path, [{"type": "directional", "direction": [0, -1, -1]}])
    cases = [
        (["relight", str(tmp_path / "none"), "--lights", str(lf), "-o", str(tmp_path / "o.exr")], "no such dataset"),
        (["relight", str(small_dataset_dir), "--lights", str(tmp_path / "x.json"), "-o", str(tmp_path / "o.exr")],
         "x.json: no such file"),
        (["relight", str(small_dataset_dir), "--lights", str(lf), "-o", str(tmp_path / "o.bmpx")],
         "unknown output format"),
        (["relight", str(small_dataset_dir), "--lights", str(lf), "--method", "magic", "-o", "o.exr"],
         "invalid choice"),
    ]
    for argv, match in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert match in err and len(err.strip().splitlines()) == 1
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert main(["relight", str(small_dataset_dir), "--lights", str(bad), "-o", str(tmp_path / "o.exr")]) == 2
    assert not (tmp_path / "o.exr").exists()


def test_console_script_help_and_exit_codes(small_dataset_dir, tmp_path):
    r = subprocess.run([sys.executable, "-m", "vidcomp", "relight", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "--method" in r.stdout and "--lights" in r.stdout
    r = subprocess.run([sys.executable, "-m", "vidcomp", "relight", str(small_dataset_dir)], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "required" in r.stderr and "Traceback" not in r.stderr


def test_pack_command(small_dataset_dir, tmp_path):
    import shutil
    d = tmp_path / "d"
    shutil.copytree(small_dataset_dir, d)
    assert main(["pack", str(d)]) == 0
    assert (d / "vidcomp.pack" / "images.npy").is_file()


def test_fast_and_accurate(small_dataset_dir, tmp_path, capsys):
    pos = np.array(json.loads((small_dataset_dir / "dataset.json").read_text())["lights"][7]["position"])
    near = (pos - [0, 0, 1.0]) * 0.4 + [0, 0, 1.0]
    lf = _lights(tmp_path, [{"type": "point", "position": near.tolist()}])
    assert main(["relight", str(small_dataset_dir), "--lights", str(lf), "--accurate", "-o", str(tmp_path / "a.exr")]) == 0
    assert "method depth" in capsys.readouterr().err
    assert main(["relight", str(small_dataset_dir), "--lights", str(lf), "--fast", "--method", "depth",
                 "-o", str(tmp_path / "b.exr")]) == 2
