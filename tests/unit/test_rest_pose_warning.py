"""Joint-by-joint driving warns in one line when the stream's nodes do not rest in the bind pose."""
from __future__ import annotations

import dataclasses

import numpy as np

from animesh.app.replay import resolve_pairs
from animesh.scenes.gltf_import import load_gltf
from animesh.systems.retarget.joints import rest_pose_warning
from support.paths import data_file

FOX = str(data_file("gltf/Fox.glb"))


def test_an_animation_whose_nodes_rest_in_a_frame_of_its_motion_is_warned_about():
    asset = load_gltf(FOX, animation="Walk")
    fox, clip = asset.character, next(iter(asset.clips.values()))
    pairs = resolve_pairs(fox, clip, [])
    assert pairs and rest_pose_warning(fox, clip, pairs) is None  # the file's nodes rest in the bind pose
    # The same walk as a file whose nodes rest in one of its frames (as an exported run can).
    moved = clip.skeleton.copy()
    k = clip.frame_count // 2
    moved.rest_rotation = np.array(clip.local_rotations[k])
    resting = dataclasses.replace(clip, skeleton=moved)
    line = rest_pose_warning(fox, resting, pairs)
    assert line is not None and "\n" not in line and "bind pose" in line
    assert float(line.split("°")[0].split()[-1]) > 10.0
