"""glTF through the command line: ``inspect`` reports what the MANIFEST states, ``--poses`` and
``replay`` with a glTF stream or target, ``export`` → ``inspect`` round trips, and bad files end
with exit status 2 and one line on stderr."""
from __future__ import annotations

import argparse
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from animesh.app import cli, cmd_inspect
from support.gltf_validator import errors, require_validator, validate

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "gltf"
FOX = DATA / "Fox.glb"
CYLINDER = DATA / "blender_io_03_skinned_cylinder" / "03_skinned_cylinder.gltf"
SIMPLE = DATA / "SimpleSkin.gltf"

# The gltf table of the assets MANIFEST: vertices, joints, animations (name → seconds where stated).
MANIFEST = {
    "Fox.glb": {"vertices": 1728, "joints": 24, "animations": ["Survey", "Walk", "Run"]},
    "SimpleSkin.gltf": {"vertices": 10, "triangles": 8, "joints": 2, "animations": 1, "duration": 5.5},
    "assimp_quad_skin.glb": {"vertices": 4, "joints": 10},
    "blender_io_03_skinned_cylinder/03_skinned_cylinder.gltf": {"vertices": 750, "joints": 4, "animations": 1},
}
GENERATOR = sorted(str(p.relative_to(DATA)) for p in (DATA / "asset_generator_skin").rglob("*.gltf"))

# The Fox's front legs (a quadruped's front legs are its "arms"), shoulder → paw.
FOX_LEFT_FRONT = "b_LeftUpperArm_09,b_LeftForeArm_010,b_LeftHand_011"
FOX_RIGHT_FRONT = "b_RightUpperArm_06,b_RightForeArm_07,b_RightHand_08"
TENTACLE0 = ",".join(f"tentacle0_{i}" for i in range(12))
TENTACLE1 = ",".join(f"tentacle1_{i}" for i in range(12))


def inspect_json(path, capsys) -> dict:
    capsys.readouterr()
    assert cmd_inspect.run(argparse.Namespace(file=str(path), json=True, poses=None)) == 0
    return json.loads(capsys.readouterr().out)


def check_manifest(info: dict, want: dict) -> None:
    assert info["kind"] == "character"
    assert info["vertices"] == want["vertices"]
    assert len(info["joints"]) == want["joints"]
    assert sum(info["skins"]["joint_counts"]) >= want["joints"]
    if "triangles" in want:
        assert info["triangles"] == want["triangles"]
    anims = want.get("animations")
    if isinstance(anims, list):
        assert [a["name"] for a in info["animations"]] == anims
    elif anims is not None:
        assert len(info["animations"]) == anims
    if "duration" in want:
        assert info["animations"][0]["duration"] == pytest.approx(want["duration"], abs=1e-4)


def test_inspect_subprocess_reports_the_manifest_counts(run_cli):
    for name in ("Fox.glb", "blender_io_03_skinned_cylinder/03_skinned_cylinder.gltf"):
        rc, out, err = run_cli("inspect", DATA / name, "--json")
        assert rc == 0, err
        check_manifest(json.loads(out), MANIFEST[name])


@pytest.mark.parametrize("name", ["SimpleSkin.gltf", "assimp_quad_skin.glb"])
def test_inspect_in_process_reports_the_manifest_counts(name, capsys):
    check_manifest(inspect_json(DATA / name, capsys), MANIFEST[name])


def _raw_counts(path: Path) -> dict:
    """Counts read straight from the glTF JSON: POSITION counts of every mesh node, distinct skin
    joints, and each animation's key span from its sampler inputs' min / max."""
    doc = json.loads(path.read_text())
    acc = doc["accessors"]
    verts = sum(acc[p["attributes"]["POSITION"]]["count"] for n in doc["nodes"] if "mesh" in n
                for p in doc["meshes"][n["mesh"]]["primitives"])
    joints = {j for s in doc.get("skins", []) for j in s["joints"]}
    spans = []
    for a in doc.get("animations", []):
        ins = [acc[s["input"]] for s in a["samplers"]]
        spans.append(max(i["max"][0] for i in ins) - min(i["min"][0] for i in ins))
    return {"vertices": verts, "joints": len(joints), "skin_joints": [len(s["joints"]) for s in doc.get("skins", [])],
            "spans": spans}


