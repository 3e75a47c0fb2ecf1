"""A project's own motion leaves the program: ``animesh export PROJECT`` to GLB and BVH, read back
by our importers and, for BVH, by an independent reader (bvhio, from PyPI), gives the poses that
``animesh pose PROJECT`` gives, for a project with two chains, a time shift and a cut; and
``retarget --match K --flip-y`` stores what ``replay --match K --flip-y`` shows, onto a fresh
target or onto a project (a new layer, its edit log kept)."""
from __future__ import annotations

import json

import bvhio
import numpy as np
import pytest

from animesh.app import cli
from animesh.devices.bvh import read_bvh
from animesh.scenes.gltf_import import load_gltf_clip
from animesh.scenes.loaders import load_stream
from animesh.scenes.project import open_project
from animesh.systems.fk import forward_kinematics
from animesh.systems.retarget.chains import pose_at
from animesh.systems.retarget.root_motion import shift_positions

TENTACLE0 = ",".join(f"tentacle0_{i}" for i in range(12))
TENTACLE1 = ",".join(f"tentacle1_{i}" for i in range(12))
OPS = [{"op": "time_shift", "part": "tentacle1_0", "seconds": 0.5},
       {"op": "cut", "bone": "tentacle0_5", "at": 0.4, "time": 1.0}]
FPS = 30.0


def _main(argv, capsys) -> str:
    capsys.readouterr()
    rc = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    return cap.out


def _pose(project, times, capsys) -> tuple[list[str], np.ndarray]:
    out = json.loads(_main(["pose", project, "--times", ",".join(repr(float(t)) for t in times), "--json"], capsys))
    return out["joints"], np.array(out["positions"])


def _fk(clip):
    return forward_kinematics(clip.skeleton, None, clip.local_rotations, clip.local_translations)[0]


@pytest.fixture(scope="module")
def edited(tmp_path_factory):
    """The project (two chains, then a time shift and a cut) and its GLB and BVH exports."""
    d = tmp_path_factory.mktemp("project_export")
    raw, project = d / "walk.animesh", d / "edited.animesh"
    (d / "ops.json").write_text(json.dumps(OPS))
    for argv in (["retarget", "--stream", "walk", "--target", "squid",
                  "--bind", f"LeftArm,LeftForeArm,LeftHand={TENTACLE0}",
                  "--bind", f"RightArm,RightForeArm,RightHand={TENTACLE1}", "--out", raw],
                 ["edit", raw, "--ops", d / "ops.json", "--out", project],
                 ["export", project, "--out", d / "edited.glb", "--fps", FPS],
                 ["export", project, "--out", d / "edited.bvh", "--fps", FPS]):
        assert cli.main([str(a) for a in argv]) == 0
    return {"raw": raw, "project": project, "glb": d / "edited.glb", "bvh": d / "edited.bvh"}


def test_the_project_has_two_chains_a_time_shift_and_a_cut(edited):
    ch, log = open_project(edited["project"])
    assert [op.name for op in log.ops] == ["time_shift", "cut"]
    assert len(ch.shapes()) == 2 and len({c.track for c in ch.chains}) == 2
    assert {c.time_offset for c in ch.chains} == {0.0, -0.5}


def test_inspect_gives_the_span_that_export_writes(edited, capsys):
    """The shifted chain ends half a second after the stream: inspect says so, and the GLB's
    animation is that long."""
    seconds = json.loads(_main(["inspect", edited["project"], "--json"], capsys))["seconds"]
    walk = load_stream("walk").duration
    assert seconds == pytest.approx(walk + 0.5, abs=1e-6)
    clip = load_gltf_clip(str(edited["glb"]))
    assert clip.duration == pytest.approx(seconds, abs=1.0 / FPS)


def _compare(names_a, pos_a, names_b, pos_b, size, tol=2e-5):
    """Positions of the joints both name, within ``tol`` of the character's size."""
    shared = [n for n in names_a if n in names_b]
    ia = [names_a.index(n) for n in shared]
    ib = [names_b.index(n) for n in shared]
    err = np.abs(pos_a[:, ia] - pos_b[:, ib]).max()
    assert err < tol * size, f"{err / size:.2e} of the size"
    return shared


def test_glb_read_back_by_our_importer_poses_as_the_project(edited, capsys):
    clip = load_gltf_clip(str(edited["glb"]))
    ch, _ = open_project(edited["project"])
    assert clip.duration == pytest.approx(4.3583159 + 0.5, abs=1e-5)  # the whole motion, shift included
    names, want = _pose(edited["project"], clip.times[::3], capsys)
    size = np.ptp(want.reshape(-1, 3), axis=0).max()
    shared = _compare(clip.skeleton.names, _fk(clip)[::3], names, want, size)
    assert len(shared) == ch.skeleton.joint_count == 104
    # The edits are in the file: the unedited project poses differently.
    _, raw = _pose(edited["raw"], clip.times[::3], capsys)
    moved = [names.index(n) for n in names if n.startswith("tentacle1")]
    assert np.abs(raw[:, moved] - want[:, moved]).max() > 0.05 * size


