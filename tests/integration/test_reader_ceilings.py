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
from support.strokes import ellipse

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
    save_project(d / "small.animesh", character())
    # Sizes of scripts and edit runs.
    copies = [{"op": "copy", "part": "tentacle0_0", "as": f"c{k}_"} for k in range(2000)]
    (d / "copies.json").write_text(json.dumps(copies))
    (d / "copies_session.json").write_text(json.dumps([{"t": 0, "do": "load", "target": "squid"}]
                                                      + [{"t": 0, "do": "edit", **c} for c in copies]))
    (d / "long_script.json").write_text(json.dumps([{"t": 0, "do": "pause"}] * 100_001))
    # Values that reach geometry, checked where they enter.
    pts = ellipse().tolist()
    for name, fields in {"view0": {"view": [0, 0, 0]}, "viewnan": {"view": [float("nan"), 0, 1]},
                         "viewbig": {"view": [1e308, 1e308, 0]}, "colour": {"color": "#zzzzzz"},
                         "digits": {"depth": 10 ** 400}, "depth": {"depth": 1e308}}.items():
        (d / f"stroke_{name}.json").write_text(json.dumps({"points": pts, **fields}))
    (d / "stroke_point.json").write_text(json.dumps({"points": [[10 ** 400, 0]] + pts[1:]}))
    for name, entry in {"view": {"do": "match", "view": float("-inf")}, "fps": {"do": "export", "path": "x.glb",
                        "fps": 1e9}, "keys": {"do": "export", "path": "x.glb", "fps": 1000, "duration": 1e5}}.items():
        (d / f"session_{name}.json").write_text(json.dumps([{"t": 0, "do": "load", "target": "squid"},
                                                            {"t": 0, "do": "source", "stream": "walk"},
                                                            {"t": 0.1, **entry}]).replace("-Infinity", "-1e999"))
    (d / "deep.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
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
    (["edit", "small.animesh", "--ops", "copies.json", "--out", "small2.animesh"], "over the limit of 1000"),
    (["session", "--script", "copies_session.json", "--out", "s"], "over the limit of 1000"),
    (["session", "--script", "long_script.json", "--out", "s"], "over the limit of 100000"),
    (["model", "--stroke", "stroke_view0.json", "--out", "p.glb"], "view"),
    (["model", "--stroke", "stroke_viewnan.json", "--out", "p.glb"], "view"),
    (["model", "--stroke", "stroke_viewbig.json", "--out", "p.glb"], "view"),
    (["model", "--stroke", "stroke_colour.json", "--out", "p.glb"], "color"),
    (["model", "--stroke", "stroke_digits.json", "--out", "p.glb"], "depth"),
    (["model", "--stroke", "stroke_depth.json", "--out", "p.glb"], "depth"),
    (["model", "--stroke", "stroke_point.json", "--out", "p.glb"], "stroke"),
    (["session", "--script", "session_view.json", "--out", "s"], "view"),
    (["session", "--script", "session_fps.json", "--out", "s"], "fps"),
    (["session", "--script", "session_keys.json", "--out", "s"], "keys"),
    (["kiosk", "--config", "deep.toml", "--check"], "nested too deeply"),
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