@pytest.mark.parametrize("name", GENERATOR)
def test_inspect_asset_generator_files_match_their_json(name, capsys):
    # The MANIFEST gives no counts for these edge cases: the file's own JSON is the reference.
    info = inspect_json(DATA / name, capsys)
    raw = _raw_counts(DATA / name)
    assert info["vertices"] == raw["vertices"]
    assert len(info["joints"]) == raw["joints"]
    assert info["skins"]["joint_counts"] == raw["skin_joints"]
    assert [a["duration"] for a in info["animations"]] == pytest.approx(raw["spans"], abs=1e-5)
    # Their READMEs: 01, 05, 06 and 08 animate a joint; the others are still.
    animated = name.split("/")[-1] in {f"Animation_Skin_0{i}.gltf" for i in (1, 5, 6, 8)}
    assert len(info["animations"]) == (1 if animated else 0)


def _glb_accessor(doc: dict, blob: bytes, i: int) -> np.ndarray:
    a = doc["accessors"][i]
    bv = doc["bufferViews"][a["bufferView"]]
    n = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[a["type"]]
    assert a["componentType"] == 5126 and "byteStride" not in bv
    off = bv.get("byteOffset", 0) + a.get("byteOffset", 0)
    return np.frombuffer(blob, np.float32, a["count"] * n, off).reshape(a["count"], n).astype(np.float64)


def _fox_world_poses(anim_name: str):
    """Key times and world matrices of every node of the Fox's animation, composed from its raw
    node TRS and channel keys (4x4 matrices, scipy quaternions), independent of the importer."""
    data = FOX.read_bytes()
    n_json = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + n_json])
    blob = data[28 + n_json:]
    anim = next(a for a in doc["animations"] if a["name"] == anim_name)
    times = None
    local = {}
    for ch in anim["channels"]:
        s = anim["samplers"][ch["sampler"]]
        assert s.get("interpolation", "LINEAR") == "LINEAR"
        t = _glb_accessor(doc, blob, s["input"])[:, 0]
        times = t if times is None else times
        np.testing.assert_array_equal(t, times)  # one shared key track: keys are exact poses
        local[(ch["target"]["node"], ch["target"]["path"])] = _glb_accessor(doc, blob, s["output"])
    nodes = doc["nodes"]
    parent = {c: i for i, nd in enumerate(nodes) for c in nd.get("children", [])}
    world = np.zeros((len(times), len(nodes), 4, 4))
    order = []
    stack = [i for i in range(len(nodes)) if i not in parent]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(nodes[i].get("children", []))
    for f in range(len(times)):
        for i in order:
            nd = nodes[i]
            t = local.get((i, "translation"), [nd.get("translation", [0, 0, 0])] * len(times))[f]
            q = local.get((i, "rotation"), [nd.get("rotation", [0, 0, 0, 1])] * len(times))[f]
            m = np.eye(4)
            m[:3, :3] = Rotation.from_quat(q).as_matrix() * np.asarray(nd.get("scale", [1, 1, 1]))
            m[:3, 3] = t
            world[f, i] = world[f, parent[i]] @ m if i in parent else m
    return times, [nd.get("name") for nd in nodes], world


