"""BVH out keeps every source frame and writes names other readers can split (bvhio reads them)."""
from __future__ import annotations

import bvhio
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from animesh.components.character import Character
from animesh.components.skeleton import Skeleton
from animesh.devices.bvh import bvh_names, read_bvh
from animesh.scenes.gltf_export import export_bvh
from animesh.scenes.loaders import load_target
from animesh.systems.retarget.joints import joint_map

ARM = ["Hips", "Spine", "LeftArm", "LeftForeArm", "LeftHand"]


def _bvh_text(frames: int, frame_time: str = "0.033333") -> str:
    """A five-joint chain, ``frames`` frames of a bending arm, the frame time written rounded
    as 30 fps files write it."""
    rows = []
    for f in range(frames):
        a = 40.0 * f / max(frames - 1, 1)
        rows.append(" ".join(["0", "90", "0"] + ["0", "0", "0"] + ["0", f"{a:.4f}", "0"] * 4))
    head = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    body, close = "", ""
    for i, name in enumerate(ARM[1:]):
        pad = " " * (i + 1)
        body += f"{pad}JOINT {name}\n{pad}{{\n{pad} OFFSET 0 10 0\n{pad} CHANNELS 3 Zrotation Xrotation Yrotation\n"
        close = f"{pad}}}\n" + close
    end = " " * 5 + "End Site\n" + " " * 5 + "{\n" + " " * 6 + "OFFSET 0 5 0\n" + " " * 5 + "}\n"
    return (head + body + end + close + "}\n" + f"MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n"
            + "\n".join(rows) + "\n")


@pytest.mark.parametrize("frames", [2, 195])
def test_bvh_export_of_a_30_fps_stream_keeps_every_frame(run_cli, tmp_path, frames):
    src = tmp_path / "arm.bvh"
    src.write_text(_bvh_text(frames))
    out = tmp_path / "out.bvh"
    rc, text, err = run_cli("export", str(src), "--stream", str(src), "--out", str(out), timeout=300)
    assert rc == 0, err
    back = bvhio.readAsBvh(str(out))
    assert back.FrameCount == frames
    # The last frame is the source's last pose, not the one before it.
    got, want = read_bvh(out), read_bvh(src)
    np.testing.assert_allclose(got.local_rotations[-1] * np.sign(got.local_rotations[-1][:, 3:]),
                               want.local_rotations[-1] * np.sign(want.local_rotations[-1][:, 3:]), atol=1e-5)


def test_replay_of_a_30_fps_stream_reaches_its_last_frame(run_cli, tmp_path):
    import json
    src = tmp_path / "arm.bvh"
    src.write_text(_bvh_text(195, "0.0333333"))
    rc, text, err = run_cli("replay", "--stream", str(src), "--target", str(src), "--json", timeout=300)
    assert rc == 0, err
    res = json.loads(text)
    clip = read_bvh(src)
    assert res["seconds"] >= clip.duration - 1e-5 and res["ticks"] == 777


def _spaced_character() -> Character:
    names = ["PB Root", "PB Spine", "PB L Hand", "PB{R}Hand", "PB L Finger", "PB\tHead"]
    parent = np.array([-1, 0, 1, 1, 2, 1])
    off = np.array([[0, 0, 0], [0, 1, 0], [0.3, 0.2, 0], [-0.3, 0.2, 0], [0.2, 0, 0], [0, 0.4, 0]], float)
    sk = Skeleton(names, parent, off, np.tile([0.0, 0.0, 0.0, 1.0], (6, 1)))
    return Character("spaced", sk)


def test_bvh_names_are_readable_unique_and_keep_plain_names():
    assert bvh_names(["PB L Hand", "PB_L_Hand", "mixamorig:Hips", "a{b}", "", "x y"]) == [
        "PB_L_Hand", "PB_L_Hand_2", "mixamorig:Hips", "a_b_", "joint", "x_y"]


def test_names_with_spaces_are_read_by_bvhio_as_distinct_joints_and_map_back(tmp_path):
    ch = _spaced_character()
    path = tmp_path / "spaced.bvh"
    t = np.arange(3) / 30.0
    rot = np.tile(Rotation.from_euler("z", [[0], [10], [20]], degrees=True).as_quat()[:, None], (1, 6, 1))
    from animesh.scenes.gltf_export import SampledPoses
    export_bvh(path, ch, SampledPoses(t, rot, np.broadcast_to(ch.skeleton.offset, (3, 6, 3)).copy()))
    read = bvhio.readAsHierarchy(str(path))
    got = [j.Name for j, _, _ in read.layout()]
    assert "PB_L_Hand" in got and "PB_Head" in got and "PB_R_Hand" in got
    # Every joint is its own joint (bvhio reads the old file's 44 joints of Playbot as one "PB").
    assert len(set(got)) == len(got) == 6 + sum(1 for n in got if n.endswith("_end"))
    # Back in: the file's joints find their namesakes on the character.
    clip = read_bvh(path)
    pairs = dict((t, s) for s, t in joint_map(clip.skeleton, ch.skeleton))
    assert pairs == {"PB Root": "PB_Root", "PB Spine": "PB_Spine", "PB L Hand": "PB_L_Hand",
                     "PB{R}Hand": "PB_R_Hand", "PB L Finger": "PB_L_Finger", "PB\tHead": "PB_Head"}
