"""The README's creature from scratch — a body, a head, four legs and a tail
sketched by ``animesh model`` and an ``animesh edit`` ops file, merged into one watertight
character, the walk bound by matching — really is one rigged creature that walks."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from animesh.benchmarks import make_creature_picture as creature
from animesh.scenes.project import open_project
from animesh.systems.retarget.chains import pose_at
from support.meshcheck import winding_numbers

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    work = tmp_path_factory.mktemp("creature")
    ch, matches = creature.build(str(work))
    return work, ch, matches


def test_the_strokes_become_one_watertight_creature(built):
    work, _, _ = built
    ch, log = open_project(work / "creature.animesh")
    assert [op.name for op in log.ops] == ["sketch"] * 4
    sk = ch.skeleton
    for part in ("head", "front_l", "front_r", "back_l", "back_r", "tail"):
        assert f"{part}_root" in sk.names
    assert len(ch.shapes()) == 1
    m = trimesh.Trimesh(ch.skin.rest_vertices, ch.skin.triangles, process=False)
    assert m.is_watertight and m.body_count == 1 and m.volume > 0
    pos, _ = sk.rest_world()
    assert np.all(winding_numbers(pos, ch.skin.rest_vertices, ch.skin.triangles) > 0.99)
    # the mirrored legs are the mirror images of the drawn ones across the body's plane x = 0
    for a, b in (("front_l", "front_r"), ("back_l", "back_r")):
        pa = pos[[sk.index(n) for n in sk.names if n.startswith(a + "_")]]
        pb = pos[[sk.index(n) for n in sk.names if n.startswith(b + "_")]]
        np.testing.assert_allclose(pb, pa * [-1, 1, 1], atol=1e-9)


def test_matching_binds_the_walks_legs_to_the_creatures_legs(built):
    _, ch, matches = built
    assert len(matches) == 2
    targets = [{t[0].rsplit("_", 1)[0] for _, t in pairs} for pairs in matches]
    assert sorted(map(sorted, targets)) == [["back_l", "back_r", "tail"], ["front_l", "front_r", "head"]]
    for pairs in matches:
        feet = sorted(s[-1] for s, _ in pairs)
        assert feet == ["LeftFoot", "RightFoot", "Spine1"]


def test_the_creature_walks_in_a_trot_while_its_body_stays(built):
    _, ch, matches = built
    sk = ch.skeleton
    times = np.linspace(0.5, 3.5, 61)
    pos, _ = pose_at(ch, times)
    for leg in ("front_l", "front_r", "back_l", "back_r"):
        tip = max((n for n in sk.names if n.startswith(leg + "_") and n[len(leg) + 1:].isdigit()),
                  key=lambda n: int(n.rsplit("_", 1)[1]))
        assert np.ptp(pos[:, sk.index(tip)], axis=0)[2] > 0.05          # the foot swings along the body
    body = [sk.index(n) for n in sk.names if n.startswith("body_")]
    assert np.ptp(pos[:, body], axis=0).max() < 1e-9
    second = {t[0] for _, t in matches[1]}
    offsets = {c.target_joints[0]: c.time_offset for c in ch.chains}
    first = {t[0] for _, t in matches[0]}
    assert {offsets[n] for n in second} == {-creature.HALF_STRIDE} and {offsets[n] for n in first} == {0.0}


def _foot_paths(ch, times):
    """Each bound leg's foot: the principal direction (3,) of its path and its extent (metres)."""
    sk = ch.skeleton
    pos, _ = pose_at(ch, times)
    out = {}
    for c in ch.chains:
        leg = c.target_joints[0].rsplit("_", 1)[0]
        if leg in ("front_l", "front_r", "back_l", "back_r"):
            p = pos[:, sk.index(c.target_joints[-1])]
            p = p - p.mean(axis=0)
            _, s, vt = np.linalg.svd(p, full_matrices=False)
            out[leg] = (vt[0], s[0] / np.sqrt(len(p)))
    return out


def _rebound(work, swing, turn_degrees=0.0):
    """The sketched creature (turned about up by ``turn_degrees``) with the walk bound by
    matching, as ``animesh replay --match 0/1 --swing SWING``, no root motion."""
    from animesh.scenes.loaders import load_stream
    from animesh.systems.editing.log import EditLog
    from animesh.systems.matching.ranking import match_pairs_for_replay
    from animesh.systems.retarget.chains import bind_clip_chains
    ch, _ = open_project(work / "creature.animesh")
    if turn_degrees:
        log = EditLog(ch)
        root = ch.skeleton.names[int(ch.skeleton.roots()[0])]
        log.apply({"op": "transform", "part": root, "rotate": [0.0, turn_degrees, 0.0]})
        ch = log.current
    clip = load_stream("walk")
    pairs = [p for k in (0, 1) for p in match_pairs_for_replay(clip, ch, k, "stop",
                                                                  source_joints=creature.SOURCE_JOINTS)]
    bind_clip_chains(ch, clip, pairs, swing=swing)
    ch.meta.pop("root_motion", None)
    return ch


@pytest.mark.parametrize("turn, forward", [(0.0, (0, 0, 1)), (90.0, (1, 0, 0))])
def test_the_legs_swing_fore_aft_in_the_creatures_own_plane(built, turn, forward):
    # Facing the performer's way (+Z) or turned a quarter to face +X (the matching view then
    # sees it side-on): every foot's path runs along the creature's own forward axis.
    work, _, _ = built
    times = np.arange(0.0, 2.2, 1.0 / 30.0)
    paths = _foot_paths(_rebound(work, "auto", turn), times)
    assert sorted(paths) == ["back_l", "back_r", "front_l", "front_r"]
    for leg, (direction, extent) in paths.items():
        assert abs(direction @ np.array(forward, float)) > 0.95, (leg, direction)   # within 18°
        assert extent > 0.03, leg                                                   # and it does step


def test_the_view_bases_alone_swing_the_hind_legs_sideways(built):
    # Why the body frame: the hind legs start from the hip and slant back, so the view's chain
    # bases carry the walk's fore-aft swing onto another axis.
    work, _, _ = built
    paths = _foot_paths(_rebound(work, "view"), np.arange(0.0, 2.2, 1.0 / 30.0))
    assert max(abs(paths[leg][0][0]) for leg in ("back_l", "back_r")) > 0.5


def test_replay_swing_auto_on_the_command_line_steps_the_hind_legs_fore_aft(built, tmp_path, capsys):
    from animesh.app.cli import main
    work, _, _ = built
    target = str(work / "creature.animesh")
    out = tmp_path / "hind.npz"
    assert main(["replay", "--stream", "walk", "--target", target, "--match", "1", "--swing", "auto",
                 "--root-motion", "off", "--out", str(out), "--json"]) == 0
    saved = np.load(out)
    names = [str(n) for n in saved["joint_names"]]
    for leg in ("back_l", "back_r"):
        tip = max((n for n in names if n.startswith(leg + "_") and n[len(leg) + 1:].isdigit()),
                  key=lambda n: int(n.rsplit("_", 1)[1]))
        p = saved["world_positions"][:, names.index(tip)]
        _, _, vt = np.linalg.svd(p - p.mean(axis=0), full_matrices=False)
        assert abs(vt[0][2]) > 0.95, (leg, vt[0])
    capsys.readouterr()
    assert main(["replay", "--stream", "walk", "--target", target, "--match", "1", "--swing", "body", "--loop"]) == 2
    assert "--swing body" in capsys.readouterr().err