def test_inspect_poses_of_fox_walk_are_the_files_forward_kinematics(tmp_path):
    out = tmp_path / "walk.npz"
    assert cli.main(["inspect", f"{FOX}#Walk", "--poses", str(out), "--json"]) == 0
    d = np.load(out)
    times, node_names, world = _fox_world_poses("Walk")
    names = [str(n) for n in d["joint_names"]]
    j = len(names)
    assert d["times"].shape == (len(times),) and d["world_positions"].shape == (len(times), j, 3)
    assert d["world_rotations"].shape == (len(times), j, 4) and j == 24
    np.testing.assert_allclose(d["times"], times - times[0], atol=1e-6)
    joints = world[:, [node_names.index(n) for n in names]]
    size = np.ptp(joints[0, :, :3, 3], axis=0).max()
    np.testing.assert_allclose(d["world_positions"], joints[:, :, :3, 3], atol=1e-5 * size)
    want = Rotation.from_matrix(joints[:, :, :3, :3].reshape(-1, 3, 3))
    got = Rotation.from_quat(d["world_rotations"].reshape(-1, 4))
    assert np.max((want.inv() * got).magnitude()) < 1e-5
    # The walk moves the legs: a front paw travels a good part of the body's size.
    paw = names.index("b_LeftHand_011")
    assert np.ptp(d["world_positions"][:, paw], axis=0).max() > 0.1 * size


