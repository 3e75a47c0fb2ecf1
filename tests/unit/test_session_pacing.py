"""The session's one pacing policy: ``Session.frame(wall_delta)`` runs the ticks due, at most
MAX_CATCH_UP seconds of them; what a long frame skips is counted in telemetry; a hook runs
between ticks and may end the frame."""
import copy

import pytest

from animesh.app.session.core import MAX_CATCH_UP, Session
from animesh.systems.editing.log import EditLog


def test_frames_run_the_ticks_due_and_count_what_a_long_frame_skips(small_squid, walk_path):
    s = Session()
    try:
        s.open_log(EditLog(copy.deepcopy(small_squid)))
        assert s.execute("source", {"stream": str(walk_path)})["ok"]
        assert s.frame(0.5) == 1 and s.next_tick == 1  # the first frame is tick 0
        assert s.frame(3 * s.dt) == 3 and s.next_tick == 4
        tel = s.loop.schedule.telemetry
        assert tel.counters["ticks_dropped"] == 0
        catch_up = round(MAX_CATCH_UP / s.dt)
        assert s.frame(0.1) == 12  # a slow frame (a tenth of a second) catches up all its ticks
        assert s.frame_end(1.0) == pytest.approx((16 + catch_up - 1) * s.dt)  # asked, not run
        assert s.next_tick == 16
        assert s.frame(1.0) == catch_up  # a second-long frame (a stall): a quarter second, the rest skipped
        skipped = 1.0 - catch_up * s.dt
        assert tel.counters["ticks_dropped"] == round(skipped / s.dt)
        assert s.loop.clock.dropped_time == pytest.approx(skipped)
        assert s.time == pytest.approx((16 + catch_up) * s.dt)
    finally:
        s.close()


def test_a_hook_runs_between_ticks_and_can_end_the_frame(small_squid, walk_path):
    s = Session()
    try:
        s.open_log(EditLog(copy.deepcopy(small_squid)))
        assert s.execute("source", {"stream": str(walk_path)})["ok"]
        seen = []
        assert s.frame(0.0, after_tick=lambda: seen.append(s.next_tick)) == 1
        assert s.frame(5 * s.dt, after_tick=lambda: seen.append(s.next_tick)) == 5
        assert seen == [1, 2, 3, 4, 5, 6]  # after tick 0, then after each of the five
        assert s.frame(5 * s.dt, after_tick=lambda: s.next_tick == 8) == 2  # ended after tick 7
        assert s.next_tick == 8
        scripted = Session()
        try:  # the digest of poses is per tick whichever way the ticks ran
            scripted.open_log(EditLog(copy.deepcopy(small_squid)))
            assert scripted.execute("source", {"stream": str(walk_path)})["ok"]
            for _ in range(8):
                scripted.step()
            assert scripted.poses_sha256() == s.poses_sha256()
        finally:
            scripted.close()
    finally:
        s.close()
