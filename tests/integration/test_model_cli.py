"""Modeling from the command line: ``animesh model`` writes a part other tools read (a GLB the
Khronos validator accepts, a project ``animesh edit`` grows with ``sketch`` ops and ``animesh
replay --match`` animates); bad strokes end with one line and exit status 2."""
from __future__ import annotations

import json

import numpy as np
import pytest

from animesh.scenes.gltf_import import load_gltf
from animesh.scenes.project import open_project
from support import strokes
from support.gltf_validator import errors, require_validator, validate


def _write(path, obj):
    path.write_text(json.dumps(obj))
    return path


@pytest.fixture(scope="module")
def body(tmp_path_factory):
    d = tmp_path_factory.mktemp("model")
    t = np.linspace(0, 2 * np.pi, 150, endpoint=False)
    stroke = _write(d / "body.json", {"points": np.c_[0.45 * np.cos(t), 0.16 * np.sin(t) + 0.6].tolist(),
                                      "view": "side", "name": "body"})
    return d, stroke


def test_model_writes_a_project_that_edit_grows_and_replay_animates(body, run_cli):
    d, stroke = body
    rc, out, err = run_cli("model", "--stroke", stroke, "--out", d / "body.animesh", "--json")
    assert rc == 0, err
    info = json.loads(out)
    assert info["joints"][0] == "body_0" and info["vertices"] > 500 and info["outline_points"] >= 120
    ch, log = open_project(d / "body.animesh")
    assert ch.skeleton.names == info["joints"] and ch.skin.vertex_count == info["vertices"]
    s = np.linspace(0, np.pi, 20)                 # a leg: the top's half circle, then the foot's
    leg = np.concatenate([[0.25, 0.6] + 0.05 * np.c_[np.cos(s), np.sin(s)],
                          [0.3, 0.1] - 0.05 * np.c_[np.cos(s), np.sin(s)]])
    ops = _write(d / "ops.json", [{"op": "sketch", "points": leg.tolist(), "view": "side", "depth": -0.08,
                                   "onto": "nearest", "name": "leg", "mirror": True}])
    rc, out, err = run_cli("edit", d / "body.animesh", "--ops", ops, "--out", d / "creature.animesh")
    assert rc == 0, err
    grown, log = open_project(d / "creature.animesh")
    assert {"leg_root", "leg_mirror_root"} <= set(grown.skeleton.names)
    assert len(grown.shapes()) == 1 and len(log.ops) == 1 and log.ops[0].name == "sketch"
    rc, out, err = run_cli("replay", "--stream", "walk", "--target", d / "creature.animesh", "--match", "0", "--json")
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["bindings"] and all(b["target"][0] in grown.skeleton.names for b in rep["bindings"])


@require_validator()
def test_model_writes_a_glb_the_khronos_validator_accepts(body, run_cli):
    d, _ = body
    stroke = _write(d / "star.json", np.round(strokes.star(), 6).tolist())
    out = d / "star.glb"
    rc, stdout, err = run_cli("model", "--stroke", stroke, "--out", out, "--name", "star")
    assert rc == 0, err
    assert "wrote" in stdout and "star_0" in stdout
    assert errors(validate(out)) == []
    g = load_gltf(str(out)).character
    assert g.skeleton.joint_count >= 6 and g.skin.vertex_count > 500


@pytest.mark.parametrize("content, words", [
    ([[0, 0], [1, 0], [0, 1]], "at least 8 points"),
    (strokes.figure_eight().tolist(), "crosses itself"),
    ({"points": strokes.ellipse().tolist(), "colour": [1, 0, 0]}, "unknown field 'colour'"),
    ({"points": strokes.ellipse().tolist(), "view": "sideways"}, "view"),
    ("not json", "not JSON"),
])
def test_a_bad_stroke_file_ends_with_one_line_and_status_2(body, run_cli, content, words):
    d, _ = body
    path = d / "bad.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    rc, out, err = run_cli("model", "--stroke", path, "--out", d / "bad.glb")
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert not (d / "bad.glb").exists()