def test_inspect_unknown_animation_names_the_ones_there(capsys):
    assert cli.main(["inspect", f"{FOX}#Jump", "--poses", "x.npz"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Jump" in err[0] and "Walk" in err[0]


# --------------------------------------------------------------------------- replay

def test_fox_walk_drives_the_squid_tentacles(run_cli, tmp_path, capsys):
    out = tmp_path / "squid.npz"
    args = ["replay", "--stream", f"{FOX}#Walk", "--target", "squid", "--bind", f"{FOX_LEFT_FRONT}={TENTACLE0}",
            "--bind", f"{FOX_RIGHT_FRONT}={TENTACLE1}", "--json"]
    rc, stdout, err = run_cli(*args, "--out", out)
    assert rc == 0, err
    first = json.loads(stdout)
    assert len(first["bindings"]) == 2
    d = np.load(out)
    names = [str(n) for n in d["joint_names"]]
    wp = d["world_positions"]
    assert d["times"][-1] == pytest.approx(0.708, abs=0.02)  # the length of the Fox's walk cycle
    tip0, tip1 = wp[:, names.index("tentacle0_11")], wp[:, names.index("tentacle1_11")]
    length = np.linalg.norm(tip0[0] - wp[0, names.index("tentacle0_0")])
    assert np.ptp(tip0, axis=0).max() > 0.25 * length and np.ptp(tip1, axis=0).max() > 0.25 * length
    # Front legs alternate in a walk, so the two tentacles swing against each other.
    axis = int(np.argmax(np.ptp(tip0, axis=0)))
    assert np.corrcoef(tip0[:, axis], tip1[:, axis])[0, 1] < -0.5
    # The arms left unbound stay still on the body (the body moves with the walk's root motion).
    unbound = [i for i, n in enumerate(names) if n.startswith("arm")]
    body = wp[:, names.index("mantle")][:, None]
    assert np.ptp(wp[:, unbound] - body, axis=0).max() < 1e-9
    capsys.readouterr()
    assert cli.main(args) == 0  # a second run, in this process: the same poses
    assert json.loads(capsys.readouterr().out)["poses_sha256"] == first["poses_sha256"]


def test_walk_drives_an_imported_fox(tmp_path, capsys):
    out = tmp_path / "fox.npz"
    assert cli.main(["replay", "--stream", "walk", "--target", str(FOX), "--bind",
                     f"LeftArm,LeftForeArm,LeftHand={FOX_LEFT_FRONT}", "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["seconds"] == pytest.approx(4.35, abs=0.02)
    d = np.load(out)
    names = [str(n) for n in d["joint_names"]]
    _, node_names, _ = _fox_world_poses("Walk")
    assert sorted(names) == sorted(n for n in node_names if n.startswith(("b_", "_rootJoint")))
    wp = d["world_positions"]
    size = np.ptp(wp[0], axis=0).max()
    assert np.ptp(wp[:, names.index("b_LeftHand_011")], axis=0).max() > 0.1 * size
    # The unbound leg stays still on the body (the body moves with the walk's root motion).
    body = wp[:, names.index("_rootJoint")]
    assert np.ptp(wp[:, names.index("b_RightHand_08")] - body, axis=0).max() < 1e-9 * size


# --------------------------------------------------------------------------- export round trip

@pytest.fixture(scope="module")
def squid_glb(tmp_path_factory, run_cli):
    out = tmp_path_factory.mktemp("export") / "squid.glb"
    rc, stdout, err = run_cli("export", "squid", "--stream", "walk", "--out", out)
    assert rc == 0, err
    assert "wrote" in stdout
    return out


def test_exported_squid_inspects_as_an_animated_character(squid_glb, capsys):
    info = inspect_json(squid_glb, capsys)
    assert len(info["joints"]) >= 100 and info["skins"]["count"] == 1
    assert info["vertices"] > 1000 and info["warnings"] == []
    assert len(info["animations"]) == 1
    assert info["animations"][0]["duration"] == pytest.approx(523 / 120, abs=1e-4)  # the whole walk: 524 frames at 120 Hz


@require_validator()
def test_exported_squid_passes_the_khronos_validator(squid_glb):
    report = validate(squid_glb)
    assert errors(report) == []
    assert report["info"]["animationCount"] == 1 and report["info"]["hasSkins"]


# --------------------------------------------------------------------------- bad input

def _bad_file(kind: str, d: Path) -> tuple[Path, str]:
    """A broken copy of a test file and a word its error line must contain."""
    if kind == "truncated":
        p = d / "fox_cut.glb"
        p.write_bytes(FOX.read_bytes()[:5000])
        return p, "truncated"
    if kind == "missing_buffer":
        p = d / CYLINDER.name
        shutil.copy(CYLINDER, p)  # without its .bin
        return p, "not found"
    if kind == "nan":
        p = d / CYLINDER.name
        shutil.copy(CYLINDER, p)
        raw = bytearray(CYLINDER.with_suffix(".bin").read_bytes())
        doc = json.loads(CYLINDER.read_text())
        pos = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
        at = doc["bufferViews"][pos["bufferView"]].get("byteOffset", 0) + pos.get("byteOffset", 0) + 12 * 7
        raw[at:at + 4] = struct.pack("<f", float("nan"))
        p.with_suffix(".bin").write_bytes(bytes(raw))
        return p, "NaN"
    doc = json.loads(SIMPLE.read_text())
    if kind == "index":
        doc["skins"][0]["joints"].append(len(doc["nodes"]) + 4)
        word = "out of range"
    else:  # cyclic: the last node's child is the root, closing a loop 0 → 1 → 2 → 0
        doc["nodes"][-1]["children"] = [0]
        word = "cyclic"
    p = d / f"simple_{kind}.gltf"
    p.write_text(json.dumps(doc))
    return p, word


BAD = ["truncated", "missing_buffer", "index", "nan", "cyclic"]


@pytest.mark.parametrize("command", ["inspect", "replay", "export"])
@pytest.mark.parametrize("kind", BAD)
def test_bad_file_is_one_line_and_exit_status_2(kind, command, tmp_path, capsys):
    path, word = _bad_file(kind, tmp_path)
    argv = {"inspect": ["inspect", str(path), "--json"],
            "replay": ["replay", "--stream", "walk", "--target", str(path)],
            "export": ["export", str(path), "--out", str(tmp_path / "out.glb")]}[command]
    capsys.readouterr()
    assert cli.main(argv) == 2
    cap = capsys.readouterr()
    lines = cap.err.splitlines()
    assert len(lines) == 1, cap.err
    assert word in lines[0] and path.name in lines[0]
    assert "Traceback" not in cap.err and "internal error" not in cap.err
    assert not (tmp_path / "out.glb").exists()


def test_bad_stream_in_a_real_process_prints_no_traceback(run_cli, tmp_path):
    path, word = _bad_file("truncated", tmp_path)
    rc, out, err = run_cli("replay", "--stream", f"{path}#Walk", "--target", "squid")
    assert rc == 2
    assert len(err.splitlines()) == 1 and word in err and "Traceback" not in err