def test_bvh_read_back_by_our_reader_poses_as_the_project(edited, capsys):
    clip = read_bvh(edited["bvh"])
    assert clip.frame_count == int(np.floor((4.3583159 + 0.5) * FPS)) + 1
    names, want = _pose(edited["project"], np.arange(clip.frame_count)[::4] / FPS, capsys)
    size = np.ptp(want.reshape(-1, 3), axis=0).max()
    shared = _compare(clip.skeleton.names, _fk(clip)[::4], names, want, size)
    assert len(shared) == 104


def test_bvh_read_back_by_bvhio_poses_as_the_project(edited, capsys):
    root = bvhio.readAsHierarchy(str(edited["bvh"]))
    layout = [j for j, _, _ in root.layout()]
    names = [j.Name for j in layout]
    frames = list(range(0, root.getKeyframeRange()[1] + 1, 4))
    got = np.empty((len(frames), len(layout), 3))
    for k, f in enumerate(frames):
        root.loadPose(f)
        got[k] = [tuple(j.PositionWorld) for j in layout]
    pnames, want = _pose(edited["project"], np.array(frames) / FPS, capsys)
    size = np.ptp(want.reshape(-1, 3), axis=0).max()
    assert len(_compare(names, got, pnames, want, size)) == 104


# --------------------------------------------------------------------------- retarget settings

def _replay_json(capsys, *argv) -> dict:
    return json.loads(_main(["replay", *argv, "--json"], capsys))


def test_retarget_match_flip_is_what_replay_showed(tmp_path, capsys):
    project = tmp_path / "m.animesh"
    _main(["retarget", "--stream", "walk", "--target", "squid", "--match", "1", "--extend", "--flip-y",
           "--out", project], capsys)
    shown = _replay_json(capsys, "--stream", "walk", "--target", "squid", "--match", "1", "--extend", "--flip-y",
                         "--out", tmp_path / "shown.npz")
    plain = _replay_json(capsys, "--stream", "walk", "--target", "squid", "--match", "1", "--extend")
    assert shown["poses_sha256"] != plain["poses_sha256"]  # the flip changes the motion
    assert _replay_json(capsys, "--target", project)["poses_sha256"] == shown["poses_sha256"]
    npz = np.load(tmp_path / "shown.npz")
    rows = np.arange(0, len(npz["times"]), 37)
    names, pos = _pose(project, npz["times"][rows], capsys)
    assert names == list(npz["joint_names"])
    np.testing.assert_allclose(pos, npz["world_positions"][rows], atol=1e-9)
    _main(["export", project, "--out", tmp_path / "m.glb"], capsys)
    clip = load_gltf_clip(str(tmp_path / "m.glb"))
    at = np.rint(clip.times[::5] * 120).astype(int)
    ok = at < len(npz["times"])
    size = np.ptp(npz["world_positions"][0], axis=0).max()
    _compare(clip.skeleton.names, _fk(clip)[::5][ok], names, npz["world_positions"][at[ok]], size, tol=1e-4)
    ch, _ = open_project(project)
    assert ch.meta["retarget"]["match"] == 1 and ch.meta["retarget"]["flip_y"] is True


def test_retarget_onto_a_project_adds_a_layer_and_keeps_the_log(tmp_path, capsys):
    first, second = tmp_path / "a.animesh", tmp_path / "b.animesh"
    (tmp_path / "ops.json").write_text(json.dumps(OPS[:1]))
    _main(["retarget", "--stream", "walk", "--target", "squid", "--bind", f"LeftArm,LeftForeArm,LeftHand={TENTACLE0}",
           "--out", first], capsys)
    _main(["edit", first, "--ops", tmp_path / "ops.json", "--out", first], capsys)
    before, log_before = open_project(first)
    _main(["retarget", "--stream", "walk", "--target", first, "--bind", f"RightArm,RightForeArm,RightHand={TENTACLE1}",
           "--out", second], capsys)
    after, log = open_project(second)
    assert [op.name for op in log.ops] == ["time_shift", "add_take"] and log.cursor == 2
    assert [c.target_joints for c in after.chains[:len(before.chains)]] == [c.target_joints for c in before.chains]
    assert after.chains[-1].layer == max(c.layer for c in before.chains) + 1
    assert after.takes[-1].name.startswith("retarget")
    # The old motion is kept: the left tentacle poses as before, the right one now moves.
    times = np.linspace(0, 4, 9)
    names, p_before = _pose(first, times, capsys)
    _, p_after = _pose(second, times, capsys)
    left = [names.index(n) for n in names if n.startswith("tentacle0")]
    right = [names.index(n) for n in names if n.startswith("tentacle1")]
    np.testing.assert_allclose(p_after[:, left], p_before[:, left], atol=1e-12)
    assert np.abs(p_after[:, right] - p_before[:, right]).max() > 0.05
    # Undo of the new layer gives the first project back.
    log.undo()
    # (``pose`` adds the project's root motion: the walk's travel moves the whole squid.)
    np.testing.assert_allclose(shift_positions(log.current, times, pose_at(log.current, times)[0]), p_before,
                               atol=1e-12)
