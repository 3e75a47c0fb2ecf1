"""Matching as a system: ingest keeps each source's newest frame and world pose in the World;
the match system ranks only when a new frame arrived there, and nothing wraps the source."""
import copy

import numpy as np

from animesh.app.session.core import Session
from animesh.systems import match_system as ms
from animesh.systems.capture import capture_of
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.live import source_world_pose
from support.animation_files import MIXAMO_BVH


def test_a_30_hz_stream_is_ranked_once_per_frame_not_per_tick(small_squid):
    s = Session()
    try:
        s.open_log(EditLog(copy.deepcopy(small_squid)))
        assert s.execute("source", {"stream": str(MIXAMO_BVH)})["ok"]
        s.step()
        assert s.execute("match", {})["ok"]
        state = s.world.resource(ms.RESOURCE)
        ranked_before = len(state.tick_seconds)
        cap = capture_of(s.world, s.se)
        frames_before = cap.total
        for _ in range(120):  # one second of 120 Hz ticks
            s.step()
        new_frames = cap.total - frames_before
        assert 28 <= new_frames <= 32  # the stream's 30 frames a second
        assert len(state.tick_seconds) - ranked_before == new_frames  # one ranking per new frame
        # The World's copy of the newest frame is its world pose, as the source's skeleton gives it.
        wp, _ = source_world_pose(s.source.topology.skeleton, cap.latest)
        np.testing.assert_allclose(cap.world_pos, wp, atol=1e-12)
        assert "poll" not in vars(s.source)  # no system replaced the source's method
    finally:
        s.close()
