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


def test_a_video_without_a_decodable_frame_is_an_error_not_an_empty_success():
    """The frame loop raises (exit 2 through the CLI) and the sink discards its output."""
    from fractions import Fraction

    import pytest

    from vidcomp import InputError
    from vidcomp.io.video import VideoSource
    from vidcomp.pipeline import composite_video

    class Sink:
        closed_ok = None

        def write(self, frame):
            raise AssertionError("nothing to write")

        def close(self, ok=True):
            Sink.closed_ok = ok
    source = VideoSource("broken.mp4", 8, 6, Fraction(24), None, False, iter([]))
    with pytest.raises(InputError, match="broken.mp4: has no decodable frame"):
        composite_video(object(), source, [[]], Sink(), progress=False)
    assert Sink.closed_ok is False
