"""Motion-preserving editing end to end: the squid animated by the walk (``animesh retarget``) is cut, a tentacle
copied and merged back elsewhere, and the edited project replays with its motion intact
(``animesh replay`` with no stream); ``animesh pose`` agrees with the replay; the project
survives save → load → save byte for byte; a save that dies midway leaves the old file.

Two real CLI processes (retarget, replay); everything else in-process to stay fast."""
from __future__ import annotations

import json
import os
import zipfile

import numpy as np
import pytest
import trimesh

from animesh.app import cli
from animesh.components import quat
from animesh.engine.errors import FormatError
from animesh.scenes.project import FORMAT_VERSION, open_project, save_project

AT = 0.5
OPS = [
    {"op": "cut", "bone": "tentacle0_5", "at": AT, "time": 1.0},           # tentacle0 in two
    {"op": "copy", "part": "tentacle1_0", "as": "copy_"},                  # a second tentacle1
    {"op": "merge", "part": "copy_tentacle1_0", "onto": "mantle_1", "time": 1.0},
    {"op": "merge", "part": "tentacle0_5_root", "onto": "mantle_tip", "time": 1.5},
]
CUT_OFF = [f"tentacle0_{k}" for k in range(5, 12)]     # the joints below the cut
TENTACLE1 = [f"tentacle1_{k}" for k in range(12)]


@pytest.fixture(scope="module")
def edited(tmp_path_factory, run_cli):
    d = tmp_path_factory.mktemp("edit_squid")
    p, q, npz = d / "P.animesh", d / "Q.animesh", d / "poses.npz"
    rc, out, err = run_cli("retarget", "--stream", "walk", "--target", "squid", "--out", p)
    assert rc == 0, err
    original, log = open_project(p)
    log.run(OPS)
    save_project(q, log.current, log)
    rc, out, err = run_cli("replay", "--target", q, "--json", "--out", npz)
    assert rc == 0, err
    with np.load(npz, allow_pickle=False) as z:
        poses = {k: z[k] for k in z.files}
    return dict(dir=d, p=p, q=q, original=original, current=log.current, report=json.loads(out), poses=poses)


def _rel(rot, pos, names, root, joints):
    """Rotations (T, N, 4) and positions (T, N, 3) of ``joints`` in the frame of ``root``."""
    i = names.index(root)
    idx = [names.index(n) for n in joints]
    inv = quat.conjugate(rot[:, i])[:, None]
    return quat.multiply(inv, rot[:, idx]), quat.rotate(inv, pos[:, idx] - pos[:, i][:, None])


def _same_rotations(a, b, tol=1e-9):
    """Quaternion arrays equal up to sign, element by element."""
    d = np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))
    return float(d.max()) < tol


def _original_pose(edited):
    from animesh.systems.retarget.chains import pose_at
    from animesh.systems.retarget.root_motion import shift_positions
    times = edited["poses"]["times"]
    pos, rot = pose_at(edited["original"], times)
    return shift_positions(edited["original"], times, pos), rot  # with the project's root motion


def test_the_edited_project_replays_its_own_motion(edited):
    rep, poses, q = edited["report"], edited["poses"], edited["current"]
    assert rep["bindings"] == [] and rep["ticks"] == len(poses["times"])
    longest = max(t.duration for t in q.tracks)
    assert abs(rep["seconds"] - longest) <= 1.0 / 120.0
    assert list(poses["joint_names"]) == q.skeleton.names
    assert len(q.shapes()) == 1                     # both grafts joined the body again
    assert "copy_tentacle1_11" in q.skeleton.names and "tentacle0_5_root" in q.skeleton.names
    assert np.all(np.isfinite(poses["world_positions"])) and np.all(np.isfinite(poses["world_rotations"]))
    m = trimesh.Trimesh(q.skin.rest_vertices, q.skin.triangles, process=False)
    assert m.is_watertight and m.body_count == 1
    assert q.skin.vertex_count > edited["original"].skin.vertex_count   # the copy brought its skin


def test_the_copied_tentacle_moves_like_the_original_relative_to_its_root(edited):
    poses = edited["poses"]
    names = list(poses["joint_names"])
    p_pos, p_rot = _original_pose(edited)
    orig = edited["original"].skeleton.names
    r0, x0 = _rel(p_rot, p_pos, orig, "tentacle1_0", TENTACLE1[1:])
    r1, x1 = _rel(poses["world_rotations"], poses["world_positions"], names, "copy_tentacle1_0",
                  ["copy_" + n for n in TENTACLE1[1:]])
    # the tentacle does move over the walk (so equality is not the trivial rest pose)
    assert float(quat.angle_between(r0[0, -1], r0[:, -1]).max()) > 0.5
    assert _same_rotations(r0, r1)
    np.testing.assert_allclose(x1, x0, atol=1e-9)
    # ...while the copy's root itself sits on the mantle, far from the original's
    assert np.linalg.norm(poses["world_positions"][:, names.index("copy_tentacle1_0")]
                          - p_pos[:, orig.index("tentacle1_0")], axis=1).min() > 0.05


