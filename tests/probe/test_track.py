"""Tracking detected lights across frames: identities and smoothing."""

import numpy as np
from tolerances import TRACK_SMOOTHING

from vidcomp.probe.detect import LightDetector
from vidcomp.probe.synthetic import fisheye_lens, render_probe
from vidcomp.probe.track import LightTracker


def test_tracking_identities_hold_and_smoothing():
    lens = fisheye_lens()
    det = LightDetector(lens)
    tr = LightTracker(fps=30)
    rng = np.random.default_rng(2)
    ids, jitter_raw, jitter_out = [], [], []
    base = np.array([0.1, -0.3, 0.95])
    for k in range(30):
        moving = np.array([-0.6 + 0.02 * k, 0.0, 0.8])
        still = base + rng.normal(0, 0.0015, 3)  # jitter of about 0.1 degree
        lights = [(still, 1.0)] + ([] if k == 15 else [(moving, 0.8)])  # the moving one vanishes at frame 15
        out = tr.update(det.detect(render_probe(lens, lights, rng=rng)))
        assert len(out) == 2  # held through the gap: no popping
        ids.append(sorted(o.ident for o in out))
        s = min(out, key=lambda o: -float(o.direction @ (base / np.linalg.norm(base))))
        jitter_out.append(s.direction)
        jitter_raw.append(still / np.linalg.norm(still))
    assert all(i == ids[0] for i in ids)
    assert np.std(np.array(jitter_out)[10:], 0).sum() < TRACK_SMOOTHING * np.std(np.array(jitter_raw)[10:], 0).sum()
