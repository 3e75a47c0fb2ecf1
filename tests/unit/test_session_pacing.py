"""The session's one pacing policy: ``Session.frame(wall_delta)`` runs the ticks due, at most
the clock's ``max_steps``; what a long frame skips is counted in telemetry."""
import copy

import pytest

from animesh.app.session.core import Session
from animesh.engine.clock import MAX_STEPS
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
        assert s.frame(1.0) == MAX_STEPS  # a second-long frame (a stall): eight ticks, the rest skipped
        skipped = 1.0 - MAX_STEPS * s.dt
        assert tel.counters["ticks_dropped"] == round(skipped / s.dt)
        assert s.loop.clock.dropped_time == pytest.approx(skipped)
        assert s.time == pytest.approx((4 + MAX_STEPS) * s.dt)
    finally:
        s.close()
