"""Modeling from scratch: a stroke becomes a part — its mesh, skeleton and skin weights (RigMesh).

On the strokes of ``support.strokes`` (ellipse, banana, star, hand, notch, thin sliver, 5 000
points): the mesh is watertight, manifold and free of self-intersections, its silhouette from the
sketching view is the stroke within 2 % of the stroke's size, every joint is inside the mesh,
the bones follow the pruned chordal axis and the shape (a chain for a sausage, a tree for a star
or a hand), the weights are ≤ 4 per vertex, sum to 1 and change smoothly. Degenerate strokes
are refused with one line. The mesh checks (self-intersection, winding number, silhouette) are
computed from the output mesh alone."""
from __future__ import annotations

import numpy as np
import pytest
import shapely
import trimesh

from animesh.engine.errors import UserError
from animesh.systems.modeling.part import sketch_part, view_frame
from animesh.systems.modeling.rig import part_weights, vertex_bones
from animesh.systems.modeling.stroke import StrokeError
from support import strokes
from support.meshcheck import self_intersections, winding_numbers

NAMES = list(strokes.GOOD)


@pytest.fixture(scope="module")
def parts():
    return {k: sketch_part(p, name=k) for k, p in strokes.GOOD.items()}


def _size(p):
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def _dense(skin, joint_count):
    w = np.zeros((skin.vertex_count, joint_count))
    rows = np.repeat(np.arange(skin.vertex_count), 4)
    np.add.at(w, (rows, skin.joints.ravel().astype(np.int64)), skin.weights.ravel())
    return w


def _edges(t):
    return np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])


def _joints(part):
    pos, _ = part.character.skeleton.rest_world()
    return pos


def _leaves(sk):
    kids = np.bincount(sk.parent[sk.parent >= 0], minlength=sk.joint_count)
    return np.nonzero((kids == 0) & (sk.parent >= 0))[0]


@pytest.mark.parametrize("name", NAMES)
def test_the_mesh_is_a_closed_manifold_without_self_intersections(parts, name):
    s = parts[name].character.skin
    m = trimesh.Trimesh(s.rest_vertices, s.triangles, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.is_volume
    assert m.euler_number == 2 and m.body_count == 1          # one sphere-like closed surface
    assert m.volume > 0                                        # facing outward
    assert self_intersections(s.rest_vertices, s.triangles) == 0
    n = s.rest_normals.astype(np.float64)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-4)


@pytest.mark.parametrize("name", NAMES)
def test_the_silhouette_from_the_sketching_view_is_the_stroke(parts, name):
    stroke = strokes.GOOD[name]
    s = parts[name].character.skin
    # the front view: screen x, y are world X, Y; the union of the projected triangles
    tri = s.rest_vertices.astype(np.float64)[s.triangles][:, :, :2]
    silhouette = shapely.union_all(shapely.polygons(tri))
    drawn = shapely.Polygon(stroke)
    assert silhouette.geom_type == "Polygon" and len(silhouette.interiors) == 0
    assert shapely.hausdorff_distance(silhouette.boundary, drawn.boundary) <= 0.02 * _size(stroke)
    assert abs(silhouette.area - drawn.area) <= 0.02 * drawn.area


@pytest.mark.parametrize("name", NAMES)
def test_every_joint_is_inside_the_mesh(parts, name):
    s = parts[name].character.skin
    w = winding_numbers(_joints(parts[name]), s.rest_vertices, s.triangles)
    assert np.all(w > 0.99), w


