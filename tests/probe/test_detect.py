"""Light detection against synthetic probes with known truth (directions, intensities)."""

import math

import numpy as np
import pytest
from tolerances import PROBE

from vidcomp.composite import encode_u8
from vidcomp.probe.detect import MAX_LIGHTS, LightDetector
from vidcomp.probe.synthetic import fisheye_lens, render_probe


def _random_dirs(n, rng, min_sep=10.0, max_off_axis=92.0):
    out = []
    while len(out) < n:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        if math.degrees(math.acos(d[2])) < max_off_axis and all(
                math.degrees(math.acos(np.clip(d @ e, -1, 1))) > min_sep for e in out):
            out.append(d)
    return out


def _match(dets, d):
    best = min(dets, key=lambda x: -float(x.direction @ d))
    return best, math.degrees(math.acos(np.clip(best.direction @ d, -1, 1)))


def _assert_relative(dets, ref, lights, bounds):
    """Each (direction, intensity) of ``lights`` is detected within PROBE's max_deg, its intensity relative to
    ``ref``'s within its bound of the true ratio (``ref`` the brightest, intensity 1)."""
    for (d, inten), bound in zip(lights, bounds):
        det, e = _match(dets, d)
        assert e < PROBE["max_deg"]
        ratio = float(det.intensity.mean() / ref.intensity.mean()) / inten
        assert abs(ratio - 1) < bound, (inten, ratio)


@pytest.mark.parametrize("model", ["fisheye", "omnidir"])
def test_directions_and_relative_intensities(model):
    lens = fisheye_lens(model=model)
    rng = np.random.default_rng(5)
    dirs = _random_dirs(8, rng)
    ints = rng.uniform(0.3, 2.0, len(dirs))
    frame = render_probe(lens, list(zip(dirs, ints)), rng=rng)
    dets = LightDetector(lens).detect(frame)
    assert len(dets) == len(dirs)
    errs, ratio = [], []
    for d, i in zip(dirs, ints):
        det, e = _match(dets, d)
        errs.append(e)
        ratio.append(det.intensity.mean() / i)
    ratio = np.array(ratio) / np.mean(ratio)
    assert np.mean(errs) < PROBE["mean_deg"] and np.max(errs) < PROBE["max_deg"]
    assert np.all(np.abs(ratio - 1) < PROBE["rel_intensity"])


def test_close_lights_stay_apart_and_outside_circle_is_ignored():
    lens = fisheye_lens()
    a = np.array([0.3, -0.2, 0.93])
    a /= np.linalg.norm(a)
    axis = np.cross(a, [0, 0, 1.0])
    axis /= np.linalg.norm(axis)
    b = a * math.cos(math.radians(3)) + np.cross(axis, a) * math.sin(math.radians(3))
    frame = render_probe(lens, [(a, 1.0), (b, 0.7)], spread_deg=0.5)
    lens.circle = (lens.image_circle()[0], 316.0)  # the circle the lens is made to fill (190 degrees)
    frame[2:6, 2:6] = 50.0  # a bright corner outside the image circle
    dets = LightDetector(lens).detect(frame)
    assert len(dets) == 2
    assert _match(dets, a)[1] < PROBE["max_deg"] and _match(dets, b)[1] < PROBE["max_deg"]


def test_no_light_and_saturated_lights():
    lens = fisheye_lens()
    assert LightDetector(lens).detect(render_probe(lens, [])) == []
    d = np.array([0.2, -0.4, 0.9])
    d /= np.linalg.norm(d)
    e = np.array([-0.5, 0.1, 0.86])
    e /= np.linalg.norm(e)
    lin = render_probe(lens, [(d, 2.0), (e, 1.0)], spread_deg=1.2, exposure=0.02)
    u8 = encode_u8(lin, "srgb")
    clipped = np.any(u8 >= 255, axis=2)
    assert clipped.any()
    from vidcomp.composite import decode_u8
    dets = LightDetector(lens).detect(decode_u8(u8, "srgb"), clipped)
    assert len(dets) == 2 and all(x.saturated for x in dets)
    r = _match(dets, d)[0].intensity.mean() / _match(dets, e)[0].intensity.mean()
    assert abs(r / 2.0 - 1) < PROBE["rel_intensity_saturated"]


def test_extended_source_is_not_one_point():
    lens = fisheye_lens()
    c = np.array([0.0, -0.5, 0.87])
    c /= np.linalg.norm(c)
    # a "window": many overlapping lobes over ~20 degrees
    lights = []
    for du in np.linspace(-0.15, 0.15, 9):
        for dv in np.linspace(-0.1, 0.1, 7):
            lights.append((c + np.array([du, dv, 0]), 0.05))
    dets = LightDetector(lens).detect(render_probe(lens, lights, spread_deg=1.5))
    assert len(dets) >= 4 and all(x.extended for x in dets)


