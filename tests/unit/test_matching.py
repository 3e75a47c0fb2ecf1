"""Match ranking (paper §4.2, DESIGN §4): invariances, self-matches, counts, degenerate cases,
the live-loop state and the ``animesh match`` command."""
from __future__ import annotations

import json
from math import comb
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from animesh.benchmarks.trees import mirror_across_screen, random_tree
from animesh.devices import joint_sets
from animesh.engine.errors import UserError
from animesh.systems.matching.abstraction import abstract_tree, simplify_source
from animesh.systems.matching.ranking import (
    MatchState,
    View,
    as_view,
    chains_for,
    frame_positions,
    rank,
    suggest_view,
)
from support.paths import WALK, data_file

DATA = Path(__file__).resolve().parents[1] / "data"


def v_source():
    """Two straight arms of equal length in the screen plane: a 2-branch source."""
    parent = np.array([-1, 0, 1, 0, 3])
    pos = np.array([[0, 0, 0], [-0.5, -0.3, 0], [-1.0, -0.6, 0], [0.6, -0.1, 0], [1.2, -0.2, 0]], float)
    return parent, pos


def keys(r):
    return [(m.level, m.root, m.subset, m.pairs) for m in r.matches]


def bvh(name):
    from animesh.devices.bvh import read_bvh
    return read_bvh(data_file(name))


# --- invariances -----------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.integers(5, 200), st.integers(0, 10_000),
       st.tuples(*[st.floats(-1e3, 1e3)] * 3), st.floats(1e-3, 1e3),
       st.sampled_from(["front", "side", "top", "0.3,-0.5,-0.8"]))
def test_ranking_invariant_to_translating_and_scaling_the_target(n, seed, shift, scale, view):
    parent, pos = random_tree(n, seed)
    sp, spos = v_source()
    src = simplify_source(spos, sp)
    a = rank(abstract_tree(pos, parent), src, view, top=None)
    b = rank(abstract_tree(pos * scale + np.array(shift), parent), src, view, top=None)
    assert a.count == b.count
    np.testing.assert_allclose(a.scores, b.scores, atol=1e-7)
    assert keys(a) == keys(b)


@settings(max_examples=60, deadline=None)
@given(st.integers(5, 200), st.integers(0, 10_000), st.integers(2, 4),
       st.floats(1e-2, 1e2), st.integers(0, 10_000), st.booleans(), st.booleans())
def test_target_containing_the_source_shape_ranks_it_first(n, seed, m, scale, where, equal, mirror):
    # A star source with m one-bone arms in random screen directions, of equal or of random
    # unequal lengths (for m = 2 a chain, rooted at its middle when the arms are equal); a
    # scaled copy of it hangs off a random joint of a random tree. Seen in a mirror (mirror on)
    # the source's own shape is its mirror image, so that is the copy grafted then; without
    # the mirror, the shape itself.
    rng = np.random.default_rng(seed + 1)
    ang = np.sort(rng.uniform(0, 2 * np.pi, m))
    lengths = np.ones(m) if equal else rng.uniform(0.3, 1.0, m)
    arms = np.stack([np.cos(ang), np.sin(ang), np.zeros(m)], 1) * lengths[:, None]
    assume(np.min(np.linalg.norm(arms[:, None] - arms[None], axis=2) + 9 * np.eye(m)) > 0.05)
    spos = np.concatenate([[np.zeros(3)], arms])
    sparent = np.array([-1] + [0] * m)
    src = simplify_source(spos, sparent)
    # A two-arm chain is re-rooted at its joint nearest the centre: the star's own root only if
    # that is still the middle joint.
    assume(src.root == 0)
    assert src.m == m
    parent, pos = random_tree(n, seed)
    at = where % n
    # If the rest of the tree is one bare chain ending at the graft, step 1 folds all of it into
    # one more leaf of the copy's root, and the copy is no longer a sub-tree of its own.
    deg = np.bincount(np.concatenate([parent[1:], np.arange(1, n)]), minlength=n)
    assume(deg.max() >= 3 or deg[at] == 2)
    base = len(pos)
    shape = mirror_across_screen(spos, as_view("front").matrix()[0]) if mirror else spos
    copy = pos[at] + np.array([0.0, 0.0, 3.0]) + shape * scale
    tparent = np.concatenate([parent, [at], np.where(sparent[1:] >= 0, sparent[1:] + base, -1)])
    tpos = np.concatenate([pos, copy])
    r = rank(abstract_tree(tpos, tparent), src, "front", top=3, mirror=mirror)
    top = r.matches[0]
    assert top.root == base
    assert top.score == pytest.approx(m, abs=1e-9)       # the best a score can be
    assert top.length_error == pytest.approx(0.0, abs=1e-9)
    # Source arm i pairs with the copy of arm i.
    for i, t in top.pairs:
        assert top.candidate.branches[t].tip - base == src.branches[i].tip