def test_the_cut_off_half_keeps_its_motion_relative_to_the_cut_point(edited):
    poses = edited["poses"]
    names = list(poses["joint_names"])
    p_pos, p_rot = _original_pose(edited)
    osk = edited["original"].skeleton
    orig = osk.names
    # in the original the cut point rides on the bone tentacle0_4 → tentacle0_5
    i4 = orig.index("tentacle0_4")
    cut_point = p_pos[:, i4] + quat.rotate(p_rot[:, i4], AT * osk.offset[orig.index("tentacle0_5")])
    pos0 = np.concatenate([cut_point[:, None], p_pos], axis=1)
    rot0 = np.concatenate([p_rot[:, i4][:, None], p_rot], axis=1)
    r0, x0 = _rel(rot0, pos0, ["<cut>"] + orig, "<cut>", CUT_OFF)
    r1, x1 = _rel(poses["world_rotations"], poses["world_positions"], names, "tentacle0_5_root", CUT_OFF)
    assert float(quat.angle_between(r0[0, -1], r0[:, -1]).max()) > 0.3
    assert _same_rotations(r0, r1)
    np.testing.assert_allclose(x1, x0, atol=1e-9)
    # the half now hangs from the mantle tip, where the merge put it
    tip = poses["world_positions"][:, names.index("mantle_tip")]
    np.testing.assert_allclose(poses["world_positions"][:, names.index("tentacle0_5_root")], tip, atol=1e-9)


def test_the_untouched_tentacle_keeps_its_world_motion(edited):
    poses = edited["poses"]
    names = list(poses["joint_names"])
    p_pos, p_rot = _original_pose(edited)
    orig = edited["original"].skeleton.names
    a = [orig.index(n) for n in TENTACLE1]
    b = [names.index(n) for n in TENTACLE1]
    assert _same_rotations(p_rot[:, a], poses["world_rotations"][:, b])
    np.testing.assert_allclose(poses["world_positions"][:, b], p_pos[:, a], atol=1e-9)


def test_pose_agrees_with_the_replay_at_the_same_times(edited, capsys):
    poses = edited["poses"]
    ticks = [0, 61, 250, len(poses["times"]) - 1]
    times = ",".join(repr(float(poses["times"][i])) for i in ticks)
    assert cli.main(["pose", str(edited["q"]), "--times", times, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["joints"] == list(poses["joint_names"])
    np.testing.assert_allclose(out["positions"], poses["world_positions"][ticks], atol=1e-9)
    assert _same_rotations(np.array(out["rotations"]), poses["world_rotations"][ticks])
    assert out["shapes"] == edited["current"].shapes()


def test_the_project_survives_save_load_save_byte_for_byte(edited, tmp_path):
    ch, log = open_project(edited["q"])
    assert [o.to_json() for o in log.ops] == OPS and log.cursor == len(OPS)
    again = tmp_path / "again.animesh"
    save_project(again, ch, log)
    assert again.read_bytes() == edited["q"].read_bytes()
    # the stored base lets undo cross sessions: four undos give back the retargeted squid
    for _ in OPS:
        back = log.undo()
    assert back.skeleton.names == edited["original"].skeleton.names
    np.testing.assert_array_equal(back.skin.rest_vertices, edited["original"].skin.rest_vertices)


def test_a_save_that_dies_midway_leaves_the_old_project(edited, tmp_path, monkeypatch):
    target = tmp_path / "Q.animesh"
    target.write_bytes(edited["q"].read_bytes())
    old = target.read_bytes()
    ch, log = open_project(target)
    log.undo()
    real = zipfile.ZipFile.writestr
    written = []

    def dies(self, info, data, *a, **k):
        if len(written) == 20:      # the process is killed with the zip half written
            raise KeyboardInterrupt("killed midway")
        written.append(info)
        return real(self, info, data, *a, **k)
    monkeypatch.setattr(zipfile.ZipFile, "writestr", dies)
    with pytest.raises(KeyboardInterrupt):
        save_project(target, log.current, log)
    monkeypatch.undo()
    assert len(written) == 20
    assert target.read_bytes() == old
    back, blog = open_project(target)
    assert back.skeleton.names == edited["current"].skeleton.names and blog.cursor == len(OPS)
    assert sorted(os.listdir(tmp_path)) == ["Q.animesh"]     # no temporary file left behind


def test_bad_op_on_the_squid_is_refused_and_the_project_is_unchanged(edited, tmp_path, capsys):
    q = tmp_path / "Q.animesh"
    q.write_bytes(edited["q"].read_bytes())
    before = q.read_bytes()
    ops = tmp_path / "bad.json"
    ops.write_text(json.dumps([{"op": "time_shift", "part": "copy_tentacle1_3", "seconds": 0.2},
                               {"op": "insert_node", "bone": "tentacle1_4", "at": 0.5},
                               {"op": "merge", "part": "mantle", "onto": "tentacle0_7", "time": 0.5}]))
    assert cli.main(["edit", str(q), "--ops", str(ops), "--out", str(q)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "op 2 (merge)" in err and "cycle" in err
    assert q.read_bytes() == before


def test_a_project_from_a_newer_animesh_is_refused_in_one_line(edited, tmp_path, capsys):
    newer = tmp_path / "newer.animesh"
    with zipfile.ZipFile(edited["q"]) as src, zipfile.ZipFile(newer, "w") as dst:
        for n in src.namelist():
            data = src.read(n)
            if n == "manifest.json":
                m = json.loads(data)
                m["format_version"] = FORMAT_VERSION + 1
                data = json.dumps(m).encode()
            dst.writestr(n, data)
    with pytest.raises(FormatError, match=f"version {FORMAT_VERSION + 1} is newer"):
        open_project(newer)
    for argv in (["pose", str(newer), "--times", "0"], ["replay", "--target", str(newer), "--json"]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "newer" in err and f"up to {FORMAT_VERSION}" in err
