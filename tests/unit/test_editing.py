"""Motion-preserving editing (paper §6): ops on characters with motion and skin, the edit log,
refusals, Figure 13, and the command line."""
import json

import numpy as np
import pytest
import trimesh

from animesh.components import quat
from animesh.components.character import Character
from animesh.components.motion import MotionTrack
from animesh.components.skeleton import Skeleton
from animesh.components.skin import Skin
from animesh.systems.editing import motion_ops as M
from animesh.systems.editing import skeleton_ops as E
from animesh.systems.editing.base import EditError
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.chains import bind_chain, pose_at
from support.characters import make_character


def tube_character(rng=None, joints=6, length=3.0, radius=0.3):
    """A straight chain along +z with a closed capsule skin weighted to the nearest joint, one
    track bound along it."""
    rng = rng or np.random.default_rng(0)
    seg = length / (joints - 1)
    off = np.zeros((joints, 3))
    off[1:, 2] = seg
    sk = Skeleton([f"b{i}" for i in range(joints)], list(range(-1, joints - 1)), off)
    m = trimesh.creation.capsule(height=length, radius=radius, count=[32, 32])
    m.apply_translation([0, 0, length / 2])
    v = np.asarray(m.vertices, np.float32)
    near = np.clip(np.floor(v[:, 2] / seg), 0, joints - 2).astype(np.uint16)
    j = np.zeros((len(v), 4), np.uint16)
    w = np.zeros((len(v), 4), np.float32)
    j[:, 0], w[:, 0] = near, 1.0
    pos, _ = sk.rest_world()
    ib = np.tile(np.eye(4), (joints, 1, 1))
    ib[:, :3, 3] = -pos
    skin = Skin(v, np.asarray(m.vertex_normals, np.float32), m.faces, j, w, ib)
    ch = Character("tube", sk, skin=skin)
    f = 30
    rot = quat.normalize(np.cumsum(rng.normal(size=(f, 4, 4)) * 0.1, axis=0) + [0, 0, 0, 1])
    rot[:, 0] = [0, 0, 0, 1]
    ch.tracks.append(MotionTrack(np.linspace(0, 3, f), [0, 0.4, 0.7, 1], np.eye(3), rot))
    bind_chain(ch, sk.names, 0)
    return ch


def world(ch, t):
    p, r = pose_at(ch, t)
    return {n: (p[i], r[i]) for i, n in enumerate(ch.skeleton.names)}


def same_rot(a, b, tol=1e-9):
    return quat.angle_between(a, b) < tol or abs(abs(np.dot(a, b)) - 1) < 1e-13


def watertight(skin):
    m = trimesh.Trimesh(skin.rest_vertices, skin.triangles, process=False)
    return m.is_watertight and m.is_winding_consistent


def test_cut_and_merge_a_skinned_tube_keep_pose_and_watertight_skin():
    ch = tube_character()
    t = 1.3
    before = world(ch, t)
    cut = E.Cut(bone="b3", at=0.5, time=t).apply(ch)
    assert len(cut.shapes()) == 2 and cut.shapes()[1][0] == "b3_root"
    assert watertight(cut.skin)
    assert trimesh.Trimesh(cut.skin.rest_vertices, cut.skin.triangles, process=False).body_count == 2
    after = world(cut, t)
    for n in ch.skeleton.names:
        np.testing.assert_allclose(after[n][0], before[n][0], atol=1e-12)
        assert same_rot(after[n][1], before[n][1])
    # the skinned mesh at t does not jump across the cut
    from animesh.systems.skinning import skin_vertices
    v0, _ = skin_vertices(ch.skin, *pose_at(ch, t))
    v1, _ = skin_vertices(cut.skin, *pose_at(cut, t))
    far = np.abs(ch.skin.rest_vertices[:, 2] - 1.8) > 0.1
    src = cut.skin.rest_vertices
    idx = {tuple(x): i for i, x in enumerate(src)}
    pairs = [(i, idx[tuple(x)]) for i, x in enumerate(ch.skin.rest_vertices) if far[i] and tuple(x) in idx]
    a, b = np.array(pairs).T
    np.testing.assert_allclose(v1[b], v0[a], atol=1e-4)
    merged = E.Merge(part="b3_root", onto="b1", time=t).apply(cut)
    assert len(merged.shapes()) == 1 and watertight(merged.skin)
    mw = world(merged, t)
    for n in cut.skeleton.names:
        assert same_rot(mw[n][1], after[n][1])


