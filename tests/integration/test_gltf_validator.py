"""Every GLB we export passes the Khronos glTF validator (npm ``gltf-validator``) with 0 errors.

Needs ``node`` and the validator in ``tools/node_modules`` (``cd tools && npm install
gltf-validator``) or on NODE_PATH; skipped with that reason otherwise.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest

from animesh.benchmarks.bench_io import synthetic_character, synthetic_poses
from animesh.scenes.gltf_export import export_glb
from animesh.scenes.gltf_import import load_gltf
from animesh.scenes.static_mesh import load_static_mesh
from support.gltf_validator import errors, require_validator, validate

DATA = Path(__file__).resolve().parents[2] / "tests" / "data" / "gltf"

pytestmark = require_validator()


def test_the_validator_accepts_the_original_fox_and_rejects_a_broken_file(tmp_path):
    assert validate(DATA / "Fox.glb")["issues"]["numErrors"] == 0
    out = tmp_path / "broken.glb"
    fox = load_gltf(DATA / "Fox.glb")
    export_glb(out, fox.character, fox.clips["Walk"])
    data = bytearray(out.read_bytes())
    n_json = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + n_json])
    doc["accessors"][0]["count"] += 1000  # POSITION now reads past its view
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    rest = data[20 + n_json:]
    fixed = struct.pack("<4sII", b"glTF", 2, 20 + len(js) + len(rest)) + struct.pack("<II", len(js), 0x4E4F534A) + js + rest
    out.write_bytes(fixed)
    assert validate(out)["issues"]["numErrors"] > 0


@pytest.mark.parametrize("source, anim", [("Fox.glb", "Walk"), ("Fox.glb", "Run"), ("SimpleSkin.gltf", None),
                                          ("assimp_quad_skin.glb", None),
                                          ("blender_io_03_skinned_cylinder/03_skinned_cylinder.gltf", None),
                                          ("asset_generator_skin/Animation_Skin/Animation_Skin_08.gltf", None)])
def test_reexported_sample_files_have_no_errors(tmp_path, source, anim):
    a = load_gltf(DATA / source)
    clip = a.clips[anim] if anim else next(iter(a.clips.values()), None)
    out = tmp_path / "out.glb"
    export_glb(out, a.character, clip, fps=30)
    report = validate(out)
    assert errors(report) == []
    assert report["info"]["animationCount"] == (1 if clip is not None else 0)


def test_synthetic_60_joint_character_and_static_mesh_have_no_errors(tmp_path):
    ch = synthetic_character(joints=60, vertices=2000)
    out = tmp_path / "synthetic.glb"
    export_glb(out, ch, synthetic_poses(ch, seconds=3.0), fps=30)
    assert errors(validate(out)) == []
    import trimesh
    obj = tmp_path / "ball.obj"
    trimesh.creation.icosphere(subdivisions=2).export(obj)
    out2 = tmp_path / "ball.glb"
    export_glb(out2, load_static_mesh(obj), None)
    assert errors(validate(out2)) == []


@pytest.mark.slow
def test_demo_animation_exports_validates_and_reimports_with_the_same_poses(tmp_path):
    import argparse

    import numpy as np

    from animesh.app import cmd_export
    from animesh.app.replay import resolve_pairs
    from animesh.components import quat
    from animesh.scenes.loaders import load_stream, load_target
    from animesh.systems.retarget.chains import bind_clip_chains, pose_at
    parser = argparse.ArgumentParser()
    cmd_export.add_arguments(parser)
    out = tmp_path / "squid.glb"
    # The poses compared below are the chains' own: the root's travel is another test's.
    args = ["squid", "--stream", "walk", "--out", str(out), "--fps", "30", "--root-motion", "off"]
    assert cmd_export.run(parser.parse_args(args)) == 0
    assert errors(validate(out)) == []
    squid = load_target("squid")
    bind_clip_chains(squid, load_stream("walk"), resolve_pairs(squid, load_stream("walk"), []))
    a = load_gltf(out)
    clip = next(iter(a.clips.values()))
    sk = a.character.skeleton
    # The importer orders joints depth-first, which need not be the squid's order: match by name.
    assert sorted(sk.names) == sorted(squid.skeleton.names)
    perm = [sk.names.index(n) for n in squid.skeleton.names]
    want_p, want_r = pose_at(squid, clip.times)
    for f in range(0, len(clip.times), 7):
        pos, rot = np.zeros((sk.joint_count, 3)), np.zeros((sk.joint_count, 4))
        for i in range(sk.joint_count):
            loc = quat.multiply(sk.rest_rotation[i], clip.local_rotations[f, i])
            p = sk.parent[i]
            pos[i], rot[i] = ((clip.local_translations[f, i], loc) if p < 0 else
                              (pos[p] + quat.rotate(rot[p], clip.local_translations[f, i]), quat.multiply(rot[p], loc)))
        np.testing.assert_allclose(pos[perm], want_p[f], atol=1e-5 * max(sk.size(), 1.0))
        assert np.max(quat.angle_between(rot[perm], want_r[f])) < 1e-5
