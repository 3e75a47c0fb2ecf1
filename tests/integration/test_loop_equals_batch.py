"""One sampling: the tick path (``replay --loop``, a session's ticks) and the batch path
(``replay``) pose every stream kind the same, sparse glTF keys included, and a take recorded
in a session from a sparse stream is as smooth as the stream (interpolated, not held)."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from animesh.app import replay
from animesh.app.session.core import Session, pose_rows
from animesh.components.character import Character
from animesh.devices.bvh import read_bvh
from animesh.scenes.gltf_export import glb_bytes, glb_document, poses_from_clip, resample
from animesh.scenes.loaders import load_stream, parse_bind
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.chains import pose_at
from support.animation_files import MIXAMO_BVH

TENTACLE = ",".join(f"tentacle0_{i}" for i in range(12))
MIXAMO_ARM = "mixamorig:LeftArm,mixamorig:LeftForeArm,mixamorig:LeftHand"


@pytest.fixture(scope="module")
def sparse_glb(tmp_path_factory):
    """The Mixamo-named motion keyed 11 times a second (a PlayCanvas-like animation pack)."""
    clip = read_bvh(MIXAMO_BVH)
    ch = Character("mixamo", clip.skeleton)
    doc, binary = glb_document(ch, resample(poses_from_clip(ch, clip), 11.0), name="sparse")
    path = tmp_path_factory.mktemp("sparse") / "sparse.glb"
    path.write_bytes(glb_bytes(doc, binary))
    return f"{path}#sparse"


def _both(squid, clip, pairs):
    b, _ = replay.replay_batch(copy.deepcopy(squid), clip, pairs)
    loop, _ = replay.replay_loop(copy.deepcopy(squid), clip, pairs)
    np.testing.assert_array_equal(b["times"], loop["times"])
    return b, loop


def _assert_same(b, loop, names, tip="tentacle0_11"):
    assert np.abs(b["world_positions"] - loop["world_positions"]).max() <= 1e-9
    d = np.minimum(np.abs(b["world_rotations"] - loop["world_rotations"]).max(-1),
                   np.abs(b["world_rotations"] + loop["world_rotations"]).max(-1))
    assert d.max() <= 1e-9
    # The tentacle moved: the agreement is not that of two rest poses.
    assert np.ptp(b["world_positions"][:, names.index(tip)], axis=0).max() > 0.05


def test_sparse_gltf_keys_loop_equals_batch(small_squid, sparse_glb):
    clip = load_stream(sparse_glb)
    assert (len(clip.times) - 1) / clip.duration == pytest.approx(11.0, rel=0.05)
    b, loop = _both(small_squid, clip, [parse_bind(f"{MIXAMO_ARM}={TENTACLE}")])
    _assert_same(b, loop, small_squid.skeleton.names)


def test_a_30_hz_bvh_loop_equals_batch(small_squid):
    clip = read_bvh(MIXAMO_BVH)
    assert clip.meta.get("frame_time", 1 / 30) == pytest.approx(1 / 30, rel=1e-3)
    b, loop = _both(small_squid, clip, [parse_bind(f"{MIXAMO_ARM}={TENTACLE}")])
    _assert_same(b, loop, small_squid.skeleton.names)


def test_a_120_hz_stream_loop_equals_batch(small_squid, walk_clip):
    b, loop = _both(small_squid, walk_clip, small_squid.default_binds)
    _assert_same(b, loop, small_squid.skeleton.names)


def test_a_take_from_a_sparse_stream_is_as_smooth_as_the_stream(small_squid, sparse_glb):
    """Recorded in a session, the take plays what the batch replay of the stream shows at the
    same stream times, between the 11 keys a second too (held keys would be off by a tenth
    of the squid's height)."""
    s = Session()
    try:
        s.open_log(EditLog(copy.deepcopy(small_squid)))
        for do, args in (("source", {"stream": sparse_glb, "root_motion": "off"}),
                         ("bind", {"pairs": [f"{MIXAMO_ARM}={TENTACLE}"]})):
            assert s.execute(do, args)["ok"]
        for _ in range(12):
            s.step()
        assert s.execute("record_start")["ok"]
        seen = []
        for _ in range(150):
            s.step()
            seen.append((s.next_tick - 1, s.timeline.playhead, pose_rows(s)[0]))
        assert s.execute("record_stop")["ok"]
        ch = s.character
    finally:
        s.close()
    names = ch.skeleton.names
    tip = names.index("tentacle0_11")
    b, _ = replay.replay_batch(copy.deepcopy(small_squid), load_stream(sparse_glb),
                               [parse_bind(f"{MIXAMO_ARM}={TENTACLE}")], root_motion="off")  # as the session's source
    ticks = np.array([k for k, _, _ in seen])
    playheads = np.array([p for _, p, _ in seen])
    take_tip = pose_at(ch, playheads)[0][:, tip]
    stream_tip = b["world_positions"][ticks, tip]
    assert np.abs(take_tip - stream_tip).max() <= 1e-3
    # The session showed the same while it recorded.
    np.testing.assert_allclose(np.array([p[tip] for *_, p in seen]), stream_tip, atol=1e-9)
    assert np.ptp(take_tip, axis=0).max() > 0.05
