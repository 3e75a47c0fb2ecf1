"""Files past the readers' ceilings (engine/limits.py) are refused while they are parsed: one line
naming the limit, status 2, quickly and within a memory limit, whatever command reads them."""
import json
import re

import numpy as np
import pytest

from animesh.components.motion import MotionTrack
from animesh.scenes.project import save_project
from support.fuzz import Worker, outcome
from support.paths import DATA
from support.project_character import character

LIMIT = 3 << 30  # bytes of address space per command


@pytest.fixture(scope="module")
def worker():
    w = Worker(LIMIT)
    yield w
    w.close()


def _bvh_chain(n: int, frames: int = 2) -> str:
    out = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for k in range(1, n):
        out += [f"JOINT j{k}", "{", "OFFSET 0 0.01 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    out += ["End Site", "{", "OFFSET 0 0.01 0", "}"] + ["}"] * n
    out += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333"] + [" ".join(["0"] * (3 * n))] * frames
    return "\n".join(out) + "\n"


def _bvh_wide(n: int) -> str:
    out = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for k in range(n):
        out += [f"JOINT j{k}", "{", "OFFSET 0 0.01 0", "CHANNELS 3 Zrotation Xrotation Yrotation",
                "End Site", "{", "OFFSET 0 0.01 0", "}", "}"]
    out += ["}", "MOTION", "Frames: 1", "Frame Time: 0.0333", " ".join(["0"] * (3 * n + 3))]
    return "\n".join(out) + "\n"


def _gltf_nodes(nodes: list) -> dict:
    return {"asset": {"version": "2.0"}, "nodes": nodes, "scenes": [{"nodes": [0]}], "scene": 0}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ceilings")
    (d / "chain100k.bvh").write_text(_bvh_chain(100_000))
    (d / "wide100k.bvh").write_text(_bvh_wide(100_000))
    (d / "deep.bvh").write_text(_bvh_chain(1_200))
    # 11 joints (one End Site) × 1,000,000 frames: 11 million poses, past the 10 million ceiling.
    head = _bvh_chain(10, frames=0).split("MOTION")[0]
    with open(d / "long.bvh", "w") as fh:
        fh.write(head + "MOTION\nFrames: 1000000\nFrame Time: 0.0083\n")
        row = " ".join(["0"] * 30) + "\n"
        for _ in range(100):
            fh.write(row * 10_000)
    walk = (DATA / "pybvh_standard_skeleton.bvh").read_text()
    (d / "token.bvh").write_text(walk.replace("Hips", "H" * 10_000_000, 1))
    (d / "far.bvh").write_text(re.sub(r"OFFSET[^\n]*", "OFFSET -1e308 0 0", walk, count=1))
    many = [{"children": [1]}] + [{} for _ in range(1, 1_000_000)]
    many[0]["children"] = list(range(1, 1_000_000))
    (d / "nodes1m.gltf").write_text(json.dumps(_gltf_nodes(many)))
    chain = [{"children": [k + 1]} for k in range(299_999)] + [{}]
    (d / "chain300k.gltf").write_text(json.dumps(_gltf_nodes(chain)))
    deep = [{"children": [k + 1]} for k in range(1_499)] + [{}]
    (d / "deep.gltf").write_text(json.dumps(_gltf_nodes(deep)))
    skin = json.loads((DATA / "gltf" / "SimpleSkin.gltf").read_text())
    big = json.loads(json.dumps(skin))
    big["nodes"][1]["scale"] = [1e38, 1e38, 1e38]
    (d / "scale.gltf").write_text(json.dumps(big))
    nomin = json.loads(json.dumps(skin))
    nomin["accessors"][0]["min"] = [None]
    (d / "min.gltf").write_text(json.dumps(nomin))
    # A project whose 300 tracks all name one member of 40,000 frames: 48 million rotations.
    ch = character()
    t0 = ch.tracks[0]
    n = 40_000
    big = MotionTrack(np.arange(n) / 120.0, t0.params, t0.basis, np.repeat(t0.rotations[:1], n, axis=0),
                      t0.source_joints, "big")
    ch.tracks = [big] * 300
    save_project(d / "shared.animesh", ch)
    return d


REFUSED = [
    (["inspect", "chain100k.bvh"], "10000 joints"),
    (["replay", "--stream", "chain100k.bvh", "--target", "squid"], "10000 joints"),
    (["match", "--source", "chain100k.bvh", "--target", "squid"], "10000 joints"),
    (["inspect", "wide100k.bvh"], "10000 joints"),
    (["inspect", "deep.bvh"], "1000 deep"),
    (["inspect", "long.bvh"], "10000000 poses"),
    (["inspect", "token.bvh"], "the limit is 1000"),
    (["inspect", "far.bvh"], "limit of a distance"),
    (["replay", "--stream", "walk", "--target", "far.bvh", "--match", "0"], "limit of a distance"),
    (["inspect", "nodes1m.gltf"], "over the limit of 10000"),
    (["replay", "--stream", "walk", "--target", "nodes1m.gltf"], "over the limit of 10000"),
    (["export", "nodes1m.gltf", "--out", "x.glb"], "over the limit of 10000"),
    (["inspect", "chain300k.gltf"], "over the limit of 10000"),
    (["inspect", "deep.gltf"], "1000 deep"),
    (["inspect", "scale.gltf"], "nodes[1].scale"),
    (["inspect", "min.gltf"], "accessors[0].min"),
    (["replay", "--target", "shared.animesh"], "over the limit of 10000000"),
    (["pose", "shared.animesh", "--times", "0"], "over the limit of 10000000"),
]


@pytest.mark.slow
@pytest.mark.parametrize("argv,needle", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_past_a_ceiling_is_one_line_quickly(worker, files, argv, needle):
    result = worker.run(argv, str(files), timeout=120)
    assert outcome(result) == "refused", {k: str(v)[:400] for k, v in result.items()}
    assert needle in result["stderr"], result["stderr"][:400]
    assert len(result["stderr"]) < 300


def test_a_skeleton_at_the_ceiling_is_read(worker, tmp_path):
    (tmp_path / "ok.bvh").write_text(_bvh_chain(900))
    result = worker.run(["inspect", "ok.bvh", "--poses", "ok.npz"], str(tmp_path), timeout=120)
    assert outcome(result) == "ok", result["stderr"][:400]
    with np.load(tmp_path / "ok.npz") as z:
        assert z["world_positions"].shape == (2, 901, 3)  # 900 joints and the End Site
        assert np.allclose(z["world_positions"][0, -1], [0, 9.0, 0])