def test_damaged_frames_stop_at_the_light_budget():
    """Blocks of garbage (a decoder's concealment: flat blocks and noise) stop the search at max_lights + 1
    detections, in one component or many, so a damaged frame costs about what a real one does."""
    lens = fisheye_lens(size=256)
    rng = np.random.default_rng(3)
    frame = np.zeros((256, 256, 3), np.float32)
    for by in range(40, 216, 8):   # a grid of flat 6x6 blocks: each one light, one peak per plateau
        for bx in range(40, 216, 8):
            frame[by:by + 6, bx:bx + 6] = rng.uniform(0.2, 1.0)
    dets = LightDetector(lens, max_lights=20).detect(frame)
    assert len(dets) == 21
    assert len(LightDetector(lens).detect(frame)) == MAX_LIGHTS + 1
    noise = rng.uniform(0.0, 1.0, (256, 256, 3)).astype(np.float32)   # one wide component: an extended grid
    assert len(LightDetector(lens, max_lights=5).detect(noise)) <= 6


def _same_lights(a, b):
    """Two detections of one frame: the same lights, in the same order, to float rounding."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert math.degrees(math.acos(np.clip(x.direction @ y.direction, -1, 1))) < 1e-4
        assert np.allclose(x.intensity, y.intensity, rtol=1e-4) and x.extended == y.extended


def test_the_device_path_finds_the_same_lights():
    """Filter, threshold and labels through kornia (here torch on the CPU, as CI has no GPU): the lights of
    the OpenCV path, on point lights (one clipped, with glare), a close pair, and a window."""
    pytest.importorskip("kornia")
    lens = fisheye_lens()
    rng = np.random.default_rng(11)
    dirs = _random_dirs(6, rng)
    c = np.array([0.0, -0.5, 0.87])
    window = [(c + np.array([du, dv, 0]), 0.05) for du in np.linspace(-0.15, 0.15, 9)
              for dv in np.linspace(-0.1, 0.1, 7)]
    frames = [render_probe(lens, list(zip(dirs, rng.uniform(0.3, 2.0, len(dirs)))), rng=rng),
              render_probe(lens, [(dirs[0], 40.0), (dirs[1], 0.5)], rng=rng),  # clipped core, its glow
              render_probe(lens, window, spread_deg=1.5)]
    cpu, device = LightDetector(lens), LightDetector(lens, device="torch-cpu")
    for frame in frames:
        clipped = frame.max(axis=2) >= 1.0
        _same_lights(cpu.detect(frame, clipped), device.detect(frame, clipped))
    assert device.detect(np.zeros_like(frames[0])) == []


def _moffat_probe(lens, lights, *, fwhm=3.0, beta=2.5, exposure=1.0, room=0.01):
    """An 8-bit sRGB probe of point lights blurred by a Moffat PSF in pixel space (a shape the detector does
    not model): each light's image energy is its intensity over the solid angle its pixel sees."""
    w, h = lens.size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    img = np.full((h, w), room)
    for d, inten in lights:
        (pu, pv), = lens.project(np.asarray(d, float)[None])
        step = 0.5
        a = lens.unproject(np.array([[pu - step, pv], [pu + step, pv], [pu, pv - step], [pu, pv + step]]))
        omega = np.linalg.norm(np.cross(a[1] - a[0], a[3] - a[2]))  # steradians per pixel there
        iu, iv = int(np.floor(pu)), int(np.floor(pv))
        fu, fv = pu - iu, pv - iv
        for du, dv, wt in ((0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)), (0, 1, (1 - fu) * fv), (1, 1, fu * fv)):
            img[iv + dv, iu + du] += exposure * inten / omega * wt
    alpha = fwhm / (2 * math.sqrt(2 ** (1 / beta) - 1))
    r = np.arange(-40, 41, dtype=float)
    rr = np.hypot(*np.meshgrid(r, r))
    psf = (1 + (rr / alpha) ** 2) ** -beta
    import cv2
    lin = cv2.filter2D(img, -1, psf / psf.sum(), borderType=cv2.BORDER_CONSTANT)
    return encode_u8(np.repeat(lin[..., None], 3, axis=2).astype(np.float32), "srgb")