def test_bad_ops_are_refused_with_the_index_and_nothing_changes():
    ch = make_character(np.random.default_rng(3))
    log = EditLog(ch)
    log.run([{"op": "insert_node", "bone": "j3", "at": 0.5}])
    state = (log.current, list(log.ops), log.cursor)
    for bad, why in (({"op": "insert_node", "bone": "nope", "at": 0.5}, "no bone named 'nope'"),
                     ({"op": "insert_node", "bone": "j3", "at": 1.5}, "outside"),
                     ({"op": "insert_node", "bone": "j0", "at": 0.5}, "shape root"),
                     ({"op": "merge", "part": "j0", "onto": "j4", "time": 0}, "cycle"),
                     ({"op": "explode"}, "unknown operation"),
                     ({"op": "cut", "bone": "j2", "at": 0.5}, "missing field 'time'")):
        with pytest.raises(EditError) as e:
            log.run([{"op": "pose", "bone": "j2", "quat": [0, 0, 0, 1]}, bad])
        msg = str(e.value)
        assert msg.startswith("op 1 (") and why in msg and "\n" not in msg
        assert (log.current, log.ops, log.cursor) == state


def test_undo_redo_walk_the_log_bit_for_bit():
    ch = tube_character()
    log = EditLog(ch)
    ops = [{"op": "insert_node", "bone": "b2", "at": 0.3}, {"op": "cut", "bone": "b4", "at": 0.5, "time": 0.7},
           {"op": "copy", "part": "b4_root", "as": "c_"}, {"op": "merge", "part": "c_b4_root", "onto": "b1", "time": 1.1},
           {"op": "time_shift", "part": "b2", "seconds": 0.2}, {"op": "delete", "part": "b4_root"}]
    states = [ch]
    for o in ops:
        states.append(log.apply(o))
    snaps = [(s.skeleton.offset.copy(), s.modeling.copy(), s.bindings.copy(), s.skin.rest_vertices.copy(),
              s.skin.weights.copy()) for s in states]
    for k in range(len(ops), 0, -1):
        back = log.undo()
        for a, b in zip((back.skeleton.offset, back.modeling, back.bindings, back.skin.rest_vertices, back.skin.weights),
                        snaps[k - 1]):
            assert a.tobytes() == b.tobytes()
    for k in range(1, len(ops) + 1):
        fwd = log.redo()
        assert fwd.skeleton.names == states[k].skeleton.names
        np.testing.assert_array_equal(pose_at(fwd, 0.9)[1], pose_at(states[k], 0.9)[1])
    # the JSON form replays to the same world
    again = EditLog.from_json(ch, json.loads(json.dumps(log.to_json())))
    np.testing.assert_array_equal(pose_at(again.current, 0.9)[0], pose_at(log.current, 0.9)[0])


def test_figure13_removing_a_grafting_node_keeps_both_motions():
    rng = np.random.default_rng(5)
    sk = Skeleton(["a0", "a1", "a2", "c0", "c1", "c2"], [-1, 0, 1, -1, 3, 4],
                  [[0, 0, 0], [0, 0, 1], [0, 0, 1], [3, 0, 0], [0, 0, 1], [0, 0, 1]])
    ch = Character("f13", sk)
    for _ in range(2):
        rot = quat.normalize(np.cumsum(rng.normal(size=(20, 3, 4)) * 0.2, axis=0) + [0, 0, 0, 1])
        rot[:, 0] = [0, 0, 0, 1]
        ch.tracks.append(MotionTrack(np.linspace(0, 1, 20), [0, 0.5, 1], np.eye(3), rot))
    bind_chain(ch, ["a0", "a1", "a2"], 0, params=[0.0, 0.3, 0.6])
    bind_chain(ch, ["c0", "c1", "c2"], 1, params=[0.3, 0.7, 1.0])
    merged = E.Merge(part="c0", onto="a2", time=0.4).apply(ch)
    # the grafting node c0 carries track 1's parameter 0.3; a2 ends track 0 at 0.6
    removed = E.RemoveNode(node="c0").apply(merged)
    assert "c0" not in removed.skeleton.names
    assert {c.track for c in removed.chains if "a2" in c.target_joints[:-1]} == {1}
    for t in np.linspace(0, 1, 7):
        wm, wr = world(merged, t), world(removed, t)
        for n in ("a1", "a2", "c1", "c2"):
            np.testing.assert_allclose(wr[n][0], wm[n][0], atol=1e-9)
        for n in ("a1", "c1", "c2"):
            assert same_rot(wr[n][1], wm[n][1], 1e-9), (t, n)


