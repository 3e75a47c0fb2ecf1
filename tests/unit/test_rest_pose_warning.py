"""Joint-by-joint driving warns in one line when the stream's nodes do not rest in the bind pose."""
from __future__ import annotations

import dataclasses

import numpy as np

from animesh.app.replay import replay_batch, resolve_pairs
from animesh.components import quat
from animesh.scenes.gltf_import import load_gltf
from animesh.systems.retarget.joints import rest_pose_warning
from support.paths import data_file

FOX = str(data_file("gltf/Fox.glb"))


def test_an_animation_whose_nodes_rest_in_a_frame_of_its_motion_is_warned_about():
    asset = load_gltf(FOX, animation="Walk")
    fox, clip = asset.character, next(iter(asset.clips.values()))
    pairs = resolve_pairs(fox, clip, [])
    assert pairs and rest_pose_warning(fox, clip, pairs) is None  # the file's nodes rest in the bind pose
    # The same walk as a file whose nodes rest in one of its frames (as an exported run can):
    # the same motion, the rest moved to frame k and the keys written relative to it.
    moved = clip.skeleton.copy()
    k = clip.frame_count // 2
    full = quat.multiply(clip.skeleton.rest_rotation[None], clip.local_rotations)
    moved.rest_rotation = np.array(full[k])
    resting = dataclasses.replace(clip, skeleton=moved,
                                  local_rotations=quat.multiply(quat.conjugate(full[k])[None], full))
    line = rest_pose_warning(fox, resting, pairs)
    assert line is not None and "\n" not in line and "bind pose" in line
    assert float(line.split("°")[0].split()[-1]) > 10.0


def test_a_same_rig_animation_resting_in_a_frame_plays_as_made():
    # Names and offsets agree, so the character's bind pose is the rest: the walk resting in
    # its frame k poses the Fox exactly as the walk resting in the bind pose does.
    asset = load_gltf(FOX, animation="Walk")
    clip = next(iter(asset.clips.values()))
    moved = clip.skeleton.copy()
    k = clip.frame_count // 2
    full = quat.multiply(clip.skeleton.rest_rotation[None], clip.local_rotations)
    moved.rest_rotation = np.array(full[k])
    resting = dataclasses.replace(clip, skeleton=moved,
                                  local_rotations=quat.multiply(quat.conjugate(full[k])[None], full))
    poses = []
    for c in (clip, resting):
        fox = load_gltf(FOX).character
        fox.tracks = list(fox.tracks)
        res, _ = replay_batch(fox, c, resolve_pairs(fox, c, []), root_motion="off")
        poses.append(res["world_positions"])
    assert any("bind pose" in n for n in fox.meta.get("_notes", []))
    size = np.ptp(poses[0].reshape(-1, 3), axis=0).max()
    assert np.abs(poses[1] - poses[0]).max() < 1e-6 * size
    # Without a bind pose to go by (no skin) the resting file poses the Fox visibly otherwise.
    bare = load_gltf(FOX).character
    bare.skin, bare.tracks = None, list(bare.tracks)
    res, _ = replay_batch(bare, resting, resolve_pairs(bare, resting, []), root_motion="off")
    assert np.abs(res["world_positions"] - poses[0]).max() > 0.05 * size
