"""--exr-layers: the layers recombine into the composite as a compositor's "over" does."""

import numpy as np
import OpenImageIO as oiio
from conftest import SAMPLE

from vidcomp.cli import main
from vidcomp.colour import eotf_sRGB
from vidcomp.io import read_image


def _channels(path):
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    pix = inp.read_image(0, 0, 0, spec.nchannels, "float")
    inp.close()
    return {n: pix[..., i] for i, n in enumerate(spec.channelnames)}, spec


def test_layers_recombine_into_the_composite(tmp_path):
    (tmp_path / "seq").mkdir()
    assert main(["composite", "--dataset", str(SAMPLE / "dataset"), "--video",
                 str(SAMPLE / "video" / "frames" / "%04d.png"), "--lights", str(SAMPLE / "video" / "lights.jsonl"),
                 "--method", "barycentric", "--no-progress", "--exr-layers", str(tmp_path / "seq" / "l%04d.exr"),
                 "-o", str(tmp_path / "seq" / "%04d.png")]) == 0
    for k in (0, 13):
        ch, spec = _channels(tmp_path / "seq" / f"l{k:04d}.exr")
        assert spec.getattribute("chromaticities") == (0.64, 0.33, 0.3, 0.6, 0.15, 0.06, 0.3127, 0.329) or \
            np.allclose(spec.getattribute("chromaticities"), (0.64, 0.33, 0.3, 0.6, 0.15, 0.06, 0.3127, 0.329))
        rgb = np.stack([ch[c] for c in "RGB"], -1)
        obj = np.stack([ch[f"object.{c}"] for c in "RGB"], -1)
        shadow = np.stack([ch[f"shadow.{c}"] for c in "RGB"], -1)
        plate = np.stack([ch[f"plate.{c}"] for c in "RGB"], -1)
        a = ch["object.A"][..., None]
        assert np.all(ch["A"] == 1) and np.all(obj <= a * obj.max() + 1e-6)  # premultiplied: 0 where A is 0
        over = np.minimum(obj + (1 - a) * plate * shadow, 1.0)
        # the composite in the EXR is the 8-bit sRGB output decoded (clipped at 1): the recombination differs
        # by its rounding only, half an sRGB step, at most 0.0045 in linear (the step at white)
        assert np.abs(over - rgb).max() < 0.0046, np.abs(over - rgb).max()
        np.testing.assert_allclose(plate, eotf_sRGB(read_image(SAMPLE / "video" / "frames" / f"{k:04d}.png",
                                                               raw=True)), atol=1e-6)
        out = eotf_sRGB(read_image(tmp_path / "seq" / f"{k:04d}.png", raw=True))
        np.testing.assert_allclose(rgb, out, atol=1e-6)
        # outside the region: no object, no shadow, the plate
        untouched = (a[..., 0] == 0) & np.all(shadow == 1, axis=2)
        assert untouched.any() and np.array_equal(rgb[untouched], plate[untouched])
