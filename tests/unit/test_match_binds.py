"""Every match a user is offered binds: chains that run child→parent are bound reversed, paths
that cannot be bound are not ranked, and a --match past the candidates says how many there are."""
from __future__ import annotations

import numpy as np
import pytest

from animesh.components.character import Character
from animesh.devices.bvh import read_bvh
from animesh.engine.errors import UserError
from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.fk import forward_kinematics
from animesh.systems.matching.ranking import (
    MatchState,
    bindable_pairs,
    candidate_count_phrase,
    character_positions,
    frame_positions,
    match_pairs_for_replay,
    path_direction,
)
from animesh.systems.retarget import chains as retarget
from support.paths import WALK, data_file
from test_retarget import _chain_skeleton


def _angle(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_a_source_path_against_parent_to_child_drives_a_chain_bone_for_bone():
    # Hand up to the shoulder runs child→parent in the walk; a chain resting where that path
    # rests (hand first) must point each bone where the path's bone points, frame by frame.
    clip = read_bvh(WALK)
    path = ["LeftHand", "LeftForeArm", "LeftArm", "LeftShoulder"]
    sk = clip.skeleton
    idx = [sk.index(n) for n in path]
    assert path_direction(sk.parent, idx) == -1
    rest = forward_kinematics(sk)[0][idx]
    target = Character("column", _chain_skeleton([f"t{i}" for i in range(len(path))], rest,
                                                  np.random.default_rng(3)))
    retarget.bind_clip_chains(target, clip, [(path, target.skeleton.names)])
    wp_t, _ = retarget.pose_at(target, clip.times - clip.times[0])
    wp_s, _ = forward_kinematics(sk, None, clip.local_rotations, clip.local_translations)
    src = wp_s[:, idx[1:]] - wp_s[:, idx[:-1]]
    err = _angle(np.diff(wp_t, axis=1), src)
    assert err.max() < 1e-4, err.max()
    # The path does move (else the check says nothing).
    assert _angle(src, np.diff(rest, axis=0)[None]).max() > 0.05


def test_a_path_that_is_no_chain_of_bones_is_refused():
    clip = read_bvh(WALK)
    with pytest.raises(ValueError, match="not a bone"):
        retarget.track_from_clip(clip, ["Head", "Hips"])


def test_a_target_chain_that_runs_up_is_bound_reversed_with_its_source():
    fox = load_target(str(data_file("gltf/Fox.glb")))
    sk = fox.skeleton
    up = ["b_Hip_01", "b_Root_00", "_rootJoint"]
    assert path_direction(sk.parent, [sk.index(n) for n in up]) == -1
    (s, t), = bindable_pairs([(["a", "b", "c"], up)], sk)
    assert t == up[::-1] and s == ["c", "b", "a"]
    assert path_direction(sk.parent, [sk.index(n) for n in t]) == 1


SOURCES = ["pybvh_fixture_full_precision_frame_time.bvh", "bvhpython_test_mocapbank.bvh",
           "bvhpython_test_freebvh.bvh", "pybvh_bvh_test2.bvh", WALK.name]
TARGETS = ["squid", "gltf/Fox.glb", "animation/mixamo_freebvh_animation.glb"]


@pytest.mark.slow
@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("target", TARGETS)
def test_every_ranked_candidate_binds_and_moves_its_target_chain(source, target):
    clip = load_stream(str(data_file(source)))
    character = load_target(target if target == "squid" else str(data_file(target)))
    sk = character.skeleton
    state = MatchState(sk.parent, character_positions(character), clip.skeleton.parent,
                       target_names=sk.names, source_names=clip.skeleton.names, top=4)
    state.rank_frame(frame_positions(clip, 0))
    assert state.matches, state.ranking.notes
    for m in state.matches:
        pairs = bindable_pairs(state.selection_chains(m), sk)
        fresh = load_target(target if target == "squid" else str(data_file(target)))
        retarget.bind_clip_chains(fresh, clip, pairs)
        for _, t in pairs:
            assert path_direction(sk.parent, [sk.index(n) for n in t]) == 1


def test_match_past_the_candidates_says_how_many_in_good_grammar():
    assert candidate_count_phrase(1) == "there is only 1 candidate"
    assert candidate_count_phrase(3) == "there are only 3 candidates"
    assert candidate_count_phrase(0) == "there are no candidates"
    # The mocapbank's upper body has one place on this skeleton with three branches: it is
    # offered once as ranked and once with the performer's other side.
    clip = load_stream(str(data_file("bvhio_example.bvh")))
    character = load_target(str(data_file("pybvh_standard_skeleton.bvh")))
    first, other = match_pairs_for_replay(clip, character, 0), match_pairs_for_replay(clip, character, 1)
    assert first and other and sorted(t for _, t in first) == sorted(t for _, t in other) and first != other
    with pytest.raises(UserError, match=r"--match 2: there are only 2 candidates \(--match 0…1\)"):
        match_pairs_for_replay(clip, character, 2)


def test_a_target_whose_joints_sit_at_one_point_is_said_to_have_no_length_not_to_be_end_on():
    from animesh.systems.matching.abstraction import abstract_tree, simplify_source
    from animesh.systems.matching.ranking import rank

    clip = read_bvh(WALK)
    source = simplify_source(frame_positions(clip, 0), clip.skeleton.parent, clip.skeleton.names)
    parent = np.array([-1, 0, 1])
    flat = rank(abstract_tree(np.zeros((3, 3)), parent), source, "front")
    assert any("sit at one point" in n for n in flat.notes)
    assert not any("end-on" in n for n in flat.notes)
    # The same chain pointing at the front camera is end-on from there, and says so.
    toward = rank(abstract_tree(np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, 2.0]]), parent), source, "front")
    assert any("seen entirely end-on" in n for n in toward.notes)
    assert not any("sit at one point" in n for n in toward.notes)