REAL = ["cmu_12_01_walk.bvh", "dme_xia_neutral_01_000.bvh", "bvhpython_test_mocapbank.bvh",
        "pybvh_bvh_test3.bvh", "pybvh_standard_skeleton.bvh", "bvhio_example.bvh"]


CASES = [(n, v) for n in REAL for v in ("front", "side", "top")]


@pytest.mark.parametrize("mirror", [False, True])
def test_copy_scores_exactly_its_self_score(mirror):
    # Every pair of the copy (its mirror image when the source is seen in a mirror) is parallel:
    # its score is the number of source branches that are not seen end-on (those contribute 0),
    # with no length error.
    clip = bvh("bvhpython_test_mocapbank.bvh")
    sk = clip.skeleton
    pos = frame_positions(clip, clip.frame_count // 2)
    src = simplify_source(pos, sk.parent, sk.names)
    copy = mirror_across_screen(pos, View().matrix()[0]) if mirror else pos
    r = rank(abstract_tree(copy * 7 - 3, sk.parent), src, "front", top=None, mirror=mirror)
    own = [m for m in r.matches if m.root == src.root]
    from animesh.systems.matching.ranking import source_vectors
    _, l2, l3 = source_vectors(src, View().matrix())
    seen = int(np.sum(l2 > 0.05 * l3))
    assert seen == src.m >= 2
    assert own and own[0].score == pytest.approx(seen, abs=1e-12)
    assert own[0].length_error == pytest.approx(0.0, abs=1e-12)
    assert r.matches[0].root == src.root


@pytest.mark.parametrize("mirror", [False, True])
@pytest.mark.parametrize("name, view", CASES)
def test_real_skeleton_finds_its_own_pose_first_anywhere_at_any_scale(name, view, mirror):
    clip = bvh(name)
    sk = clip.skeleton
    frame = clip.frame_count // 2
    pos = frame_positions(clip, frame)
    src = simplify_source(pos, sk.parent, sk.names)
    # The same pose (seen in a mirror: its mirror image in this view), shrunk and moved,
    # grafted onto the end of a random tree.
    shape = pos - pos[0]
    if mirror:
        shape = mirror_across_screen(shape, as_view(view).matrix()[0])
    parent, tree = random_tree(120, 5)
    base = len(tree)
    tparent = np.concatenate([parent, np.where(sk.parent >= 0, sk.parent + base, 7)])
    tpos = np.concatenate([tree, shape * 0.01 + tree[7] + 0.2])
    r = rank(abstract_tree(tpos, tparent), src, view, top=2, mirror=mirror)
    top = r.matches[0]
    assert top.root == src.root + base
    assert [top.candidate.branches[t].tip - base for _, t in top.pairs] == [b.tip for b in src.branches]


def test_mixamo_hand_ranks_itself_before_its_mirror_hand():
    # Under a raw dot-product metric (DESIGN §4 says why not) the mirror hand, whose longer fingers line up
    # with the shorter ones, outscored the hand itself; with cosines the hand comes first. (The
    # metric, not the mirror, is under test: the source is compared as the camera sees it.)
    clip = bvh("bvhpython_test_freebvh.bvh")
    sk = clip.skeleton
    pos = frame_positions(clip, 0)
    # The whole body's source is its hips (the longest sub-tree): the hand is chosen by its joints.
    hand = [sk.names[i] for i in sk.subtree(sk.index("mixamorig:LeftHand"))]
    assert sk.names[simplify_source(pos, sk.parent, sk.names).root] == "mixamorig:Hips"
    src = simplify_source(pos, sk.parent, sk.names, hand)
    r = rank(abstract_tree(pos, sk.parent), src, "front", top=2, mirror=False)
    assert sk.names[src.root] == "mixamorig:LeftHand"
    assert sk.names[r.matches[0].root] == "mixamorig:LeftHand"
    assert r.matches[0].score == pytest.approx(src.m, abs=1e-9)
    assert [p for p in r.matches[0].pairs] == [(i, i) for i in range(src.m)]
    assert r.matches[0].score > r.matches[1].score + 1e-6


# --- counts, order, degenerate cases ---------------------------------------------------------


@pytest.mark.parametrize("m", [1, 2, 3])
def test_number_of_scored_matches_is_sum_of_binomials(m):
    parent, pos = random_tree(400, 11, 0.3)
    h = abstract_tree(pos, parent)
    rng = np.random.default_rng(m)
    spos = np.concatenate([[np.zeros(3)], rng.normal(size=(m, 3))])
    src = simplify_source(spos, np.array([-1] + [0] * m)) if m > 1 else \
        simplify_source(np.array([[0, 0, 0], [1, 0.5, 0.2]]), np.array([-1, 0]))
    assert src.m == m
    r = rank(h, src, "front", top=None)
    expected = sum(comb(k.n, m) for k in h.candidates if k.n >= m)
    assert r.count == expected == len(r.matches) == len(r.scores)
    assert expected > len(h.candidates) // 2
    assert np.all(np.diff(r.scores) <= 1e-9)


def test_ties_break_by_level_root_then_subset():
    # A star of 4 identical arms at 90°: many entries tie; the order must be lexicographic. (The
    # sources are compared as the camera sees them: the order, not the mirror, is under test.)
    arms = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    pos = np.concatenate([[np.zeros(3)], arms])
    h = abstract_tree(pos, np.array([-1, 0, 0, 0, 0]))
    src = simplify_source(np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, -1.0]]), np.array([-1, 0, 0]))
    r = rank(h, src, "front", top=None, mirror=False)  # source seen end-on: every subset scores 0
    assert r.count == 0 and any("end-on" in n for n in r.notes)
    src = simplify_source(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([-1, 0, 0]))
    r = rank(h, src, "front", top=None, mirror=False)
    assert r.matches[0].subset == (0, 1) and r.matches[0].score == pytest.approx(2.0)
    tied = [m.subset for m in r.matches if abs(m.score - r.matches[1].score) < 1e-9]
    assert tied == sorted(tied) and len(tied) >= 2


