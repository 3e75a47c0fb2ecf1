"""Sketched parts in a character: parts sketched onto the squid after the walk was bound keep every
motion the squid had, appear where they were drawn (also onto a tentacle that is moving at the
moment of drawing), join its skin watertight, and can then be driven by a bound chain of their
own. Mirror, copy, scale and move work on sketched parts; everything runs through the edit log
the ops files of ``animesh edit`` use."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from animesh.components import quat
from animesh.engine.errors import UserError
from animesh.systems.editing.log import EditLog
from animesh.systems.modeling.part import sketch_part
from animesh.systems.retarget.chains import bind_clip_chains, pose_at
from animesh.systems.skinning import skin_vertices
from support.meshcheck import winding_numbers

TIMES = np.linspace(0.0, 4.0, 41)


def capsule(a, b, r, n=60):
    """A closed stroke around the segment a→b, ``r`` wide on each side."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = (b - a) / np.linalg.norm(b - a)
    side = np.array([-d[1], d[0]])
    th = np.linspace(-np.pi / 2, np.pi / 2, n // 2)
    end = b + r * (np.cos(th)[:, None] * d + np.sin(th)[:, None] * side)
    start = a - r * (np.cos(th)[:, None] * d + np.sin(th)[:, None] * side)
    return np.concatenate([end, start]).tolist()


HORN = {"op": "sketch", "points": capsule([0.0, 0.62], [0.22, 1.05], 0.05), "view": "front",
        "onto": "mantle_tip", "name": "horn", "time": 1.0}


@pytest.fixture(scope="module")
def walking_squid(_squid_cached, _walk_clip_cached):
    import copy
    ch = copy.deepcopy(_squid_cached)
    # The tentacles only: the mantle (where horns grow) and the body stay still and symmetric.
    bind_clip_chains(ch, _walk_clip_cached, ch.default_binds[:2])
    return ch


@pytest.fixture(scope="module")
def horned(walking_squid):
    log = EditLog(walking_squid)
    log.run([HORN])
    return log


def _chain_from(sk, root):
    """root and its only-child descendants down to a leaf."""
    out = [sk.index(root)]
    while len(sk.children(out[-1])) == 1:
        out.append(sk.children(out[-1])[0])
    return [sk.names[i] for i in out]


def test_a_sketched_part_keeps_the_squids_motion(walking_squid, horned):
    new = horned.current
    names = walking_squid.skeleton.names
    p0, r0 = pose_at(walking_squid, TIMES)
    p1, r1 = pose_at(new, TIMES)
    idx = [new.skeleton.index(n) for n in names]
    # the squid really moves, and every one of its joints moves exactly as before the sketch
    assert np.ptp(p0[:, names.index("tentacle0_11")], axis=0).max() > 0.2
    np.testing.assert_allclose(p1[:, idx], p0, atol=1e-9)
    d = np.minimum(np.linalg.norm(r1[:, idx] - r0, axis=-1), np.linalg.norm(r1[:, idx] + r0, axis=-1))
    assert d.max() < 1e-9
    assert len(new.chains) == len(walking_squid.chains)


def test_the_part_joins_the_skin_watertight_with_its_joints_inside(horned):
    new = horned.current
    s = new.skin
    m = trimesh.Trimesh(s.rest_vertices, s.triangles, process=False)
    assert m.is_watertight and m.body_count == 1 and m.volume > 0
    assert len(new.shapes()) == 1
    horn = [i for i, n in enumerate(new.skeleton.names) if n.startswith("horn_")]
    assert new.skeleton.names[new.skeleton.parent[new.skeleton.index("horn_root")]] == "mantle_tip"
    pos, _ = pose_at(new, np.array([0.0]))
    assert np.all(winding_numbers(pos[0, horn], s.rest_vertices, s.triangles) > 0.99)
    np.testing.assert_allclose(s.weights.sum(axis=1), 1.0, atol=1e-5)
    # the horn's tip really is up where it was drawn, above the mantle
    assert pos[0, horn, 1].max() > 0.9


def test_a_part_sketched_onto_a_moving_tentacle_appears_where_it_was_drawn(walking_squid, monkeypatch):
    # placement, not the seam: the bare union (blending moves the band along the seam on purpose)
    from animesh.systems.editing import mesh as mesh_edit
    monkeypatch.setattr(mesh_edit, "SEAM_BLEND_RINGS", 0)
    t = 1.5
    pos, rot = pose_at(walking_squid, np.array([t]))
    j = walking_squid.skeleton.index("tentacle1_7")
    c = pos[0, j]
    stroke = capsule([c[0] - 0.02, c[1] + 0.02], [c[0] + 0.15, c[1] + 0.18], 0.035)
    op = {"op": "sketch", "points": stroke, "view": "front", "depth": -float(c[2]), "onto": "tentacle1_7",
          "name": "sail", "time": t}
    new = EditLog(walking_squid).run([op])
    drawn = sketch_part(stroke, "front", -float(c[2]), "sail").character.skin.rest_vertices.astype(np.float64)
    wp, wr = pose_at(new, np.array([t, t + 0.5]))
    s = new.skin
    fin = np.array([n.startswith("sail_") for n in new.skeleton.names])
    share = (s.weights * fin[s.joints.astype(np.int64)]).sum(axis=1)
    mine = share > 0.999
    assert mine.sum() > 100
    v, _ = skin_vertices(s, wp[0], wr[0])
    v = v.astype(np.float64)[mine]
    from scipy.spatial import cKDTree
    gap, _ = cKDTree(drawn).query(v)
    assert gap.max() < 2e-3                                   # at t, the fin is where it was drawn
    # and afterwards it rides on the tentacle: rigid in tentacle1_7's frame
    rel = [quat.rotate(quat.conjugate(wr[k, j]), wp[k, fin] - wp[k, j]) for k in range(2)]
    np.testing.assert_allclose(rel[0], rel[1], atol=1e-9)
    moved = np.linalg.norm(wp[1, fin] - wp[0, fin], axis=1).max()
    assert moved > 0.01


def test_the_sketched_part_can_be_driven_by_a_bound_chain(walking_squid, horned, _walk_clip_cached):
    import copy
    ch = copy.deepcopy(horned.current)
    chain = _chain_from(ch.skeleton, "horn_root")
    assert len(chain) >= 3
    before_p, before_r = pose_at(ch, TIMES)
    bind_clip_chains(ch, _walk_clip_cached, [(["LeftArm", "LeftForeArm", "LeftHand"], chain)])
    p, r = pose_at(ch, TIMES)
    tip = ch.skeleton.index(chain[-1])
    assert np.ptp(before_p[:, tip], axis=0).max() < 1e-9        # the horn stood still before
    assert np.ptp(p[:, tip], axis=0).max() > 0.05              # and now it moves with the walk
    names = walking_squid.skeleton.names
    idx = [ch.skeleton.index(n) for n in names]
    np.testing.assert_allclose(p[:, idx], before_p[:, idx], atol=1e-9)   # the squid is untouched


def test_sketch_undo_and_replay_from_the_log(walking_squid, horned):
    log = EditLog(walking_squid)
    log.run([HORN])
    back = log.undo()
    assert back is walking_squid
    again = EditLog.from_json(walking_squid, log.to_json() | {"cursor": 1}).current
    np.testing.assert_array_equal(again.skin.rest_vertices, horned.current.skin.rest_vertices)
    assert again.skeleton.names == horned.current.skeleton.names


def test_a_bad_sketch_is_refused_with_one_line_and_nothing_changes(walking_squid):
    log = EditLog(walking_squid)
    for op, words in [
        ({**HORN, "points": [[0, 0], [1, 0], [0, 1]]}, "at least 8 points"),
        ({**HORN, "onto": "nobody"}, "no onto named 'nobody'"),
        ({**HORN, "points": capsule([2.0, 2.0], [2.3, 2.2], 0.05)}, "does not overlap"),
        ({**HORN, "view": "sideways"}, "view"),
        ({"op": "sketch", "points": capsule([0, 0], [1, 0], 0.1)}, "missing field 'view'"),
    ]:
        with pytest.raises(UserError) as e:
            log.run([op])
        assert words in str(e.value) and "\n" not in str(e.value), str(e.value)
        assert str(e.value).startswith("op 0 (sketch)")
        assert log.current is walking_squid and not log.ops


def test_mirror_is_offered_where_the_character_has_a_symmetry_plane(walking_squid, horned):
    # the squid is mirror-symmetric about x = 0: the horn gets a twin on the other side
    twins = EditLog(walking_squid).run([{**HORN, "mirror": True}])
    sk = twins.skeleton
    pos, _ = pose_at(twins, np.array([1.0]))
    a = pos[0, [sk.index(n) for n in sk.names if n.startswith("horn_") and not n.startswith("horn_mirror")]]
    b = pos[0, [sk.index(n) for n in sk.names if n.startswith("horn_mirror_")]]
    np.testing.assert_allclose(b, a * [-1, 1, 1], atol=1e-6)
    assert sk.names[sk.parent[sk.index("horn_mirror_root")]] == "mantle_tip"
    # with one horn the squid has no symmetry plane left: mirroring is refused
    with pytest.raises(UserError) as e:
        EditLog(horned.current).run([{**HORN, "name": "horn2", "mirror": True}])
    assert "no symmetry plane" in str(e.value) and "\n" not in str(e.value)


def _body_with_legs():
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    body = np.c_[0.45 * np.cos(t), 0.16 * np.sin(t) + 0.6]
    body_part = sketch_part(body, view="side", name="body")
    log = EditLog(body_part.character)
    leg = capsule([0.3, 0.6], [0.32, 0.12], 0.045)
    log.run([{"op": "sketch", "points": leg, "view": "side", "depth": -0.09, "onto": "nearest", "name": "leg",
              "mirror": "leg_r"}])
    return body_part.character, log


def test_mirror_across_the_characters_symmetry_plane():
    body, log = _body_with_legs()
    ch = log.current
    sk = ch.skeleton
    pos, _ = sk.rest_world()
    left = ["leg_root"] + [n for n in sk.names if n.startswith("leg_") and n[4:].isdigit()]
    right = ["leg_r" + n[3:] for n in left]
    a = pos[[sk.index(n) for n in left]]
    b = pos[[sk.index(n) for n in right]]
    # side view: the drawing plane is x = 0 (the body's plane of symmetry); the twin is its image
    np.testing.assert_allclose(b, a * [-1, 1, 1], atol=1e-9)
    assert np.all(a[1:, 0] > 0.05)
    # both legs hang from the same body joint, the one nearest the stroke
    assert sk.parent[sk.index("leg_root")] == sk.parent[sk.index("leg_r_root")]
    m = trimesh.Trimesh(ch.skin.rest_vertices, ch.skin.triangles, process=False)
    assert m.is_watertight and m.body_count == 1
    v = ch.skin.rest_vertices.astype(np.float64)
    # the whole creature is symmetric again: every vertex has a mirror image on the mesh
    from scipy.spatial import cKDTree
    gap, _ = cKDTree(v).query(v * [-1, 1, 1])
    assert np.percentile(gap, 99) < 0.01


def test_mirror_copy_scale_and_move_a_shape():
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    body = sketch_part(np.c_[0.45 * np.cos(t), 0.16 * np.sin(t) + 0.6], view="side", name="body").character
    log = EditLog(body)
    ear = capsule([0.1, 0.8], [0.2, 1.0], 0.04)
    log.run([{"op": "sketch", "points": ear, "view": "side", "depth": -0.12, "name": "ear"}])   # a shape of its own
    log.run([{"op": "mirror", "part": "ear_0"}])
    ch = log.current
    assert len(ch.shapes()) == 3
    pos, _ = ch.skeleton.rest_world()
    a = pos[[ch.skeleton.index(n) for n in ch.skeleton.names if n.startswith("ear_")]]
    b = pos[[ch.skeleton.index("mirror_" + n) for n in ch.skeleton.names if n.startswith("ear_")]]
    np.testing.assert_allclose(b, a * [-1, 1, 1], atol=1e-9)
    log.run([{"op": "copy", "part": "ear_0", "as": "copy_"},
             {"op": "transform", "part": "copy_ear_0", "scale": 2.0, "move": [0.0, 0.5, 0.0]}])
    ch = log.current
    sk = ch.skeleton
    pos, rot = pose_at(ch, np.array([0.0]))
    orig = [sk.index(n) for n in sk.names if n.startswith("ear_")]
    copy = [sk.index("copy_" + sk.names[i]) for i in orig]
    r0 = pos[0, orig[0]]
    np.testing.assert_allclose(pos[0, copy], r0 + [0, 0.5, 0] + 2.0 * (pos[0, orig] - r0), atol=1e-9)
    # the skin scaled and moved with it: the copy's vertices are the original's, doubled about the root
    v, _ = skin_vertices(ch.skin, pos[0], rot[0])
    v = v.astype(np.float64)

    def owned(prefix):
        mine = np.array([n.startswith(prefix) for n in sk.names])
        return v[(ch.skin.weights * mine[ch.skin.joints.astype(np.int64)]).sum(axis=1) > 0.999]

    a, b = owned("ear_"), owned("copy_ear_")
    assert len(a) == len(b) > 100
    from scipy.spatial import cKDTree
    gap, _ = cKDTree(b).query(r0 + [0, 0.5, 0] + 2.0 * (a - r0))
    assert gap.max() < 1e-5
    with pytest.raises(UserError):
        EditLog(ch).run([{"op": "transform", "part": "ear_1", "scale": 2.0}])     # not a shape root
    with pytest.raises(UserError):
        EditLog(ch).run([{"op": "transform", "part": "ear_0", "scale": -1.0}])
