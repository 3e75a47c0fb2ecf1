"""Mesh side of cut and merge: watertight pieces, local re-skinning."""
import numpy as np
import pytest
import trimesh

from animesh.components.skin import Skin
from animesh.systems.editing import mesh as mesh_edit


def _skin(mesh, joint_of_vertex, joints=3, second=None):
    """A skin on ``joint_of_vertex``; ``second=(joint, w0)`` adds a second influence with the
    first weighted w0 (a Skin's joint indices are read-only once made)."""
    v = np.asarray(mesh.vertices, np.float32)
    j = np.zeros((len(v), 4), np.uint16)
    w = np.zeros((len(v), 4), np.float32)
    j[:, 0] = joint_of_vertex
    w[:, 0] = 1.0
    if second is not None:
        j[:, 1], w[:, 0], w[:, 1] = second[0], second[1], 1.0 - second[1]
    return Skin(v, np.asarray(mesh.vertex_normals, np.float32), np.asarray(mesh.faces, np.int32), j, w,
                np.tile(np.eye(4), (joints, 1, 1)))


def _closed(v, t):
    m = trimesh.Trimesh(v, t, process=False)
    return m.is_watertight and m.is_winding_consistent, m


def test_plane_cut_capsule_gives_two_closed_pieces_with_the_volume():
    m = trimesh.creation.capsule(height=2.0, radius=0.5, count=[48, 48])
    v = np.asarray(m.vertices)
    pos, neg = mesh_edit.plane_cut(v, m.vertex_normals, m.faces, [0, 0, 0.2], [0.1, 0.2, 1.0], v[:, 2] > 0.9)
    ok_p, mp = _closed(pos.vertices, pos.triangles)
    ok_n, mn = _closed(neg.vertices, neg.triangles)
    assert ok_p and ok_n
    assert mp.volume > 0 and mn.volume > 0
    assert mp.volume + mn.volume == pytest.approx(m.volume, rel=1e-9)
    # the cap lies on the plane
    n = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    assert np.all((pos.vertices[~pos.new] - [0, 0, 0.2]) @ n > 0)
    assert np.allclose((pos.vertices[pos.new] - [0, 0, 0.2]) @ n, 0, atol=1e-12)


def test_cut_is_local_other_limbs_crossing_the_plane_are_untouched():
    a = trimesh.creation.cylinder(radius=0.3, height=2.0, sections=24)
    b = a.copy()
    b.apply_translation([2.0, 0, 0])
    both = trimesh.util.concatenate([a, b])
    v = np.asarray(both.vertices)
    seed = (v[:, 0] < 1.0) & (v[:, 2] > 0.5)
    pos, neg = mesh_edit.plane_cut(v, both.vertex_normals, both.faces, [0, 0, 0], [0, 0, 1], seed)
    assert _closed(pos.vertices, pos.triangles)[0] and _closed(neg.vertices, neg.triangles)[0]
    assert pos.vertices[:, 0].max() < 1.0          # only the seeded cylinder was cut
    other = v[len(a.vertices):]
    assert np.all(mesh_edit._exact_match(neg.vertices.astype(np.float32), other.astype(np.float32)) >= 0)
    assert len(neg.triangles) - len(b.faces) < len(a.faces) + 200


def test_cut_skin_remaps_each_piece_and_keeps_far_weights():
    m = trimesh.creation.capsule(height=2.0, radius=0.4, count=[32, 32])
    v = np.asarray(m.vertices)
    sk = _skin(m, np.where(v[:, 2] > 0, 1, 0), second=(2, 0.7))
    part = np.array([False, True, False])
    out, piece = mesh_edit.cut_skin(sk, [0, 0, 0.0], [0, 0, 1], part, pos_map=np.array([5, 1, 5]),
                                    neg_map=np.array([0, 0, 2]), inverse_bind=np.tile(np.eye(4), (6, 1, 1)))
    assert _closed(out.rest_vertices, out.triangles)[0]
    top = piece == 1
    assert set(np.unique(out.joints[top][out.weights[top] > 0])) <= {1, 5}
    assert set(np.unique(out.joints[~top][out.weights[~top] > 0])) <= {0, 2}
    np.testing.assert_allclose(out.weights.sum(1), 1.0, rtol=1e-6)


