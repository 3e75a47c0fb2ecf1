"""Cut with a stroke: a stroke drawn across a bone cuts it there by the paper's motion-preserving
cut — as hypothesis properties over random skeletons, motions and times (every joint keeps its
world pose at the cut's time, the cut-off root lies where the stroke crossed the bone), and on a
sketched part with a skin (mesh split in two closed pieces, undo restores)."""
import numpy as np
import pytest
import trimesh
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from animesh.systems.editing.base import EditError
from animesh.systems.editing.log import EditLog
from animesh.systems.retarget.chains import pose_at
from animesh.systems.modeling.part import sketch_part
from support import strokes
from support.characters import make_character


def _world(ch, t):
    p, r = pose_at(ch, t)
    return {n: (p[i], r[i]) for i, n in enumerate(ch.skeleton.names)}


def _across(a, b, at, half):
    """A 3-point stroke crossing the 2D segment a→b at fraction ``at``, ``half`` long each side."""
    d = (b - a) / np.linalg.norm(b - a)
    n = np.array([-d[1], d[0]])
    c = a + at * (b - a)
    return np.array([c - half * n, c - 0.3 * half * n, c + half * n])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 100), st.floats(0.1, 0.9), st.floats(0.0, 2.0))
def test_a_stroke_across_a_bone_cuts_it_there_keeping_every_world_pose(seed, pick, at, t):
    ch = make_character(np.random.default_rng(seed))
    names, parent = ch.skeleton.names, ch.skeleton.parent
    b = 1 + pick % (len(names) - 1)
    assume(parent[b] >= 0)
    w0 = _world(ch, t)
    a2, b2 = w0[names[parent[b]]][0][:2], w0[names[b]][0][:2]     # the front view: screen x, y = world x, y
    length = float(np.linalg.norm(b2 - a2))
    assume(length > 1e-3)
    stroke = _across(a2, b2, at, 0.05 * length)
    cut = EditLog(ch).run([{"op": "cut_stroke", "points": stroke.tolist(), "view": "front", "time": t}])
    w1 = _world(cut, t)
    for n in names:
        assert abs(abs(float(np.dot(w0[n][1], w1[n][1]))) - 1.0) < 1e-9
        np.testing.assert_allclose(w0[n][0], w1[n][0], atol=1e-9)
    root = w1[f"{names[b]}_root"][0]
    np.testing.assert_allclose(root[:2], a2 + at * (b2 - a2), atol=1e-6 * max(1.0, length))


def test_a_stroke_cuts_a_sketched_stick_mesh_and_all_and_undo_restores():
    part = sketch_part(strokes.stick(0.05), name="stick").character
    log = EditLog(part)
    before = len(part.shapes())
    pos, _ = part.skeleton.rest_world()
    x = 0.5 * (pos[:, 0].min() + pos[:, 0].max()) + 0.013
    cut = log.apply({"op": "cut_stroke", "points": [[x, -0.2], [x + 0.01, 0.2]], "view": "front"})
    assert len(cut.shapes()) == before + 1
    m = trimesh.Trimesh(cut.skin.rest_vertices.astype(np.float64), cut.skin.triangles, process=False)
    pieces = m.split(only_watertight=False)
    assert len(pieces) == 2 and all(p.is_watertight for p in pieces)
    assert all(abs(p.vertices[:, 0].mean() - x) > 0.02 for p in pieces)     # one piece each side
    back = log.undo()
    assert back.skeleton.names == part.skeleton.names
    np.testing.assert_array_equal(back.skin.rest_vertices, part.skin.rest_vertices)


def test_a_stroke_that_crosses_no_bone_is_refused_in_one_line():
    part = sketch_part(strokes.stick(0.05), name="stick").character
    with pytest.raises(EditError) as e:
        EditLog(part).run([{"op": "cut_stroke", "points": [[5.0, 5.0], [5.1, 5.2]], "view": "front"}])
    assert "crosses no bone" in str(e.value) and "\n" not in str(e.value)
