"""A steady-state tick of the squid allocates no memory that scales with its vertices or with
the length of the session (tracemalloc: every Python and numpy allocation is traced)."""
from __future__ import annotations

import numpy as np
import pytest

from animesh.app.replay import build_world
from animesh.benchmarks.bench_core import frame_allocations
from animesh.devices.clip_source import ClipSource
from animesh.scenes.squid import build_squid

WARM_FRAMES = 4300  # past the telemetry windows (4096 per series): they are full from here on
MEASURED = 1500


def _tick_memory(vertices: int, walk_clip):
    """(largest transient bytes of one frame, net bytes kept over MEASURED frames) of the squid
    driven by the looping walk, one fixed step and a skinned pose per frame."""
    sq = build_squid(vertices)
    world, loop, ce = build_world(sq, ClipSource(walk_clip, loop=True), sq.default_binds)
    peaks, kept = frame_allocations(loop, MEASURED, warm=WARM_FRAMES)
    assert world.table("vertices").columns["out"].shape[0] == sq.skin.vertex_count
    return int(peaks.max()), int(kept)


@pytest.mark.slow
def test_a_steady_state_tick_allocates_nothing_that_grows(walk_clip):
    small_peak, small_kept = _tick_memory(2000, walk_clip)
    large_peak, large_kept = _tick_memory(12000, walk_clip)
    # One vertex array of the small squid is 2000 x 24 = 48 kB: a tick's transient memory is a
    # fraction of that, and the same for six times the vertices (views, small temporaries).
    assert small_peak < 32_000
    assert abs(large_peak - small_peak) < 2_000, (small_peak, large_peak)
    # Over 1500 more ticks nothing accumulates (bounded windows, sliding live tracks): one
    # object of 32 bytes kept per tick would be 48 kB. What may still be filling holds a few kB
    # whenever it fills: the source frames in flight, and the last 8 ticks over budget (how many
    # ticks go over depends on the machine, so that window can fill during the measurement).
    assert small_kept < 8_000 and large_kept < 8_000, (small_kept, large_kept)
