"""vidcomp lights on probes rendered independently of vidcomp (../shared/data/probes; skipped when absent).

Their lens models, PSFs (a Gaussian core with two glare lobes), noise, hot pixels and window are the other
renderer's, not this package's: the test scores detection as the data's README does (Hungarian matching on
the angle, gated at 3 degrees).
"""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from tolerances import PROBE_INDEPENDENT_MAX_DEG, PROBE_INDEPENDENT_MEAN_DEG, PROBE_INDEPENDENT_RATIO

from vidcomp.probe import ProbeStage, load_lens

PROBES = Path(__file__).resolve().parents[3] / "shared" / "data" / "probes"


def _score(case, track):
    truth = [json.loads(line) for line in (case / "truth.jsonl").read_text().splitlines() if line.strip()]
    stage = ProbeStage(str(case / "frames" / "%04d.png"), load_lens(case / "lens.yaml"), track=track)
    misses = false = 0
    angles, ratios = [], []
    for i, dets, _ in stage.detections():
        true = np.array([t["direction"] for t in truth[i]["lights"] if t.get("visible", True)]).reshape(-1, 3)
        points = [d for d in dets if not d.extended]  # a window's grid samples are allowed (spec 3.1)
        dd = np.array([d.direction for d in points]).reshape(-1, 3)
        ang = np.degrees(np.arccos(np.clip(true @ dd.T, -1, 1))) if len(true) and len(dd) else np.zeros((0, 0))
        r, c = linear_sum_assignment(np.where(ang <= 3.0, ang, 1e6)) if ang.size else ([], [])
        ok = [(a, b) for a, b in zip(r, c) if ang[a, b] <= 3.0]
        misses += len(true) - len(ok)
        false += len(dd) - len(ok)
        angles += [ang[a, b] for a, b in ok]
        if len(ok) >= 2:  # each light's intensity against the frame's brightest, detected over true
            ti = [t["intensity"] for t in truth[i]["lights"] if t.get("visible", True)]
            ref = max(ok, key=lambda ab: ti[ab[0]])
            di = {b: float(np.mean(points[b].intensity)) for _, b in ok}
            ratios += [abs(di[b] / di[ref[1]] / (ti[a] / ti[ref[0]]) - 1) for a, b in ok if (a, b) != ref]
    return misses, false, np.array(angles), np.array(ratios)


@pytest.mark.skipif(not PROBES.is_dir(), reason="independent probes not present")
@pytest.mark.parametrize("name", ["moving_fisheye", "pairs_omnidir"])
def test_independent_probes(name):
    """Hot pixels are never lights, pairs 4.5-6 degrees apart are two lights, a window is no spray of point
    lights, and tracking neither loses a light nor adds lag to a moving one."""
    case = PROBES / name
    m0, f0, a0, r0 = _score(case, track=False)
    m1, f1, a1, _ = _score(case, track=True)
    assert m0 == 0 and f0 == 0, (m0, f0)
    assert m1 == 0 and f1 <= 1, (m1, f1)  # a pair that jumps away may leave one held frame
    assert a0.mean() < PROBE_INDEPENDENT_MEAN_DEG[name] and a0.max() < PROBE_INDEPENDENT_MAX_DEG
    assert a1.mean() <= a0.mean() + 1e-9 and a1.max() <= a0.max() + 1e-9
    assert r0.mean() < PROBE_INDEPENDENT_RATIO, r0.mean()  # clipped lights' relative intensities
