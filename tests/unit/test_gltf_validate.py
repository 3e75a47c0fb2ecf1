"""The glTF validation layer (scenes/gltf_validate.py): every malformed document that once gave
"internal error" is one FormatError line naming the file and the place, and a valid
file still loads."""
import base64
import json

import numpy as np
import pytest

from animesh.app import cli
from animesh.engine.errors import FormatError
from animesh.scenes.gltf_import import load_gltf
from animesh.scenes.gltf_validate import MAX_ZERO_ACCESSOR_BYTES
from support.paths import DATA

SIMPLE = DATA / "gltf" / "SimpleSkin.gltf"


def _doc():
    return json.loads(SIMPLE.read_text())


def _set(path, value):
    """A change that sets ``doc[path...] = value``."""
    def change(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return change


# (change to SimpleSkin.gltf, the place and problem the message must name)
CASES = [
    (_set(["nodes", 1, "scale"], [0, 0, 0]), "nodes[1].scale: zero scale"),
    (_set(["nodes", 2, "scale"], [1, 0, 1]), "nodes[2].scale: zero scale"),
    (_set(["nodes", 0, "matrix"], [0.0] * 15 + [1.0]), "nodes[0].matrix: zero scale"),
    (_set(["accessors", 0, "count"], -5), "accessors[0].count: -5 (expected a whole number from 1)"),
    (_set(["accessors", 1, "count"], 0), "accessors[1].count: 0"),
    (_set(["bufferViews", 1, "byteOffset"], [48]), "bufferViews[1].byteOffset: a list"),
    (_set(["accessors", 2, "byteOffset"], "0"), "accessors[2].byteOffset: '0'"),
    (_set(["accessors", 1, "componentType"], [5126]), "accessors[1].componentType: a list"),
    (_set(["accessors", 1, "componentType"], 5124), "accessors[1].componentType: 5124 (expected one of"),
    (_set(["accessors", 1, "type"], "VEC7"), "accessors[1].type: 'VEC7'"),
    (_set(["nodes", 0, "children"], 1), "nodes[0].children: expected a list, got 1"),
    (_set(["nodes", 0, "children"], [1, "2"]), "nodes[0].children[1]: expected an index into nodes, got '2'"),
    (_set(["nodes", 2, "rotation"], [0, 0, {"x": 1}, 1]), "nodes[2].rotation: expected 4 finite numbers"),
    (_set(["nodes", 2, "rotation"], [0, 0, 0, 0]), "nodes[2].rotation: zero quaternion"),
    (_set(["nodes", 1, "translation"], [0, 1]), "nodes[1].translation: expected 3 finite numbers"),
    (_set(["animations", 0, "channels", 0, "target", "path"], "position"),
     "animations[0].channels[0].target.path: 'position' (expected one of translation, rotation, scale, weights)"),
    (_set(["animations", 0, "channels", 0, "target", "path"], "translation"),
     "animations[0].samplers[0].output: accessors[6] is VEC4; translation needs VEC3"),
    (_set(["animations", 0, "channels", 0, "sampler"], 3), "animations[0].channels[0].sampler: 3"),
    (_set(["animations", 0, "samplers", 0, "interpolation"], "SMOOTH"), "animations[0].samplers[0].interpolation"),
    (_set(["animations", 0, "channels"], []), "animations[0].channels: expected a list of at least 1"),
    (_set(["meshes", 0, "primitives", 0, "attributes", "POSITION"], 0),
     "meshes[0].primitives[0].attributes.POSITION: accessors[0] is SCALAR; POSITION needs VEC3"),
    (_set(["meshes", 0, "primitives", 0, "indices"], 1),
     "meshes[0].primitives[0].indices: accessors[1] is VEC3; indices needs SCALAR"),
    (_set(["meshes", 0, "primitives", 0, "mode"], 9), "meshes[0].primitives[0].mode: 9"),
    (_set(["skins", 0, "joints"], [1, 1]), "skins[0].joints: a node is listed twice"),
    (_set(["skins", 0, "inverseBindMatrices"], 1), "skins[0].inverseBindMatrices: accessors[1] is VEC3"),
    (_set(["bufferViews", 1, "byteLength"], 10 ** 9), "bufferViews[1]: ends at byte 1000000048, past buffers[0]"),
    (_set(["bufferViews", 2, "byteStride"], 6), "bufferViews[2].byteStride: 6 (expected a multiple of 4)"),
    (_set(["accessors", 3, "byteOffset"], 10 ** 6), "accessors[3]: reads"),
    (_set(["buffers", 0, "byteLength"], -1), "buffers[0].byteLength: -1"),
    (_set(["buffers", 0, "uri"], "/etc/passwd"), "buffers[0].uri: '/etc/passwd': only relative file names"),
    (_set(["buffers", 0, "uri"], "http://example.invalid/x.bin"), "only relative file names and data: URIs"),
    (_set(["nodes"], {"0": {}}), "nodes: expected a list, got an object"),
    (_set(["extensionsRequired"], ["KHR_draco_mesh_compression"]), "KHR_draco_mesh_compression is needed"),
    (_set(["scene"], 4), "scene: refers to scenes[4]"),
    (lambda d: d["accessors"][1].update(count=10 ** 9, bufferView=None) or d["accessors"][1].pop("bufferView"),
     f"over the {MAX_ZERO_ACCESSOR_BYTES >> 20} MiB an all-zero accessor may take"),
    (_set(["buffers", 2, "uri"], "data:application/octet-stream;base64," + base64.b64encode(bytes(128)).decode()),
     "skins[0].inverseBindMatrices[0]: a singular matrix"),
    (lambda d: d["nodes"][2].update(children=[1]), "nodes[2].children[0]: node 1 has two parents (0 and 2)"),
    (lambda d: d["nodes"][2].update(children=[0]), "nodes[0]: cyclic node graph"),
]


@pytest.mark.parametrize("change,needle", CASES, ids=[c[1][:40] for c in CASES])
def test_malformed_documents_are_one_line_naming_the_place(tmp_path, change, needle):
    d = _doc()
    change(d)
    p = tmp_path / "bad.gltf"
    p.write_text(json.dumps(d))
    with pytest.raises(FormatError) as e:
        load_gltf(p)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("bad.gltf: "), msg
    assert needle in msg, msg


def test_the_cli_gives_status_2_and_one_line_for_each(tmp_path, capsys):
    for i, (change, needle) in enumerate(CASES):
        d = _doc()
        change(d)
        p = tmp_path / f"bad{i}.gltf"
        p.write_text(json.dumps(d))
        assert cli.main(["inspect", str(p)]) == 2, needle
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and needle in err and "internal error" not in err, err


def test_valid_files_still_load_and_an_external_buffer_is_read_only_as_far_as_declared(tmp_path):
    a = load_gltf(SIMPLE)
    assert a.counts["nodes"] == 2 and len(a.clips) == 1
    # A .bin longer than its byteLength: only the declared bytes are read (the rest is not data).
    src = DATA / "gltf" / "blender_io_03_skinned_cylinder"
    doc = json.loads((src / "03_skinned_cylinder.gltf").read_text())
    (tmp_path / "c.gltf").write_text(json.dumps(doc))
    uri = doc["buffers"][0]["uri"]
    (tmp_path / uri).write_bytes((src / uri).read_bytes() + b"\xff" * 4096)
    b = load_gltf(tmp_path / "c.gltf")
    ref = load_gltf(src / "03_skinned_cylinder.gltf")
    assert np.array_equal(b.character.skin.rest_vertices, ref.character.skin.rest_vertices)


def test_a_deeply_nested_document_is_refused_not_a_recursion_error(tmp_path):
    p = tmp_path / "deep.gltf"
    p.write_text('{"asset": {"version": "2.0"}, "nodes": ' + "[" * 100000 + "]" * 100000 + "}")
    with pytest.raises(FormatError, match="nested too deeply"):
        load_gltf(p)
