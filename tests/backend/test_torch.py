"""The torch backend gives the numpy path's pictures (run on the CPU build of torch; on a GPU when there is one)."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import SAMPLE  # noqa: E402
from imagecompare import assert_images_close  # noqa: E402
from tolerances import (  # noqa: E402
    COMPOSITE_FRACTION,
    COMPOSITE_LEVELS,
    DEVICE_WEIGHTS_ABS,
    DEVICE_WEIGHTS_REL,
    EDGE_TIE_FRACTION,
    TORCH_REL,
)

import vidcomp as vc  # noqa: E402
from vidcomp.backend import resolve_device  # noqa: E402
from vidcomp.backend.torch import TorchRelighter, torch_composite  # noqa: E402
from vidcomp.composite import composite_fused  # noqa: E402
from vidcomp.io.video import open_source  # noqa: E402
from vidcomp.lights import load_lights_jsonl  # noqa: E402

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.fixture(scope="module")
def statue():
    return vc.load_dataset(SAMPLE / "dataset")


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("method", ["nearest", "barycentric", pytest.param("depth", marks=pytest.mark.slow)])
def test_relight_matches_numpy(statue, device, method):
    lights = vc.load_lights(SAMPLE / "truth" / "near_1.json") + vc.load_lights(SAMPLE / "truth" / "several.json")
    ref = vc.relight(statue, lights, method=method)
    got = TorchRelighter(statue, device).relight(lights, method=method)[0].cpu().numpy()
    assert np.allclose(got, ref, rtol=TORCH_REL, atol=TORCH_REL * ref.max())


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("method", ["barycentric", pytest.param("depth", marks=pytest.mark.slow)])
def test_8bit_store_stays_8bit_and_matches_numpy(statue, device, method):
    import dataclasses

    from vidcomp.dataset.stack import Stack8
    ds8 = dataclasses.replace(statue, images=Stack8.encode(statue.images))
    lights = vc.load_lights(SAMPLE / "truth" / "near_1.json")
    ref = vc.relight(ds8, lights, method=method)
    r = TorchRelighter(ds8, device)
    assert r.stack.dtype == torch.uint8
    got = r.relight(lights, method=method)[0].cpu().numpy()
    assert np.allclose(got, ref, rtol=TORCH_REL, atol=TORCH_REL * ref.max())


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("transfer", ["srgb", "linear"])
def test_composite_matches_numpy(device, transfer):
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    obj = (rng.random((40, 50, 3)) * 1.2).astype(np.float32)
    bg = rng.random((40, 50, 3)).astype(np.float32)
    alpha = rng.random((40, 50)).astype(np.float32)
    region = rng.random((40, 50)) > 0.3
    ref = composite_fused(frame, obj, bg, 0.01, alpha, region, transfer=transfer)
    t = lambda a: torch.as_tensor(a, device=device)  # noqa: E731
    got = torch_composite(t(frame), t(obj), t(bg), 0.01, t(alpha), t(region), transfer=transfer).cpu().numpy()
    assert_images_close(got, ref, threshold=0, fail_fraction=COMPOSITE_FRACTION, hard_limit=COMPOSITE_LEVELS,
                        name=f"torch_composite_{device}_{transfer}")
    assert np.array_equal(got[~region], frame[~region])


def test_device_choice():
    assert resolve_device("cpu") == "cpu"
    assert resolve_device("auto") in ("cpu", "cuda")
    if not torch.cuda.is_available():
        with pytest.raises(vc.InputError, match="no CUDA device"):
            resolve_device("cuda")
    with pytest.raises(vc.InputError, match="valid: cpu, cuda, auto"):
        resolve_device("tpu")


def test_compositor_on_torch_matches_numpy():
    from vidcomp.pipeline import Compositor
    ds = vc.load_dataset(SAMPLE / "dataset")
    bg = vc.load_dataset(ds.background)
    lights = load_lights_jsonl(SAMPLE / "video" / "lights.jsonl")
    frames = list(open_source(str(SAMPLE / "video" / "frames" / "%04d.png")))
    ref = Compositor(ds, bg, method="barycentric")
    got = Compositor(ds, bg, method="barycentric", device="cpu")
    got.relighters = (TorchRelighter(ds, "cpu"), TorchRelighter(got.bg, "cpu"))   # torch on the CPU build
    for i in (0, 12):
        a, b = ref.frame(frames[i], lights[i]), got.frame(frames[i], lights[i])
        assert_images_close(b, a, threshold=0, fail_fraction=COMPOSITE_FRACTION, hard_limit=COMPOSITE_LEVELS,
                            name=f"torch_compositor_{i:04d}")


@pytest.mark.slow
@pytest.mark.parametrize("device", DEVICES)
def test_depth_geometry_on_the_device_matches_the_cpu_kernel(device, phong10, phong_scene):
    """The device tests every triangle at once; the CPU kernel walks.  Same triangles, same weights,
    on near, far, directional and Lambertian-area lights, a light outside the sampled region (the
    CPU path projects those pixels) and pixels without depth."""
    import copy

    from vidcomp.relight.kernels import depth_weights
    from vidcomp.relight.lightset import expand_lights, light_set
    from vidcomp.synthetic import angles_to_dirs
    c, r = phong_scene.center, phong_scene.light_radius
    lights = [vc.PointLight(c + 0.3 * r * angles_to_dirs(12.0, 40.0), 1.0),
              vc.PointLight(c + 3.0 * r * angles_to_dirs(-50.0, 20.0), 9.0),
              vc.DirectionalLight(angles_to_dirs(30.0, 75.0), 1.0),
              vc.PointLight(c + r * angles_to_dirs(0.0, -60.0), 1.0),   # below the sampled quarter sphere
              vc.AreaLight(c + 0.5 * r * angles_to_dirs(-20.0, 50.0), [0.05, 0, 0], [0, 0.05, 0], 1.0,
                           emission="lambertian")]
    ds = copy.copy(phong10)
    ds.images = phong10.images.astype(np.float16).view(np.uint16)  # as packed: the device holds float16
    pts = phong10.points.copy()
    pts[10:14, 20:60] = np.nan
    ds.__dict__["points"] = pts
    la = light_set(ds.triangulation, expand_lights(ds.triangulation, lights), 1)
    ref_i, ref_w, _ = depth_weights(ds.triangulation.geometry, la, ds.points)
    got_i, got_w = (t.cpu().numpy() for t in TorchRelighter(ds, device).depth_geometry(la)[:2])
    same = (got_i == ref_i).all(-1)
    assert same.mean() > EDGE_TIE_FRACTION                      # ties on shared edges may name the neighbour
    assert np.allclose(got_w[same], ref_w[same], rtol=DEVICE_WEIGHTS_REL, atol=DEVICE_WEIGHTS_ABS * ref_w.max())
    ref = vc.relight(ds, lights, method="depth")
    got = TorchRelighter(ds, device).relight(lights, method="depth")[0].cpu().numpy()
    assert np.allclose(got, ref, rtol=TORCH_REL, atol=TORCH_REL * ref.max())
