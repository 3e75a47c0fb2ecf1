"""A ranking with fewer entries than were asked for offers each entry again with its branches
paired another way: the performer's other side (mirror flipped), else the next-best pairing.
The ranked entries themselves are unchanged, and every offer binds."""
from __future__ import annotations

from itertools import permutations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.matching.abstraction import abstract_tree, simplify_source
from animesh.systems.matching.ranking import (
    as_view,
    bindable_branches,
    bindable_pairs,
    chains_for,
    character_positions,
    frame_positions,
    match_pairs_for_replay,
    rank,
)
from animesh.systems.matching.runner_up import runner_up_pairing
from animesh.systems.retarget import chains as retarget
from support.paths import data_file

FOX_WALK = "animation/fox_walk_animation.glb"


def _naive_scores(root, tips, proj, src, unit):
    """Per permutation of range(m) (itertools order): sum of pair cosines and of squared
    differences, written out pair by pair."""
    d3 = tips - root
    v = d3 @ proj.T
    l2 = np.linalg.norm(v, axis=1)
    l3 = np.linalg.norm(d3, axis=1)
    u = np.array([v[k] / l2[k] if l2[k] > 0.05 * l3[k] and l2[k] > 0 else np.zeros(2) for k in range(len(v))])
    v = v / l2.max()
    out = []
    for p in permutations(range(len(src))):
        out.append((sum(float(unit[i] @ u[p[i]]) for i in range(len(src))),
                    sum(float(np.sum((src[i] - v[p[i]]) ** 2)) for i in range(len(src)))))
    return out


def _best(scored, skip=None):
    keys = [(-round(s / 1e-9), round(d / 1e-9), k) for k, (s, d) in enumerate(scored) if k != skip]
    return min(keys)[2]


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 4), st.integers(0, 2**31 - 1))
def test_the_runner_up_is_the_other_sides_best_pairing_or_else_the_next_best(m, seed):
    rng = np.random.default_rng(seed)
    root = rng.normal(size=3)
    tips = root + rng.normal(size=(m, 3))
    proj = as_view(rng.normal(size=3) + np.array([0.0, 0.0, 3.0])).matrix()
    s3 = rng.normal(size=(m, 2))
    src = s3 / np.linalg.norm(s3, axis=1).max()
    unit = s3 / np.linalg.norm(s3, axis=1, keepdims=True)
    perms = np.array(list(permutations(range(m))), np.int64)
    seen = _naive_scores(root, tips, proj, src, unit)
    best = _best(seen)
    flipped = _naive_scores(root, tips, proj, src * [-1, 1], unit * [-1, 1])
    p, score, err, other_side = runner_up_pairing(root[None], tips, np.array([0, m]), 0, tuple(range(m)), proj,
                                                  src, unit, perms, best)
    if _best(flipped) != best:
        assert other_side and p == _best(flipped)
        assert np.isclose(score, flipped[p][0]) and np.isclose(err, flipped[p][1])
    else:
        assert not other_side and p == _best(seen, skip=best)
        assert np.isclose(score, seen[p][0]) and np.isclose(err, seen[p][1])


def test_the_fox_walk_on_the_fox_offers_its_own_legs_after_the_mirrored_ones():
    # The walk's skeleton is the Fox's own: one sub-tree fits. Match 0 is seen in the mirror
    # (the performer's left leg drives the leg on the screen's left, the Fox's right one);
    # match 1 is the other side, each leg driving its namesake, and it binds.
    clip = load_stream(str(data_file(FOX_WALK)))
    character = load_target(str(data_file("gltf/Fox.glb")))
    first = dict(map(lambda p: (p[0][-1], p[1][-1]), match_pairs_for_replay(clip, character, 0)))
    other = match_pairs_for_replay(clip, character, 1)
    assert first["b_LeftFoot02_018"] == "b_RightFoot02_022"
    assert {s[-1]: t[-1] for s, t in other}["b_LeftFoot02_018"] == "b_LeftFoot02_018"
    assert all(s[-1] == t[-1] for s, t in other)
    retarget.bind_clip_chains(character, clip, other)


def test_runner_ups_follow_the_ranked_entries_unchanged_and_bind():
    clip = load_stream(str(data_file("bvhio_example.bvh")))
    character = load_target(str(data_file("pybvh_standard_skeleton.bvh")))
    sk, src_sk = character.skeleton, clip.skeleton
    pos = character_positions(character)
    h = abstract_tree(pos, sk.parent)
    source = simplify_source(frame_positions(clip, 0), src_sk.parent, src_sk.names)
    ok = bindable_branches(h, sk.parent, pos)
    exact = rank(h, source, "front", top=1, bindable=ok)
    more = rank(h, source, "front", top=5, bindable=ok)
    assert exact.count == more.count == 1 and len(exact.matches) == 1
    assert more.matches[0] == exact.matches[0]
    again = more.matches[1:]
    assert again and all(m.runner_up in ("other side", "next best") for m in again)
    assert [m.rank for m in again] == list(range(1, 1 + len(again)))
    assert all(m.subset == exact.matches[0].subset and m.pairs != exact.matches[0].pairs for m in again)
    assert len({m.key() for m in more.matches}) == len(more.matches)
    assert any("another way" in n for n in more.notes)
    # A caller that wants only the ranked sub-trees (the kiosk, every frame) gets no runner-ups.
    assert rank(h, source, "front", top=5, bindable=ok, runner_ups=False).matches == exact.matches
    for m in again:
        pairs = bindable_pairs([([src_sk.names[i] for i in s], [sk.names[i] for i in t])
                                for s, t in chains_for(m, source, sk.parent, pos)], sk)
        retarget.bind_clip_chains(load_target(str(data_file("pybvh_standard_skeleton.bvh"))), clip, pairs)