def test_union_keeps_far_weights_bit_for_bit_and_is_watertight():
    a = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    b = trimesh.creation.capsule(height=1.5, radius=0.25, count=[24, 24])
    b.apply_translation([0, 0, 1.4])
    sa = _skin(a, 0, second=(2, 0.6))
    sb = _skin(b, 1)
    out, seam = mesh_edit.union_skins(sa, sb, np.tile(np.eye(4), (3, 1, 1)), seam_radius=0.2)
    ok, mm = _closed(out.rest_vertices, out.triangles)
    assert ok and mm.body_count == 1
    assert 0 < seam.sum() < 0.2 * len(seam)
    far = ~seam
    # far vertices: same coordinates as an input vertex and the same weights, bit for bit
    src = np.concatenate([sa.rest_vertices, sb.rest_vertices])
    idx = mesh_edit._exact_match(src, out.rest_vertices[far])
    assert np.all(idx >= 0)
    np.testing.assert_array_equal(out.weights[far], np.concatenate([sa.weights, sb.weights])[idx])
    np.testing.assert_array_equal(out.joints[far], np.concatenate([sa.joints, sb.joints])[idx])
    # seam vertices mix both sides
    assert np.any((out.joints[seam] == 1) & (out.weights[seam] > 0)) and np.any((out.joints[seam] == 0) & (out.weights[seam] > 0))
    np.testing.assert_allclose(out.weights.sum(1), 1.0, rtol=1e-6)


def test_union_refuses_open_meshes():
    a = trimesh.creation.box()
    open_a = trimesh.Trimesh(a.vertices, a.faces[:-1], process=False)
    sa = _skin(open_a, 0)
    sb = _skin(trimesh.creation.box(), 1)
    with pytest.raises(ValueError, match="closed"):
        mesh_edit.union_skins(sa, sb, np.tile(np.eye(4), (2, 1, 1)))


def test_local_union_equals_the_whole_union_and_keeps_far_triangles():
    a = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    b = trimesh.creation.capsule(height=1.5, radius=0.25, count=[24, 24])
    b.apply_transform(trimesh.transformations.rotation_matrix(0.6, [1, 0, 0]))
    b.apply_translation([0.2, 0.3, 1.3])
    sa, sb = _skin(a, 0), _skin(b, 1)
    ib = np.tile(np.eye(4), (2, 1, 1))
    res = mesh_edit._local_union(sa.rest_vertices, sa.triangles, sb.rest_vertices, sb.triangles)
    assert res is not None                       # the local path did run
    # the bare unions (the seam's blending smooths each along its own triangulation)
    local, _ = mesh_edit.union_skins(sa, sb, ib, blend_rings=0)
    whole, _ = mesh_edit.union_skins(sa, sb, ib, local=False, blend_rings=0)
    ok_l, ml = _closed(local.rest_vertices, local.triangles)
    ok_w, mw = _closed(whole.rest_vertices, whole.triangles)
    assert ok_l and ok_w and ml.body_count == 1
    assert ml.volume == pytest.approx(mw.volume, rel=1e-6)
    assert ml.volume < a.volume + b.volume - 1e-3      # they did overlap
    # the sphere's triangles away from the capsule come through as they were
    far = np.all(np.asarray(a.vertices)[a.faces][:, :, 2] < 0.0, axis=1)
    tri_xyz = {tuple(np.round(x, 6).ravel()) for x in local.rest_vertices[local.triangles]}
    kept = [tuple(np.round(x, 6).ravel()) in tri_xyz for x in np.asarray(a.vertices, np.float32)[a.faces[far]]]
    assert all(kept)
    np.testing.assert_allclose(local.weights.sum(1), 1.0, rtol=1e-6)


def test_the_seam_is_blended_closed_and_free_of_self_intersections():
    from support.meshcheck import dihedral_angles, self_intersections
    a = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    b = trimesh.creation.capsule(height=1.5, radius=0.35, count=[32, 32])
    b.apply_translation([0, 0, 1.2])
    sa, sb = _skin(a, 0), _skin(b, 1)
    ib = np.tile(np.eye(4), (2, 1, 1))
    bare, seam0 = mesh_edit.union_skins(sa, sb, ib, blend_rings=0)
    blended, seam = mesh_edit.union_skins(sa, sb, ib)
    ok, m = _closed(blended.rest_vertices, blended.triangles)
    assert ok and m.body_count == 1
    assert self_intersections(blended.rest_vertices, blended.triangles) == 0
    assert seam.sum() > seam0.sum()                  # the band reaches past the seam's own vertices
    # the crease along the seam: the sharpest edges of the bare union are where the two meet
    crease = lambda s: np.percentile(dihedral_angles(s.rest_vertices, s.triangles), 99.5)
    assert crease(blended) < 0.8 * crease(bare)
    # far from the seam nothing moved
    far = ~seam
    src = np.concatenate([sa.rest_vertices, sb.rest_vertices])
    assert np.all(mesh_edit._exact_match(src, blended.rest_vertices[far]) >= 0)
    # a fillet fills the crease a little, nothing more
    assert 0 <= m.volume - trimesh.Trimesh(bare.rest_vertices, bare.triangles).volume < 0.03 * m.volume
