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
