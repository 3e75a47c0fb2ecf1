"""The one mapping of a source's device clock onto engine time (systems.capture.SourceClock):
monotone, never after the arrival, re-anchored when the engine skips time or the device
clock jumps, and a recording's frames at exactly their own spacing."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.systems.capture import SourceClock


@given(st.lists(st.tuples(st.floats(0.0, 0.05), st.floats(0.0, 0.02), st.floats(-0.5, 0.0)), min_size=2, max_size=200),
       st.floats(-1e5, 1e5))
@settings(max_examples=100, deadline=None)
def test_mapped_times_rise_and_never_pass_the_arrival(steps, offset):
    """Whatever the latency and however the engine's relation to the wall clock moves (a
    stall skips up to half a second at a time), mapped times rise and never pass the arrival
    by more than the slack (an engine that falls back by less than it moves no frame)."""
    cm = SourceClock()
    t_dev, last, arrival, relation = 0.0, -np.inf, -np.inf, 0.0
    for dt, latency, skip in steps:
        t_dev += dt + 1e-4
        relation += skip
        arrival = max(arrival + skip, t_dev + offset + latency + relation)
        t, shift = cm.map(t_dev, arrival, relation)
        assert t is not None
        last += shift
        assert t <= arrival + cm.slack + 1e-9 and t >= last - 1e-9
        last = t


def test_out_of_order_refused_and_a_restart_starts_a_new_anchor_after_the_old_frames():
    cm = SourceClock()
    assert cm.map(10.0, 100.0, 0.0) == (100.0, 0.0)
    assert cm.map(10.1, 100.12, 0.0)[0] == pytest.approx(100.1)  # the first sample had the least delay
    assert cm.map(10.05, 100.13, 0.0) == (None, 0.0)  # older than the last: out of order
    assert cm.map(10.1, 100.14, 0.0) == (None, 0.0)  # a duplicate
    assert cm.refused == 2
    t, shift = cm.map(0.5, 100.2, 0.0)  # the device restarted its clock
    assert cm.resets == 1 and shift == 0.0 and t == pytest.approx(100.2, abs=1e-9)
    t2, _ = cm.map(0.6, 100.3, 0.0)
    assert t2 == pytest.approx(100.3, abs=1e-9)
    t3, _ = cm.map(50.0, 100.4, 0.0)  # a jump forward far beyond the time that passed
    assert cm.resets == 2 and t3 == pytest.approx(100.4)


def test_when_the_engine_skips_time_the_newest_frame_stays_just_arrived():
    """A 0.9 s pause of which the engine ran only 0.25 s: engine − wall moves by −0.65 s. The
    earlier frames move with it, and the next frame maps to its arrival, not 0.65 s later."""
    cm = SourceClock()
    for k in range(30):
        t, shift = cm.map(k / 30, 5.0 + k / 30, 0.0)
        assert shift == 0.0
    before = t
    t, shift = cm.map(30 / 30 + 0.9, 5.0 + 1.0 + 0.9 - 0.65, -0.65)
    assert shift == pytest.approx(-0.65) and cm.anchors == 1
    assert t == pytest.approx(5.0 + 1.9 - 0.65)
    assert t - (before + shift) == pytest.approx(0.9 + 1 / 30, abs=1e-9)  # spaced as the device sent
    # Catching up (engine − wall moves back up) moves them forward again.
    t, shift = cm.map(2.0, 5.0 + 2.0, 0.0)
    assert shift == pytest.approx(0.65) and t == pytest.approx(7.0)


def test_a_recorded_source_keeps_its_first_offset_exactly():
    cm = SourceClock()
    cm.anchor(0.0, 2.5)
    times = [cm.map(k / 11, 2.5 + k / 11 + (k % 3) * 0.004)[0] for k in range(50)]  # polled on ticks
    np.testing.assert_allclose(times, 2.5 + np.arange(50) / 11, rtol=0, atol=1e-12)
