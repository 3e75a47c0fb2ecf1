"""Root motion: the source hips' travel moves the target, copied or scaled; off changes nothing."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.app.replay import replay_batch, resolve_pairs
from animesh.devices.bvh import read_bvh
from animesh.scenes.gltf_import import load_gltf
from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.fk import forward_kinematics
from animesh.systems.retarget import chains as retarget
from animesh.systems.retarget.root_motion import KEY, root_translations, shift_positions, source_travel
from support.paths import WALK, data_file


def _squid_walk(mode):
    clip = load_stream(str(WALK))
    squid = load_target("squid")
    squid.tracks = list(squid.tracks)
    pairs = resolve_pairs(squid, clip, [])
    res, _ = replay_batch(squid, clip, pairs, root_motion=mode)
    return squid, clip, res


def test_root_motion_off_gives_the_poses_of_rotations_alone_bit_for_bit():
    squid, clip, res = _squid_walk("off")
    assert KEY not in squid.meta
    anim = retarget.animation_at(squid, res["times"])
    wp, wr = forward_kinematics(squid.skeleton, squid.modeling, anim)
    assert np.array_equal(res["world_positions"], wp) and np.array_equal(res["world_rotations"], wr)


def test_a_walk_walks_the_squid_scaled_by_hip_height():
    squid, clip, res = _squid_walk(None)
    off = _squid_walk("off")[2]
    rm = squid.meta[KEY]
    assert rm["mode"] == "scale" and rm["source_joint"] == "Hips"
    travel = source_travel(clip, clip.skeleton.index("Hips"))
    # The walk goes somewhere (the CMU walk's hips travel along the floor) ...
    assert np.linalg.norm(travel[-1, [0, 2]]) > 10 * np.ptp(travel[:, 1])
    # ... and the whole squid goes with it, rotations as without root motion.
    moved = res["world_positions"] - off["world_positions"]
    np.testing.assert_allclose(moved, np.broadcast_to(moved[:, :1], moved.shape), atol=1e-9)
    np.testing.assert_array_equal(res["world_rotations"], off["world_rotations"])
    src_hip = forward_kinematics(clip.skeleton)[0]
    height = src_hip[clip.skeleton.index("Hips"), 1] - src_hip[:, 1].min()
    tgt = forward_kinematics(squid.skeleton, squid.modeling)[0]
    scale = (tgt[squid.skeleton.roots()[0], 1] - tgt[:, 1].min()) / height
    assert rm["scale"] == pytest.approx(scale)
    t_end = clip.times[-1] - clip.times[0]
    i = int(np.argmin(np.abs(res["times"] - t_end)))
    np.testing.assert_allclose(moved[i, 0], travel[-1] * scale, atol=1e-6 * np.abs(travel).max())


def test_a_walk_onto_its_own_skeleton_copies_the_hips_path():
    clip = read_bvh(WALK)
    target = load_target(str(WALK))
    target.tracks = list(target.tracks)
    pairs = resolve_pairs(target, clip, [])
    res, _ = replay_batch(target, clip, pairs)
    assert target.meta[KEY]["mode"] == "copy"
    h = clip.skeleton.index("Hips")
    src = forward_kinematics(clip.skeleton, None, clip.local_rotations, clip.local_translations)[0][:, h]
    frames = np.rint((res["times"]) / np.mean(np.diff(clip.times))).astype(int).clip(0, clip.frame_count - 1)
    rest = forward_kinematics(target.skeleton, target.modeling)[0][h]
    # Hips where the file has them (relative to where each starts), to the file's rounding.
    got = res["world_positions"][:, h] - res["world_positions"][0, h]
    np.testing.assert_allclose(got[::40], (src[frames] - src[0])[::40], atol=2e-3 * np.abs(src - src[0]).max())
    walked = np.linalg.norm((src[-1] - src[0])[[0, 2]])
    assert walked > 10 * abs(rest[1] - src[0, 1]) + 1e-9 or walked > 1.0
    assert np.linalg.norm(got[-1, [0, 2]]) == pytest.approx(walked, rel=1e-2)


def test_an_animation_onto_the_rig_it_was_made_for_puts_every_skinned_joint_where_the_file_does():
    # The Fox's walk sits its hips lower than the bind pose from the first frame on: played onto
    # the Fox, each joint that carries skin is where the file's own node transforms put it (what
    # Blender shows), the first frame's offset included, not only the travel after it.
    fox_path = str(data_file("gltf/Fox.glb"))
    clip = next(iter(load_gltf(fox_path, animation="Walk").clips.values()))
    fox = load_gltf(fox_path).character
    fox.tracks = list(fox.tracks)
    res, _ = replay_batch(fox, clip, resolve_pairs(fox, clip, []))
    assert fox.meta[KEY]["mode"] == "copy"
    own = forward_kinematics(clip.skeleton, None, clip.local_rotations, clip.local_translations)[0]
    frames = np.rint((res["times"]) / np.mean(np.diff(clip.times))).astype(int)
    on_frame = np.abs(res["times"] - clip.times[frames.clip(0, clip.frame_count - 1)] + clip.times[0]) < 1e-6
    skinned = np.unique(np.asarray(fox.skin.joints)[np.asarray(fox.skin.weights) > 0])
    names = [fox.skeleton.names[j] for j in skinned]
    src = [clip.skeleton.index(n) for n in names]
    got = res["world_positions"][on_frame][:, skinned]
    want = own[frames[on_frame]][:, src]
    height = np.ptp(forward_kinematics(fox.skeleton, fox.modeling)[0][:, 1])
    hips = clip.skeleton.index("b_Hip_01")
    rest_hips = forward_kinematics(fox.skeleton, fox.modeling)[0][fox.skeleton.index("b_Hip_01")]
    assert np.linalg.norm(own[0, hips] - rest_hips) > 0.02 * height  # the file's hips start off the bind pose
    assert on_frame.sum() >= 10 and np.abs(got - want).max() < 0.005 * height


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-50, 50, allow_nan=False)] * 3), min_size=2, max_size=12),
       st.floats(0.01, 10), st.floats(0.0, 1.0))
def test_root_translations_move_every_joint_as_the_replay_shift_does(travel, scale, when):
    # The export's form (root local translations through FK) and the replay's (every world
    # position shifted) are one motion.
    squid = load_target("squid")
    t = np.linspace(0.0, 1.0, len(travel))
    squid.meta = dict(squid.meta, **{KEY: {"mode": "scale", "source_joint": "Hips", "scale": scale,
                                           "times": t.tolist(), "travel": [list(p) for p in travel]}})
    times = np.array([0.0, when, 1.0])
    wp, _ = forward_kinematics(squid.skeleton, squid.modeling, None, root_translations(squid, times))
    base, _ = forward_kinematics(squid.skeleton, squid.modeling)
    np.testing.assert_allclose(wp, shift_positions(squid, times, np.broadcast_to(base, wp.shape)), atol=1e-9)
    np.testing.assert_allclose(wp[-1] - base, np.broadcast_to(np.array(travel[-1]) * scale, base.shape), atol=1e-9)


def test_chain_retargeting_onto_the_same_rig_scales_the_travel_by_one():
    # The Fox walk bound onto the Fox by matching (chains, so "scale"): the Fox's root node sits
    # on the floor, so its hips are what the walk's hips are measured against, and the travel
    # is the file's own (it was 1.41 times it, the Fox's whole height over the walk's hips).
    from animesh.systems.matching.ranking import match_pairs_for_replay
    from animesh.systems.retarget.root_motion import attach_root_motion

    clip = load_stream(str(data_file("animation/fox_walk_animation.glb")))
    fox = load_target(str(data_file("gltf/Fox.glb")))
    pairs = match_pairs_for_replay(clip, fox, 0)
    note = attach_root_motion(fox, clip, pairs)
    assert fox.meta[KEY]["mode"] == "scale" and "scale" in note
    assert abs(fox.meta[KEY]["scale"] - 1.0) < 0.02


def test_a_hip_on_the_floor_compares_whole_heights_on_both_sides():
    from animesh.systems.retarget.root_motion import hip_scale

    body = np.array([[0, 1.0, 0], [0, 0.0, 0], [0, 1.7, 0]])        # hips, a foot, the head
    floor_root = np.array([[0, 0.0, 0], [0, 3.4, 0], [0, 2.0, 0]])  # a root on the floor, 3.4 tall
    assert hip_scale(body, 0, floor_root, 0) == pytest.approx(3.4 / 1.7)
    tall = body * 2.0
    assert hip_scale(body, 0, tall, 0) == pytest.approx(2.0)        # hips over hips