def test_equal_cosines_rank_the_shape_whose_lengths_agree_first():
    # Two forks, both parallel to the source; the one at the higher root index has the
    # source's length ratio and must rank first, ahead of the level/root order (as the camera
    # sees it: the mirror would turn the source's +x arm to -x).
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-5, 0, 0], [-4, 0, 0], [-5, 0.5, 0]], float)
    h = abstract_tree(pos, np.array([-1, 0, 0, 0, 3, 3]))
    src = simplify_source(np.array([[0, 0, 0], [2, 0, 0], [0, 1.0, 0]]), np.array([-1, 0, 0]))
    r = rank(h, src, "front", top=None, mirror=False)
    assert [m.root for m in r.matches[:2]] == [3, 0]
    assert r.matches[0].score == pytest.approx(r.matches[1].score, abs=1e-12) == pytest.approx(2.0)
    assert r.matches[0].length_error == pytest.approx(0.0, abs=1e-12)
    assert r.matches[1].length_error == pytest.approx(0.25)


def test_source_with_more_branches_than_any_candidate_falls_back_to_its_longest():
    pos = np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], float)
    h = abstract_tree(pos, np.array([-1, 0, 0, 0, 0]))  # one candidate, 4 branches
    spos = np.concatenate([[np.zeros(3)], np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0.3, 0.3, 0]])])
    src = simplify_source(spos, np.array([-1, 0, 0, 0, 0, 0]))
    assert src.m == 5
    r = rank(h, src, "front", top=None)
    assert r.count == 1 and r.source.m == 4
    assert any("no candidate has more than 4" in n for n in r.notes)
    assert r.matches[0].score == pytest.approx(4.0)