@pytest.mark.parametrize("name", NAMES)
def test_the_weights_are_four_at_most_sum_to_one_and_name_real_joints(parts, name):
    ch = parts[name].character
    s = ch.skin
    assert s.joints.shape == (s.vertex_count, 4) and s.weights.shape == (s.vertex_count, 4)
    assert int(s.joints.max()) < ch.skeleton.joint_count
    assert np.all(s.weights >= 0)
    np.testing.assert_allclose(s.weights.sum(axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("name", ["ellipse", "banana", "star", "sliver", "notch", "ellipse5000"])
def test_the_weights_change_smoothly_across_joints(parts, name):
    ch = parts[name].character
    w = _dense(ch.skin, ch.skeleton.joint_count)
    e = _edges(ch.skin.triangles)
    jump = np.abs(w[e[:, 0]] - w[e[:, 1]]).sum(axis=1)
    assert jump.max() < 0.35, jump.max()          # no step between neighbouring vertices
    if ch.skeleton.joint_count > 2:
        # and every joint really shares the skin with another: blends, not hard partitions
        assert np.mean((w > 0.05).sum(axis=1) >= 2) > 0.3


def test_a_fingers_skin_follows_that_finger_only(parts):
    part = parts["hand"]
    ch = part.character
    sk = ch.skeleton
    w = _dense(ch.skin, sk.joint_count)
    v = ch.skin.rest_vertices.astype(np.float64)
    pos = _joints(part)
    for tip in strokes.finger_tips():
        leaf = _leaves(sk)[np.argmin(np.linalg.norm(pos[_leaves(sk)][:, :2] - tip, axis=1))]
        chain = []
        j = int(leaf)
        while sk.parent[j] >= 0 and len(sk.children(int(sk.parent[j]))) == 1:
            chain.append(j)
            j = int(sk.parent[j])
        chain.append(j)                                       # the finger's first joint
        # the end of the finger (0.15 wide; the next fingertip is 0.3 away or more)
        near_tip = np.linalg.norm(v[:, :2] - tip, axis=1) < 0.14
        assert near_tip.sum() > 20
        assert np.all(w[near_tip][:, chain].sum(axis=1) > 0.99)


def test_a_sausage_is_a_chain_along_its_long_axis(parts):
    for name in ("ellipse", "ellipse5000", "sliver"):
        sk = parts[name].character.skeleton
        assert sk.joint_count >= 2
        assert np.bincount(sk.parent[sk.parent >= 0]).max() <= 2     # a chain (rooted anywhere along it)
        assert len(_leaves(sk)) <= 2
        pos = _joints(parts[name])
        stroke = strokes.GOOD[name]
        assert np.abs(pos[:, 1]).max() < 0.02 * _size(stroke)        # on the long axis
        assert np.ptp(pos[:, 0]) > 0.4 * np.ptp(stroke[:, 0])         # and along most of it
    # 5 000 points or 200: the same part
    np.testing.assert_allclose(np.sort(_joints(parts["ellipse5000"])[:, 0]), np.sort(_joints(parts["ellipse"])[:, 0]),
                               atol=0.01 * _size(strokes.GOOD["ellipse"]))


def test_the_banana_bends_along_its_arc(parts):
    sk = parts["banana"].character.skeleton
    pos = _joints(parts["banana"])
    assert np.bincount(sk.parent[sk.parent >= 0]).max() <= 2 and len(_leaves(sk)) <= 2
    assert sk.joint_count >= 5                                     # joints where it bends
    # on the centre line (the circle of radius 1), well inside the 0.13 half-width
    assert np.abs(np.linalg.norm(pos[:, :2], axis=1) - 1.0).max() < 0.04
    ang = np.degrees(np.arctan2(pos[:, 1], pos[:, 0]))
    assert ang.min() < 45 and ang.max() > 135                      # from one end of the arc to the other
    # the bones follow the arc: the middle of every bone is on it too
    mid = 0.5 * (pos[sk.parent[1:]] + pos[1:])
    assert np.abs(np.linalg.norm(mid[:, :2], axis=1) - 1.0).max() < 0.05


def test_the_star_is_a_tree_with_one_branch_per_arm(parts):
    sk = parts["star"].character.skeleton
    pos = _joints(parts["star"])
    leaves = _leaves(sk)
    assert len(leaves) == 5
    hub = np.argmax([len(sk.children(j)) + (sk.parent[j] >= 0) for j in range(sk.joint_count)])
    assert np.linalg.norm(pos[hub, :2]) < 0.1                     # the branches meet in the middle
    arms = np.degrees(np.arctan2(pos[leaves, 1], pos[leaves, 0])) % 360
    expected = np.arange(5) * 72.0
    err = np.abs((arms[:, None] - expected[None] + 180) % 360 - 180).min(axis=1)
    assert err.max() < 8.0                                         # each leaf out along an arm
    assert np.linalg.norm(pos[leaves, :2], axis=1).min() > 0.6


def test_the_hand_has_a_branch_per_finger_ending_in_the_fingertip(parts):
    sk = parts["hand"].character.skeleton
    pos = _joints(parts["hand"])
    leaves = _leaves(sk)
    assert len(leaves) == 5
    d = np.linalg.norm(pos[leaves][:, None, :2] - strokes.finger_tips()[None], axis=2)
    assert sorted(np.argmin(d, axis=1).tolist()) == [0, 1, 2, 3, 4]    # one leaf per finger
    assert d.min(axis=0).max() < 0.2                                     # near its tip (width 0.15)


def test_the_notch_does_not_sprout_a_branch(parts):
    sk = parts["notch"].character.skeleton
    assert len(_leaves(sk)) <= 2 and np.bincount(sk.parent[sk.parent >= 0]).max() <= 2


@pytest.mark.parametrize("name", ["banana", "star", "hand", "notch"])
def test_bones_follow_the_pruned_chordal_axis(parts, name):
    part = parts[name]
    ax = part.axis
    pos = _joints(part)[:, :2]
    sk = part.character.skeleton
    # points along every bone are near the axis, within the local radius of the part
    a, b = ax.nodes[ax.edges[:, 0]], ax.nodes[ax.edges[:, 1]]

    def to_axis(p):
        """Distance of each point to the axis and the axis' radius there."""
        ab = b - a
        t = np.clip(((p[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0, 1)
        d = np.linalg.norm(p[:, None] - (a + t[..., None] * ab), axis=-1)
        k = np.argmin(d, axis=1)
        r = np.minimum(ax.radius[ax.edges[k, 0]], ax.radius[ax.edges[k, 1]])
        return d[np.arange(len(p)), k], r

    s = np.linspace(0, 1, 9)[:, None, None]
    along = (pos[sk.parent[1:]][None] * (1 - s) + pos[1:][None] * s).reshape(-1, 2)
    d, r = to_axis(along)
    assert np.all(d < 0.6 * r)
    # and the skeleton covers the axis: every axis node near a bone
    p0, p1 = pos[sk.parent[1:]], pos[1:]
    ab = p1 - p0
    t = np.clip(((ax.nodes[:, None] - p0) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0, 1)
    d = np.linalg.norm(ax.nodes[:, None] - (p0 + t[..., None] * ab), axis=-1).min(axis=1)
    assert np.mean(d < 0.6 * ax.radius + 1e-9) > 0.9


def test_drawing_direction_does_not_matter(parts):
    for name in ("banana", "star"):
        cw = sketch_part(strokes.GOOD[name][::-1], name=name)
        assert cw.stroke.reversed and not parts[name].stroke.reversed
        a, b = _joints(cw), _joints(parts[name])
        assert len(a) == len(b)
        d = np.linalg.norm(a[:, None] - b[None], axis=2)
        assert d.min(axis=1).max() < 0.02 * _size(strokes.GOOD[name])


def test_an_open_stroke_is_closed_and_an_overshoot_trimmed():
    e = strokes.ellipse(200)
    open_part = sketch_part(e[:170])                           # the last 15 % never drawn
    assert open_part.stroke.gap > 0.1
    s = open_part.character.skin
    tri = s.rest_vertices.astype(np.float64)[s.triangles][:, :, :2]
    silhouette = shapely.union_all(shapely.polygons(tri))
    closed = shapely.Polygon(e[:170])                          # closed by the straight line back
    assert shapely.hausdorff_distance(silhouette.boundary, closed.boundary) < 0.02 * _size(e)
    t = np.linspace(0, 2.2 * np.pi, 220)                       # 10 % past the start
    over = sketch_part(np.c_[0.4 * np.cos(t), 0.2 * np.sin(t)])
    assert over.stroke.trimmed
    assert abs(over.stroke.area - shapely.Polygon(e).area) < 0.01 * shapely.Polygon(e).area


@pytest.mark.parametrize("points, words", [
    (strokes.ellipse(3), "at least 8 points"),
    (strokes.sliver(300, width=0.0004), "too thin"),
    (strokes.figure_eight(), "crosses itself near (0, 0)"),
    (strokes.touching(), "touches or crosses itself"),
    (np.c_[np.linspace(0, 1, 20), np.linspace(0, 1, 20)], "almost no area"),
    (np.zeros((20, 2)), "all in one place"),
    (np.where(np.arange(40)[:, None] == 7, np.nan, strokes.ellipse(40)), "not a finite number"),
    ([[0, 1, 2]] * 10, "[x, y] points"),
])
def test_degenerate_strokes_are_refused_with_one_line(points, words):
    with pytest.raises(StrokeError) as e:
        sketch_part(points)
    msg = str(e.value)
    assert words in msg and "\n" not in msg and len(msg) < 240


def test_the_views_put_the_drawing_plane_where_they_say():
    p = strokes.ellipse()
    side = sketch_part(p, view="side", depth=0.25).character
    v = side.skin.rest_vertices.astype(np.float64)
    # side: looking along -X, screen right is -Z; depth along the view direction (-X)
    assert np.isclose(v[:, 0].mean(), -0.25, atol=1e-3)
    np.testing.assert_allclose([v[:, 2].min(), v[:, 2].max()], [-0.4, 0.4], atol=0.005)
    top = view_frame("top")
    np.testing.assert_allclose(top[:3, 1], [0, 0, -1], atol=1e-12)      # screen up is -Z from above
    with pytest.raises(UserError):
        view_frame("sideways")


def test_round_cross_sections_whose_radius_is_the_distance_to_the_outline():
    # a long capsule of half-width 0.1: in its middle every cross-section is a circle of radius 0.1
    t = np.linspace(-np.pi / 2, np.pi / 2, 40)
    cap = np.c_[0.1 * np.cos(t), 0.1 * np.sin(t)]
    outline = np.concatenate([cap + [0.6, 0], (-cap) + [-0.6, 0]])
    v = sketch_part(outline).character.skin.rest_vertices.astype(np.float64)
    mid = np.abs(v[:, 0]) < 0.3
    r = np.hypot(v[mid, 1], v[mid, 2])
    np.testing.assert_allclose(r, 0.1, atol=0.004)
    # a disc becomes a sphere of its radius
    v = sketch_part(strokes.ellipse(200, 0.5, 0.5)).character.skin.rest_vertices.astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 0.5, atol=0.006)


@pytest.mark.parametrize("view", ["front", "side", {"direction": [1.0, 2.0, -3.0]}])
def test_a_parts_weights_worked_out_on_its_front_half_are_those_of_the_whole_mesh(view):
    p = sketch_part(strokes.star(), view=view)
    mesh, sk = p.mesh, p.character.skeleton
    mirror = mesh.mirror()
    back = mirror != np.arange(len(mirror))
    assert 0.4 < back.mean() < 0.5                          # the back, less the shared rim
    np.testing.assert_array_equal(mesh.vertices[back, :2], mesh.vertices[mirror[back], :2])
    np.testing.assert_array_equal(mesh.vertices[back, 2], -mesh.vertices[mirror[back], 2])
    plane = mesh.plane
    bone_of = vertex_bones(plane.points, plane.triangles, plane.axis_vertex, p.rig.node_bone)[mesh.planar]
    verts = mesh.vertices @ p.frame[:3, :3].T + p.frame[:3, 3]
    whole = part_weights(verts, mesh.triangles, sk, bone_of)              # every vertex on its own
    assert np.array_equal(_dense_of(*whole, sk.joint_count), _dense(p.character.skin, sk.joint_count))
    jb, wb = whole
    assert np.array_equal(jb[back], jb[mirror[back]]) and np.array_equal(wb[back], wb[mirror[back]])


def _dense_of(joints, weights, joint_count):
    out = np.zeros((len(joints), joint_count))
    np.add.at(out, (np.arange(len(joints))[:, None], joints.astype(np.int64)), weights)
    return out