def test_clipped_close_pair_and_a_dim_light_keep_their_ratios():
    """A clipped pair 6 degrees apart and a dim unclipped light, through a Moffat PSF: each light's intensity
    relative to the brightest within 0.1 (the median ring ratio read the pair's dimmer light 1.2-1.6 times
    too bright: its rings hold the brighter one's glow)."""
    from vidcomp.composite import decode_u8
    lens = fisheye_lens(size=320)
    a = np.array([0.5, -0.3, 0.81])
    a /= np.linalg.norm(a)
    axis = np.cross(a, [0, 0, 1.0])
    axis /= np.linalg.norm(axis)
    b = a * math.cos(math.radians(6)) + np.cross(axis, a) * math.sin(math.radians(6))
    c = np.array([-0.2, 0.25, 0.95])
    c /= np.linalg.norm(c)
    truth = [(a, 1.0), (b, 0.4), (c, 0.02)]
    u8 = _moffat_probe(lens, truth, exposure=0.03)
    clipped = np.any(u8 >= 255, axis=2)
    assert clipped.sum() > 20  # both lights of the pair clip
    dets = LightDetector(lens).detect(decode_u8(u8, "srgb"), clipped)
    assert len(dets) == 3
    ref = _match(dets, a)[0]
    assert ref.saturated and _match(dets, b)[0].saturated and not _match(dets, c)[0].saturated
    _assert_relative(dets, ref, truth[1:], [PROBE["rel_intensity"]] * 2)


def test_a_lossy_probe_keeps_its_clipped_cores(tmp_path):
    """H.264 decodes a clipped core with ringing below the top code; its clipped pixels are still clipped (a
    core read as partly unclipped puts the glow's rings inside it)."""
    import av

    from vidcomp.probe.frames import probe_frames
    lens = fisheye_lens(size=320)
    a = np.array([0.5, -0.3, 0.81])
    u8 = _moffat_probe(lens, [(a / np.linalg.norm(a), 1.0)], exposure=0.03)
    exact = np.any(u8 >= 255, axis=2)
    path = tmp_path / "probe.mp4"
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=24)
        s.width, s.height, s.pix_fmt = 320, 320, "yuv420p"
        s.options = {"crf": "23"}
        for _ in range(3):
            for p in s.encode(av.VideoFrame.from_ndarray(u8, format="rgb24")):
                out.mux(p)
        for p in s.encode():
            out.mux(p)
    frames, _, _ = probe_frames(str(path))
    _, clipped = next(frames)
    assert np.mean(clipped[exact]) > 0.95 and clipped.sum() < 2 * exact.sum()


def _round_source_probe(lens, lights, radius_deg, exposure, sub=4, room=0.005):
    """An 8-bit sRGB probe of round sources (disks ``radius_deg`` in radius, each of total power its
    intensity) cast through the lens ``sub`` x ``sub`` rays a pixel, blurred by a Gaussian core with a wide
    lobe (a tenth of the energy) in pixel space."""
    import cv2
    w, h = lens.size
    off = (np.arange(sub) + 0.5) / sub - 0.5
    u, v = np.meshgrid(np.arange(w * sub) / sub, np.arange(h * sub) / sub)
    u, v = u + off[0], v + off[0]
    dirs = lens.unproject(np.stack([u, v], -1).reshape(-1, 2))
    rad = np.zeros(len(dirs))
    cap = 2 * math.pi * (1 - math.cos(math.radians(radius_deg)))  # the disk's solid angle
    for d, inten in lights:
        inside = np.nan_to_num(dirs @ d) >= math.cos(math.radians(radius_deg))
        rad[inside] += inten / cap
    lin = rad.reshape(h, sub, w, sub).mean(axis=(1, 3)) * exposure + room
    lin = 0.9 * cv2.GaussianBlur(lin, (0, 0), 1.0) + 0.1 * cv2.GaussianBlur(lin, (0, 0), 6.0)
    return encode_u8(np.repeat(lin[..., None], 3, axis=2).astype(np.float32), "srgb")


def test_round_sources_near_the_image_circle_keep_their_ratios():
    """Lamps are not points: a disk 1.5 degrees in radius is drawn round at a fisheye's centre and stretched
    along the image circle near its edge, so there its glow is wider.  Two clipped lights (at 10 and 80
    degrees from the axis) and a dim unclipped one keep their intensities relative to the brightest."""
    from tolerances import PROBE_ROUND_SOURCES

    from vidcomp.composite import decode_u8
    lens = fisheye_lens(size=320)

    def at(theta, phi):
        t, p = math.radians(theta), math.radians(phi)
        return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])

    truth = [(at(10, 30), 1.0), (at(80, 200), 0.7), (at(45, 110), 0.02)]
    u8 = _round_source_probe(lens, truth, 1.5, exposure=0.05)
    clipped = np.any(u8 >= 255, axis=2)
    dets = LightDetector(lens).detect(decode_u8(u8, "srgb"), clipped)
    assert len(dets) == 3
    ref = _match(dets, truth[0][0])[0]
    assert ref.saturated and _match(dets, truth[1][0])[0].saturated and not _match(dets, truth[2][0])[0].saturated
    _assert_relative(dets, ref, truth[1:], [PROBE_ROUND_SOURCES["edge"], PROBE_ROUND_SOURCES["dim"]])
