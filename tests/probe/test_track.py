"""Tracking detected lights across frames: identities, holds at the predicted direction, no lag."""

import numpy as np
from tolerances import TRACK_HOLD_DEG

from vidcomp.probe.detect import LightDetector
from vidcomp.probe.synthetic import fisheye_lens, render_probe
from vidcomp.probe.track import LightTracker


def test_tracking_identities_hold_and_no_lag():
    lens = fisheye_lens()
    det = LightDetector(lens)
    tr = LightTracker(fps=30)
    rng = np.random.default_rng(2)
    ids = []
    base = np.array([0.1, -0.3, 0.95])
    for k in range(30):
        moving = np.array([-0.6 + 0.02 * k, 0.0, 0.8])  # about 1.4 degrees a frame
        lights = [(base, 1.0)] + ([] if k == 15 else [(moving, 0.8)])  # the moving one vanishes at frame 15
        found = det.detect(render_probe(lens, lights, rng=rng))
        out = tr.update(found)
        assert len(out) == 2  # held through the gap: no popping
        ids.append(sorted(o.ident for o in out))
        if k == 15:  # held where the light is now (constant velocity), not where it was seen last
            held = max(out, key=lambda o: float(o.direction @ (moving / np.linalg.norm(moving))))
            err = np.degrees(np.arccos(np.clip(held.direction @ (moving / np.linalg.norm(moving)), -1, 1)))
            assert err < TRACK_HOLD_DEG, err
        else:  # every direction is the frame's own detection: tracking adds no lag
            got = sorted(tuple(np.round(o.direction, 12)) for o in out)
            want = sorted(tuple(np.round(d.direction, 12)) for d in found)
            assert got == want
    assert all(i == ids[0] for i in ids)