def test_paste_motion_and_layers():
    ch = tube_character()
    a = M.PasteMotion(src=["b0", "b1", "b2"], dst=["b2", "b3", "b4", "b5"]).apply(ch)
    on_b3 = [c for c in a.chains if "b3" in c.target_joints[:-1]]
    assert len(on_b3) == 1 and on_b3[0].params[0] == 0.0 and on_b3[0].params[-1] == ch.chains[0].params[2]
    layered = M.PasteLayer(src=["b0", "b1"], dst=["b3", "b4"]).apply(ch)
    assert sorted(c.layer for c in layered.chains) == [0, 1]
    rec = M.RecordLayer(track=0, dst=["b1", "b2", "b3"]).apply(ch)
    assert max(c.layer for c in rec.chains) == 1
    assert not np.allclose(pose_at(rec, 1.0)[1], pose_at(ch, 1.0)[1])


def test_cli_retarget_edit_pose(tmp_path, capsys):
    from animesh.app.cli import main
    from animesh.scenes.project import save_project
    p = tmp_path / "p.animesh"
    save_project(p, tube_character())
    ops = tmp_path / "ops.json"
    ops.write_text(json.dumps([{"op": "cut", "bone": "b3", "at": 0.5, "time": 1.0},
                               {"op": "merge", "part": "b3_root", "onto": "b1", "time": 1.0}]))
    q = tmp_path / "q.animesh"
    assert main(["edit", str(p), "--ops", str(ops), "--out", str(q)]) == 0
    capsys.readouterr()
    assert main(["pose", str(q), "--times", "0,1.0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["joints"][0] == "b0" and len(out["times"]) == 2 and len(out["shapes"]) == 1
    assert np.array(out["rotations"]).shape == (2, len(out["joints"]), 4)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([{"op": "remove_node", "node": "zz"}]))
    before = q.read_bytes()
    assert main(["edit", str(q), "--ops", str(bad), "--out", str(tmp_path / "r.animesh")]) == 2
    err = capsys.readouterr().err.strip()
    assert "op 0 (remove_node)" in err and "zz" in err and "\n" not in err
    assert q.read_bytes() == before


def test_undo_past_a_bounded_history_replays_to_the_same_bytes(monkeypatch):
    from animesh.systems.editing import log as log_module
    ch = tube_character()
    ops = [{"op": "insert_node", "bone": "b2", "at": 0.3}, {"op": "cut", "bone": "b4", "at": 0.5, "time": 0.7},
           {"op": "copy", "part": "b4_root", "as": "c_"}, {"op": "merge", "part": "c_b4_root", "onto": "b1", "time": 1.1},
           {"op": "time_shift", "part": "b2", "seconds": 0.2}]
    full = EditLog(ch)
    states = [ch] + [full.apply(o) for o in ops]
    # A history too small for more than the newest step: the older ones forget their Character.
    monkeypatch.setattr(log_module, "MAX_UNDO_BYTES", 1)
    small = EditLog(ch)
    for o in ops:
        small.apply(o)
    assert sum(op.before is not None for op in small.ops) < len(ops)
    for k in range(len(ops), 0, -1):
        back = small.undo()
        want = states[k - 1]
        for a, b in ((back.skeleton.offset, want.skeleton.offset), (back.modeling, want.modeling),
                     (back.bindings, want.bindings), (back.skin.rest_vertices, want.skin.rest_vertices)):
            assert a.tobytes() == b.tobytes()


def test_an_edit_past_the_joint_ceiling_is_refused_and_the_log_kept(monkeypatch):
    from animesh.systems.editing import log as log_module
    ch = tube_character()
    log = EditLog(ch)
    monkeypatch.setattr(log_module, "MAX_JOINTS", ch.skeleton.joint_count + 1)
    with pytest.raises(EditError, match="over the limit"):
        log.apply({"op": "copy", "part": "b2", "as": "c_"})
    assert log.current is ch and log.ops == [] and log.cursor == 0
