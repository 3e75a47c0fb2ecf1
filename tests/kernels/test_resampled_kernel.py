"""The resampled-node kernels (`resample_nodes_kernel`, `sample_nodes_kernel`, behind
systems.retarget.chains.NodePack) against the float64 twin systems.reference.sample_bindings, and bit
for bit against the direct sampling kernel, on random and real inputs."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.systems import reference as ref
from animesh.systems.retarget import chains as retarget
from support.tracks import random_rows, random_track, same_rotations


def _chained(rows):
    """Make consecutive rows share nodes, as chain bindings do (the kernel reuses the sample)."""
    rows = rows.copy()
    for i in range(1, len(rows)):
        if rows["track"][i] == rows["track"][i - 1] and i % 2:
            rows["u0"][i] = rows["u1"][i - 1]
            rows["u1"][i] = max(rows["u1"][i], rows["u0"][i])
            rows["time_offset"][i] = rows["time_offset"][i - 1]
    return rows


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 4), st.integers(1, 12), st.integers(1, 20))
def test_resampled_nodes_match_the_reference_and_the_direct_kernel(seed, n_tracks, n_rows, n_clock):
    rng = np.random.default_rng(seed)
    tracks = [random_track(rng, int(rng.integers(1, 9)), int(rng.integers(2, 7))) for _ in range(n_tracks)]
    rows = _chained(random_rows(rng, n_rows, n_tracks, tracks, 5))
    t_end = max(tr.times[-1] for tr in tracks)
    clock = np.concatenate([[-0.2, t_end + 0.3], tracks[0].times[:2], rng.uniform(-0.1, t_end + 0.1, n_clock)])
    got = retarget.NodePack(rows, tracks).sample(clock, 5)
    same_rotations(got, ref.sample_bindings(clock, rows, tracks, 5), 1e-9)
    assert np.array_equal(got, retarget._run_sampling(clock, rows, tracks, 5))


def test_walk_on_the_squid_matches_the_reference_and_the_direct_kernel(walk_clip, small_squid):
    ch = small_squid
    retarget.bind_clip_chains(ch, walk_clip, ch.default_binds)
    clock = np.linspace(-0.1, walk_clip.duration + 0.1, 97)
    got = retarget.animation_at(ch, clock)
    assert np.array_equal(got, retarget._run_sampling(clock, ch.bindings, ch.tracks, ch.skeleton.joint_count))
    same_rotations(got[::8], ref.sample_bindings(clock[::8], ch.bindings, ch.tracks, ch.skeleton.joint_count), 1e-9)


def test_the_pack_follows_a_rebind(walk_clip, small_squid):
    """animation_at rebuilds its resampled nodes when the bindings change (a new binding
    array), so an edit is never sampled from stale nodes."""
    ch = small_squid
    retarget.bind_clip_chains(ch, walk_clip, ch.default_binds[:1])
    before = retarget.animation_at(ch, 1.0)
    retarget.bind_clip_chains(ch, walk_clip, ch.default_binds[1:])
    after = retarget.animation_at(ch, 1.0)
    j = ch.skeleton.index("tentacle1_0")
    assert np.allclose(before[j], [0, 0, 0, 1]) and not np.allclose(after[j], [0, 0, 0, 1])
