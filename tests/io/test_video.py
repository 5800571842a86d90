"""Video sources: a live source's prefetching."""

import numpy as np


def test_live_source_drops_to_latest_and_counts():
    """A live source faster than processing: the oldest waiting frames are dropped and counted."""
    import time
    from fractions import Fraction

    from vidcomp.io.video import Prefetcher, VideoSource

    def gen():
        for i in range(200):
            yield np.full((4, 4, 3), i % 256, np.uint8)
    pre = Prefetcher(VideoSource("live", 4, 4, Fraction(30), None, True, gen(), None), depth=2)
    got = []
    for f in pre:
        got.append(int(f[0, 0, 0]))
        time.sleep(0.002)
    pre.close()
    assert pre.dropped > 0 and len(got) + pre.dropped == 200
    assert got == sorted(got) and got[-1] == 199   # order kept, the latest frame arrives
