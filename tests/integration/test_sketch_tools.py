"""Sketching tools beyond one stroke per part: a part's thickness, turning a part with
``transform``, a session that starts with a sketch and nothing loaded, and a part drawn wholly
inside the body refused in one line."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from animesh.app.session.core import Session
from animesh.engine.errors import UserError
from animesh.systems.editing.base import EditError
from animesh.systems.editing.log import EditLog
from animesh.systems.modeling.part import sketch_part
from support import strokes

T = np.linspace(0, 2 * np.pi, 120, endpoint=False)
BODY = np.c_[0.45 * np.cos(T), 0.16 * np.sin(T) + 0.6]
_A = np.pi * np.linspace(0, 1, 60)
LEG = np.concatenate([np.c_[0.28 + 0.05 * np.cos(_A), 0.62 + 0.05 * np.sin(_A)],
                      np.c_[0.30 - 0.05 * np.cos(_A), 0.12 - 0.05 * np.sin(_A)]])


def _sketch(points, **kw):
    return {"op": "sketch", "points": np.asarray(points).tolist(), "view": "side", **kw}


@pytest.mark.parametrize("thickness", [0.3, 1.8])
def test_thickness_scales_a_part_front_to_back_only(thickness):
    round_ = sketch_part(strokes.ellipse()).character.skin.rest_vertices
    thin = sketch_part(strokes.ellipse(), thickness=thickness).character.skin.rest_vertices
    assert np.ptp(thin[:, 2]) == pytest.approx(thickness * np.ptp(round_[:, 2]), rel=1e-6)
    np.testing.assert_allclose(np.ptp(thin[:, :2], axis=0), np.ptp(round_[:, :2], axis=0), rtol=1e-9)


@pytest.mark.parametrize("bad", [0.1, 2.5, "thick"])
def test_a_thickness_out_of_range_is_refused_in_one_line(bad):
    with pytest.raises(UserError) as e:
        sketch_part(strokes.ellipse(), thickness=bad)
    assert "thickness" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(EditError):
        EditLog(sketch_part(strokes.ellipse(), name="body").character).run([_sketch(LEG, thickness=bad)])


def test_transform_turns_a_part_about_its_root_and_keeps_it_closed():
    ch = EditLog(sketch_part(BODY, view="side", name="body").character).run([])
    root = ch.skeleton.rest_world()[0][0]
    turned = EditLog(ch).run([{"op": "transform", "part": "body_0", "rotate": [0, 0, 90]}])
    v0, v1 = ch.skin.rest_vertices.astype(np.float64), turned.skin.rest_vertices.astype(np.float64)
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # 90° about z
    np.testing.assert_allclose(v1, root + (v0 - root) @ quarter.T, atol=1e-5)
    p0, p1 = ch.skeleton.rest_world()[0], turned.skeleton.rest_world()[0]
    np.testing.assert_allclose(p1, root + (p0 - root) @ quarter.T, atol=1e-5)
    m = trimesh.Trimesh(v1, turned.skin.triangles, process=False)
    assert m.is_watertight and m.volume > 0
    with pytest.raises(EditError):
        EditLog(ch).run([{"op": "transform", "part": "body_0", "rotate": [0, 90]}])


def test_a_session_can_start_with_a_sketch(tmp_path):
    s = Session()
    first = s.execute("edit", _sketch(BODY, name="body"))
    assert first["ok"], first
    assert first["result"]["shapes"] == ["body_0"]
    leg = s.execute("edit", _sketch(LEG, depth=-0.08, onto="nearest", name="leg", thickness=0.7))
    assert leg["ok"] and leg["result"]["joints"] > first["result"]["joints"]
    assert s.execute("undo")["ok"]
    assert not s.execute("undo")["ok"]            # the first part is what was loaded
    assert s.execute("save", {"path": str(tmp_path / "c.animesh")})["ok"]


def test_a_part_drawn_inside_the_body_is_refused_in_one_line():
    ch = sketch_part(BODY, view="side", name="body").character
    inside = np.c_[0.05 * np.cos(T), 0.03 * np.sin(T) + 0.6]
    with pytest.raises(EditError) as e:
        EditLog(ch).run([_sketch(inside, onto="nearest", name="bump")])
    assert "inside" in str(e.value) and "\n" not in str(e.value)
    out = EditLog(ch).run([_sketch(LEG, depth=-0.08, onto="nearest", name="leg")])  # reaching out: fine
    assert out.skeleton.joint_count > ch.skeleton.joint_count


def test_a_leg_sketched_onto_a_body_meets_it_in_a_blended_seam():
    from support.meshcheck import dihedral_angles, self_intersections
    from animesh.systems.editing import mesh as mesh_edit
    body = sketch_part(BODY, view="side", name="body").character
    op = _sketch(LEG, depth=-0.08, onto="nearest", name="leg")
    blended = EditLog(body).run([op]).skin
    old = mesh_edit.SEAM_BLEND_RINGS
    try:
        mesh_edit.SEAM_BLEND_RINGS = 0
        bare = EditLog(body).run([op]).skin
    finally:
        mesh_edit.SEAM_BLEND_RINGS = old
    p99 = {k: np.percentile(dihedral_angles(s.rest_vertices, s.triangles), 99) for k, s in
           (("blended", blended), ("bare", bare))}
    assert p99["blended"] < 25.0 and p99["blended"] < 0.75 * p99["bare"]
    m = trimesh.Trimesh(blended.rest_vertices.astype(np.float64), blended.triangles, process=False)
    assert m.is_watertight and m.is_volume and self_intersections(blended.rest_vertices, blended.triangles) == 0
    np.testing.assert_allclose(blended.weights.sum(axis=1), 1.0, atol=1e-5)


def test_a_part_sketched_onto_the_surface_has_its_root_on_it():
    from scipy.spatial import cKDTree
    body = sketch_part(BODY, view="side", name="body").character
    # a fin drawn over the body's flank, seen from the side; its depth is the body's surface there
    fin = np.c_[0.05 + 0.07 * np.cos(T), 0.66 + 0.04 * np.sin(T)]
    out = EditLog(body).run([_sketch(fin, depth="surface", name="fin")])
    sk = out.skeleton
    assert sk.names[sk.parent[sk.index("fin_root")]].startswith("body_")     # on the nearest joint
    root = out.skeleton.rest_world()[0][sk.index("fin_0")]
    v = body.skin.rest_vertices.astype(np.float64)
    e = body.skin.triangles
    spacing = float(np.median(np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)))
    gap, _ = cKDTree(v).query(root)
    assert gap <= spacing
    # the side view looks along −x: the body's near surface is at x > 0, the root there too
    assert root[0] > 0.5 * v[:, 0].max()
    off = np.c_[2.0 + 0.05 * np.cos(T), 0.05 * np.sin(T)]
    with pytest.raises(EditError) as err:
        EditLog(body).run([_sketch(off, depth="surface", name="fin")])
    assert "surface" in str(err.value) and "\n" not in str(err.value)


def test_a_session_cuts_with_a_stroke_and_undoes_it():
    s = Session()
    assert s.execute("edit", _sketch(BODY, name="body"))["ok"]
    # the side view's screen x is world −z: the body runs along z; a stroke across its middle
    cut = s.execute("edit", {"op": "cut_stroke", "points": [[0.013, 0.3], [0.02, 0.9]], "view": "side"})
    assert cut["ok"], cut
    assert len(cut["result"]["shapes"]) == 2
    undo = s.execute("undo")
    assert undo["ok"] and undo["result"]["undid"] == "cut_stroke"