def test_branch_seen_end_on_gives_a_note():
    parent, pos = random_tree(60, 2)
    h = abstract_tree(pos, parent)
    spos = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1.0]])
    r = rank(h, simplify_source(spos, np.array([-1, 0, 0])), "front", top=3)
    assert any("source branch ending at joint 2 is seen end-on" in n for n in r.notes)
    assert r.matches


def test_single_chain_target_matches_a_two_arm_source():
    pos = np.array([[x, 0, 0] for x in range(-3, 4)], float)
    h = abstract_tree(pos, np.arange(-1, 6))
    sp, spos = v_source()
    r = rank(h, simplify_source(spos, sp), "front", top=None)
    assert r.count == 1 and r.matches[0].root == 3
    assert any("single chain" in n for n in r.notes)
    assert r.matches[0].score > 1.5


# --- views -----------------------------------------------------------------------------------


class _Camera:
    view_direction = np.array([0.0, 0.0, -1.0])
    up = np.array([0.0, 1.0, 0.0])


@pytest.mark.parametrize("spec", ["front", "side", "top", "1,2,-3", _Camera(), ((0, -1, 0), (0, 0, -1)), View()])
def test_views_give_orthonormal_screen_axes_perpendicular_to_the_direction(spec):
    v = as_view(spec)
    p = v.matrix()
    np.testing.assert_allclose(p @ p.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(p @ np.asarray(v.direction) / np.linalg.norm(v.direction), 0, atol=1e-12)
    assert p[1] @ np.asarray(v.up) > 0


def test_front_view_is_x_right_y_up():
    np.testing.assert_allclose(as_view("front").matrix(), [[1, 0, 0], [0, 1, 0]], atol=1e-12)
    with pytest.raises(UserError):
        as_view("diagonal")


@pytest.mark.parametrize("normal", [(0, 0, 1), (1, 0, 0), (0.6, 0.8, 0)])
def test_auto_view_looks_straight_at_a_flat_tree(normal):
    parent, pos = random_tree(80, 4)
    n = np.array(normal, float)
    flat = pos - np.outer(pos @ n, n)  # squash the tree into the plane ⟂ normal
    view, score = suggest_view(flat, parent)
    assert abs(np.dot(view.direction, n)) > 0.999
    assert score == pytest.approx(1.0, abs=1e-4)
    assert view.direction[2] <= 1e-12  # from the front


def test_auto_view_beats_every_named_view_on_a_real_skeleton():
    clip = bvh("cmu_12_01_walk.bvh")
    pos = frame_positions(clip, 0)
    view, score = suggest_view(pos, clip.skeleton.parent)
    c = np.nonzero(clip.skeleton.parent >= 0)[0]
    bones = pos[c] - pos[clip.skeleton.parent[c]]
    total = np.linalg.norm(bones, axis=1).sum()
    for name in ("front", "side", "top"):
        p = as_view(name).matrix()
        assert np.linalg.norm(bones @ p.T, axis=1).sum() / total <= score + 1e-9


# --- the live loop ---------------------------------------------------------------------------


def _two_level_target():
    # centre c; fork p (leaves a, b long chain b1-b2-b3); fork q (leaves e, f); arm g-h.
    pts = [("c", None, (0, 0, 0)), ("p", "c", (2, 0, 0)), ("a", "p", (2, 1, 0)), ("b1", "p", (3, -1, 0)),
           ("b2", "b1", (4, -2, 0)), ("b3", "b2", (5, -3, 0)), ("q", "c", (-2, 0, 0)), ("e", "q", (-3, 1, 0)),
           ("f", "q", (-3, -1, 0)), ("g", "c", (0, 2, 0)), ("h", "g", (0, 3, 0))]
    names = [n for n, _, _ in pts]
    parent = np.array([-1 if p is None else names.index(p) for _, p, _ in pts])
    return names, parent, np.array([x for _, _, x in pts], float)


def test_match_state_cycles_and_makes_chains_with_both_strategies():
    names, parent, pos = _two_level_target()
    sp, spos = v_source()
    snames = ["root", "l1", "l2", "r1", "r2"]
    st_ = MatchState(parent, pos, sp, target_names=names, source_names=snames, top=4)
    r = st_.rank_frame(spos)
    assert len(r.matches) == 4 and st_.cursor == 0
    first = st_.current
    assert st_.next() is r.matches[1] and st_.prev() is first and st_.prev() is r.matches[-1]
    st_.cursor = 2
    keep = st_.current.key()
    st_.rank_frame(spos + np.array([5.0, 1.0, 0.0]))  # same pose elsewhere: same ranking
    assert st_.current.key() == keep
    # Pick the level-2 entry rooted at c that pairs with the branch to p.
    c2 = [m for m in st_.ranking.matches] + rank(st_.hierarchy, st_.ranking.source, "front", None).matches
    match = next(m for m in c2 if names[m.root] == "c" and "p" in [names[m.candidate.branches[t].tip] for _, t in m.pairs])
    stop = st_.selection_chains(match, "stop")
    ext = st_.selection_chains(match, "extend")
    to_p = [t for _, t in stop if t[-1] == "p"][0]
    assert to_p == ["c", "p"]
    assert ["c", "p", "b1", "b2", "b3"] in [t for _, t in ext]  # the longest way on to a leaf
    assert all(s[0] == "root" for s, _ in stop)
    with pytest.raises(UserError):
        st_.selection_chains(match, "sideways")
    lost = st_.rank_frame(np.full_like(spos, np.nan))  # nothing tracked: a note, not a crash
    assert lost.matches == [] and st_.current is None and "at least two joints" in lost.notes[0]


def test_selection_chains_on_the_real_squidless_cmu_pose():
    clip = bvh("cmu_12_01_walk.bvh")
    sk = clip.skeleton
    pos = frame_positions(clip, 0)
    st_ = MatchState(sk.parent, pos, sk.parent, target_names=sk.names, source_names=sk.names, top=3,
                     mirror=False)
    st_.rank_frame(pos)
    pairs = st_.selection_chains()
    assert sorted(p[0][-1] for p in pairs) == ["LeftToeBase_end", "RightToeBase_end"]
    assert all(s == t for s, t in pairs)  # itself, as the camera sees it: each leg onto itself
    src = st_.ranking.source
    assert chains_for(st_.current, src, sk.parent, pos, "extend") == chains_for(st_.current, src, sk.parent, pos, "stop")
    # In the mirror, each leg goes to the other one, the one on its own side of the screen.
    mirrored = MatchState(sk.parent, pos, sk.parent, target_names=sk.names, source_names=sk.names, top=3)
    mirrored.rank_frame(pos)
    swap = {"Left": "Right", "Right": "Left", "LHip": "RHip", "RHip": "LHip"}

    def other(name):
        for a, b in swap.items():
            if name.startswith(a):
                return b + name[len(a):]
        return name
    assert all(t == [other(n) for n in s] for s, t in mirrored.selection_chains())


# --- the command -----------------------------------------------------------------------------


def _cli(capsys, *argv):
    from animesh.app.cli import main
    rc = main(["match", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_match_json_on_a_real_walk_frame(capsys):
    walk = str(WALK)
    rc, out, err = _cli(capsys, "--source", walk + "@40", "--target", str(DATA / "dme_rest.bvh"),
                        "--top", "3", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert set(d) >= {"candidates", "count", "seconds", "notes"}
    assert len(d["candidates"]) == 3 and d["count"] >= 3
    top = d["candidates"][0]
    assert top["rank"] == 0 and top["root"] == "Hips" and top["level"] == 1
    assert [p["source"][-1] for p in top["pairs"]] == ["LeftToeBase_end", "RightToeBase_end"]
    assert top["pairs"][0]["target"][0] == "Hips"
    assert [c["score"] for c in d["candidates"]] == sorted((c["score"] for c in d["candidates"]), reverse=True)


def test_cli_match_auto_view_and_source_joints(capsys):
    walk = str(WALK)
    arms = "LeftHand,LeftForeArm,LeftArm,LeftShoulder,Spine1,RightShoulder,RightArm,RightForeArm,RightHand"
    rc, out, err = _cli(capsys, "--source", walk, "--target", walk, "--view", "auto",
                        "--source-joints", arms, "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert any(n.startswith("view auto") for n in d["notes"])
    assert all(len(c["pairs"]) == 2 for c in d["candidates"])
    assert d["candidates"][0]["pairs"][0]["source"][0] == "Spine1"


@pytest.mark.parametrize("argv, what", [
    (["--source", "nope.bvh", "--target", "nope.bvh"], "no such file"),
    (["--source", "WALK@x", "--target", "WALK"], "whole number"),
    (["--source", "WALK@100000", "--target", "WALK"], "outside"),
    (["--source", "WALK", "--target", "WALK", "--source-joints", "Hips,Tail"], "Tail"),
    (["--source", "WALK", "--target", "WALK", "--view", "sideways"], "view"),
])
def test_cli_match_bad_input_is_one_line(capsys, argv, what):
    walk = str(WALK)
    rc, out, err = _cli(capsys, *[a.replace("WALK", walk) for a in argv])
    assert rc == 2 and what in err and len(err.strip().splitlines()) == 1


def test_cli_match_walk_on_the_squid_lists_several_levels(capsys):
    walk = str(WALK)
    rc, out, err = _cli(capsys, "--source", walk + "@1", "--target", "squid", "--json")
    assert rc == 0, err
    d = json.loads(out)
    levels = {c["level"] for c in d["candidates"]}
    assert len(levels) >= 2 and d["levels"] >= 2
    # Level 1: the crown of arms at the mantle root and the fins at mantle_2; level 2: the whole.
    roots = {(c["level"], c["root"]) for c in d["candidates"]}
    assert (1, "mantle") in roots and (2, "mantle_1") in roots
    assert d["count"] == comb(10, 2) + comb(3, 2) + comb(2, 2)
    # The walking legs hang down: the first ten are pairs of hanging arms, in score order; the
    # best of the other level follows with its own global rank.
    top = d["candidates"][:10]
    assert [c["rank"] for c in top] == list(range(10)) and {c["root"] for c in top} == {"mantle"}
    assert all(p["target"][1].startswith("arm") for c in top for p in c["pairs"])
    assert d["candidates"][10]["rank"] > 9 and d["candidates"][10]["level"] == 2
    rc, out, _ = _cli(capsys, "--source", walk + "@1", "--target", "squid", "--json", "--top", "3")
    assert [c["rank"] for c in json.loads(out)["candidates"]] == [0, 1, 2]


def test_cli_replay_match_0_drives_the_chosen_part_of_the_squid(capsys, tmp_path):
    from animesh.app.cli import main
    walk = str(WALK)
    npz = tmp_path / "poses.npz"
    assert main(["replay", "--stream", walk, "--target", "squid", "--match", "0", "--json",
                 "--out", str(npz), "--root-motion", "off"]) == 0  # which part moves, not where to
    d = json.loads(capsys.readouterr().out)
    chosen = [b["target"] for b in d["bindings"]]
    # Two arms from their first joint on: the root's bone, shared by all ten appendages, is
    # left unbound so that the rest of the squid does not turn with the hips.
    assert len(chosen) == 2 and all(t[0].startswith("arm") and t[0].endswith("_0") for t in chosen)
    poses = np.load(npz)
    names = list(poses["joint_names"])
    wp = poses["world_positions"]
    moving = {n for t in chosen for n in t[1:]}
    still = [i for i, n in enumerate(names) if n not in moving]
    np.testing.assert_allclose(wp[:, still], np.broadcast_to(wp[:1, still], wp[:, still].shape), atol=1e-9)
    def reach(arm):  # base-to-tip distance: changes only when the arm itself bends
        return np.linalg.norm(wp[:, names.index(f"{arm}_8")] - wp[:, names.index(f"{arm}_0")], axis=1)

    picked = {t[0].rsplit("_", 1)[0] for t in chosen}
    for arm in picked:
        assert np.ptp(reach(arm)) > 0.03, arm     # bends with the knee: centimetres
    for arm in {f"arm{i}" for i in range(8)} - picked:
        assert np.ptp(reach(arm)) < 1e-9, arm     # carried rigidly


def test_replay_match_pairs_on_the_squid_are_bindable_chains():
    from animesh.scenes.loaders import load_stream, load_target
    from animesh.systems.matching.ranking import match_pairs_for_replay
    clip = load_stream(str(WALK))
    squid = load_target("squid")
    for strategy in ("stop", "extend"):
        pairs = match_pairs_for_replay(clip, squid, 0, strategy)
        assert len(pairs) == 2
        for s, t in pairs:
            assert s[0] == "Hips" and t[0] != "mantle"  # the shared root's bone stays unbound
            clip.skeleton.chain(s)
            squid.skeleton.chain(t)  # raises unless parent→child


def test_replay_match_binds_a_chain_that_runs_up_the_skeleton_reversed():
    from animesh.components.character import Character
    from animesh.systems.matching.ranking import match_pairs_for_replay
    clip = bvh("cmu_12_01_walk.bvh")
    sk = clip.skeleton
    target = Character("cmu", sk)
    from animesh.systems.matching.ranking import character_positions
    st_ = MatchState(sk.parent, character_positions(target), sk.parent, target_names=sk.names,
                     source_names=sk.names, top=20)
    st_.rank_frame(frame_positions(clip, 0))
    k = next(i for i, m in enumerate(st_.matches)
             if any(sk.names[m.candidate.branches[t].tip] == "Hips" for _, t in m.pairs))
    up = [i for i, (_, t) in enumerate(st_.matches[k].pairs)
          if sk.names[st_.matches[k].candidate.branches[t].tip] == "Hips"]
    pairs = match_pairs_for_replay(clip, target, k)
    for s, t in pairs:
        sk.chain(t)  # raises unless parent→child
    for i in up:
        s, t = pairs[i]
        # Reversed: the source chain now ends where its branch started, the target chain runs
        # down from the hips' side.
        assert s[-1] == sk.names[st_.ranking.source.root]
        assert t[0] == "Hips" or sk.parent[sk.index(t[0])] == sk.index("Hips")
    from animesh.systems.retarget.chains import bind_clip_chains
    bind_clip_chains(Character("cmu", sk), clip, pairs)
    with pytest.raises(UserError, match="only"):
        match_pairs_for_replay(clip, target, 10_000)


def _two_arms(jitter: float, seed: int):
    """A child's arms (Kinect v1, 1.25 m tall) hanging a little out (ShoulderCenter and both arms: a chain),
    with sensor jitter."""
    sk = joint_sets.skeleton(joint_sets.KINECT_V1)
    names = sk.names
    rng = np.random.default_rng(seed)
    pos = np.zeros((len(names), 3))
    pos[names.index("ShoulderCenter")] = (0.0, 1.4, 2.0)
    for side, sx in (("Left", -1.0), ("Right", 1.0)):
        sh = np.array([0.1375 * sx, 1.375, 2.0])
        d = np.array([np.sin(np.radians(10)) * sx, -np.cos(np.radians(10)), 0.0])
        for n, r in (("Shoulder", 0.0), ("Elbow", 0.21), ("Wrist", 0.4), ("Hand", 0.45)):
            pos[names.index(n + side)] = sh + r * d
    pos += rng.normal(0.0, jitter, pos.shape)
    arms = ["ShoulderCenter"] + [f"{n}{s}" for s in ("Left", "Right") for n in ("Shoulder", "Elbow", "Wrist", "Hand")]
    return sk, pos, arms


def test_a_two_arm_source_is_rooted_where_asked_under_jitter():
    """Two arms are a chain; its node nearest the centre is an elbow, left or right by the
    jitter, so the ranking would flip from frame to frame. ``root=`` roots it at the body's
    own root (what the kiosk asks), and leaves every other source as it was."""
    roots_free, roots_asked = set(), set()
    for seed in range(40):
        sk, pos, arms = _two_arms(0.004, seed)
        free = simplify_source(pos, sk.parent, sk.names, arms)
        asked = simplify_source(pos, sk.parent, sk.names, arms, root="ShoulderCenter")
        roots_free.add(sk.names[free.root])
        roots_asked.add(sk.names[asked.root])
        assert sorted(sk.names[b.tip] for b in asked.branches) == ["HandLeft", "HandRight"]
    assert roots_asked == {"ShoulderCenter"}
    assert roots_free <= {"ElbowLeft", "ElbowRight"} and len(roots_free) == 2  # what DESIGN's rule does here
    # A root that is no inner node of the chain (an end) changes nothing.
    sk, pos, arms = _two_arms(0.004, 1)
    same = simplify_source(pos, sk.parent, sk.names, arms, root="HandLeft")
    assert same.root == simplify_source(pos, sk.parent, sk.names, arms).root
    with pytest.raises(UserError):
        simplify_source(pos, sk.parent, sk.names, arms, root="Tail")
