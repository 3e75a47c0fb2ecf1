"""The built-in squid scene and the automatic skin weights behind it."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from animesh.components import quat
from animesh.scenes.squid import build_squid
from animesh.systems.modeling import skin_weights

ARMS = [f"arm{i}" for i in range(8)]
TENTACLES = ["tentacle0", "tentacle1"]


@pytest.fixture(scope="module")
def squid():
    t0 = time.perf_counter()
    c = build_squid()
    dt = time.perf_counter() - t0
    print(f"\nbuild_squid(): {c.skin.vertex_count} vertices, {len(c.skin.triangles)} triangles in {dt:.3f} s")
    return c


def _chain(sk, name):
    names = [n for n in sk.names if n.rsplit("_", 1)[0] == name]
    return names, sk.chain(names)


def _chain_length(sk, idx):
    pos, _ = sk.rest_world()
    return float(np.linalg.norm(np.diff(pos[idx], axis=0), axis=1).sum())


def _dense(skin, joint_count):
    v = skin.vertex_count
    w = np.zeros((v, joint_count))
    np.add.at(w, (np.repeat(np.arange(v), 4), skin.joints.ravel().astype(np.int64)), skin.weights.ravel())
    return w


def _pose(sk, local):
    """World matrices (J, 4, 4) of local rotations ``local`` (J, 4) (independent of systems.fk)."""
    pos = np.zeros((sk.joint_count, 3))
    rot = np.zeros((sk.joint_count, 4))
    for i in range(sk.joint_count):
        p = sk.parent[i]
        local_i = quat.multiply(sk.rest_rotation[i], local[i])
        if p < 0:
            pos[i], rot[i] = sk.offset[i], local_i
        else:
            pos[i] = pos[p] + quat.rotate(rot[p], sk.offset[i])
            rot[i] = quat.multiply(rot[p], local_i)
    m = np.tile(np.eye(4), (sk.joint_count, 1, 1))
    m[:, :3, :3] = quat.to_matrix(rot)
    m[:, :3, 3] = pos
    return m


def _lbs(skin, world):
    """Plain numpy linear blend skinning: Σ w_k · (world · inverse_bind)[j_k] · v."""
    mats = world @ skin.inverse_bind
    v = np.c_[skin.rest_vertices.astype(np.float64), np.ones(skin.vertex_count)]
    out = np.zeros((skin.vertex_count, 3))
    for k in range(4):
        out += skin.weights[:, k, None] * np.einsum("vij,vj->vi", mats[skin.joints[:, k]], v)[:, :3]
    return out


def _edges(tri):
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


# --- skeleton ---------------------------------------------------------------------------------

def test_skeleton_has_mantle_eight_arms_and_two_longer_tentacles(squid):
    sk = squid.skeleton
    assert sk.names[0] == "mantle" and sk.roots() == [0]
    mantle_names, mantle = _chain(sk, "mantle")
    assert sk.names[mantle[0]] == "mantle" and len(mantle) == 4
    pos, rot = sk.rest_world()
    assert np.all(np.diff(pos[mantle, 1]) > 0.1), "the mantle chain points up +Y"
    assert np.allclose(sk.rest_rotation, [0, 0, 0, 1])
    arm_lengths = []
    for name in ARMS + TENTACLES:
        names, idx = _chain(sk, name)
        assert sk.parent[idx[0]] == 0, f"{name} hangs from the mantle root"
        assert names[0] == f"{name}_0"
        bones = len(idx) - 1
        assert bones >= 8
        if name.startswith("arm"):
            assert bones == 8
            arm_lengths.append(_chain_length(sk, idx))
        else:
            assert bones == 11
            assert _chain_length(sk, idx) > 1.3 * max(arm_lengths)
        assert pos[idx[0], 1] < pos[0, 1], "appendages leave the base of the mantle"
        if name.startswith("arm"):
            assert pos[idx[-1], 1] < pos[idx[0], 1] - 0.2, "arms hang downward"
        else:  # tentacles rest raised out to the sides, like T-pose arms
            assert abs(pos[idx[-1], 0]) > 0.8 and abs(pos[idx[-1], 1] - pos[idx[0], 1]) < 0.3
    assert sk.joint_count == 4 + 8 * 9 + 2 * 12 + 2


def test_fin_joints_hang_from_mantle_2_and_point_to_the_fin_tips(squid):
    sk, v = squid.skeleton, squid.skin.rest_vertices
    pos, _ = sk.rest_world()
    m2 = sk.index("mantle_2")
    for name, side in (("fin_l", 1.0), ("fin_r", -1.0)):
        j = sk.index(name)
        assert sk.parent[j] == m2 and not sk.children(j)
        bone = pos[j] - pos[m2]
        assert np.sign(bone[0]) == side and abs(bone[0]) > 0.15 and abs(bone[2]) < 1e-9
        # the joint sits at the fin's outermost point: no skin lies farther out on that side
        band = v[v[:, 1] > 0.3]                   # above the head: mantle and fins only
        outer = band[np.argmax(side * band[:, 0])]
        assert np.linalg.norm(outer - pos[j]) < 0.01
    # the whole fin stays above mantle_2 and below the mantle tip
    assert pos[m2, 1] < pos[sk.index("fin_l"), 1] < pos[sk.index("mantle_tip"), 1]


def test_squid_abstracts_into_fins_and_crown_then_the_whole(squid):
    from animesh.systems.matching.abstraction import abstract_tree
    sk = squid.skeleton
    h = abstract_tree(sk.rest_world()[0], sk.parent)
    lv = h.levels
    assert len(lv) == 2
    first = {sk.names[k.root]: sorted(sk.names[b.tip] for b in k.branches) for k in lv[0]}
    assert first["mantle_2"] == ["fin_l", "fin_r", "mantle_tip"]
    assert sorted(first["mantle"]) == sorted([f"{a}_8" for a in ARMS] + [f"{t}_11" for t in TENTACLES])
    whole, = lv[1]
    assert sorted(sk.names[b.tip] for b in whole.branches) == ["mantle", "mantle_2"]


def test_size_about_one_and_a_half_metres(squid):
    v = squid.skin.rest_vertices
    height = float(v[:, 1].max() - v[:, 1].min())
    assert 1.3 < height < 1.7
    pos, _ = squid.skeleton.rest_world()
    assert v[:, 1].max() > pos[:, 1].max() and v[:, 1].min() < pos[:, 1].min()


def test_tentacles_read_as_two_arms_from_the_front(squid):
    """Left and right of the front camera, far apart, mostly in the XY plane."""
    sk = squid.skeleton
    pos, _ = sk.rest_world()
    tip0 = pos[sk.index("tentacle0_11")]
    tip1 = pos[sk.index("tentacle1_11")]
    assert tip0[0] < -0.3 and tip1[0] > 0.3
    for tip in (tip0, tip1):
        assert abs(tip[2]) < 0.1 * abs(tip[0])
    # arms fan out: the tips' projections on the front view are distinct points
    tips = np.array([pos[sk.index(f"{a}_8")][:2] for a in ARMS])
    gaps = np.linalg.norm(tips[:, None] - tips[None], axis=-1) + np.eye(8)
    assert gaps.min() > 0.03


def test_default_binds_drive_the_whole_squid_as_in_a_mirror(squid):
    sk = squid.skeleton
    pos, _ = sk.rest_world()
    # The arms drive the tentacles (first, so routes with arms only know where they go), the
    # legs six of the arms, the spine the mantle.
    tentacles, rest = squid.default_binds[:2], squid.default_binds[2:]
    sides = {}
    for source, target in tentacles:
        assert sk.chain(target) is not None and len(target) == 12
        assert target[0].startswith("tentacle") and target[-1].endswith("_11")
        sides[source[0][:4]] = np.sign(pos[sk.index(target[-1]), 0])
    # Front camera looks along -Z: screen left is -X; the performer's left hand drives it.
    assert sides == {"Left": -1.0, "Righ": 1.0}
    legs = {"Left": set(), "Righ": set()}
    for source, target in rest:
        sk.chain(target)
        if source[0].endswith("UpLeg"):
            legs[source[0][:4]].add(np.sign(pos[sk.index(target[-1]), 0]))
        else:
            assert source[0] == "LowerBack" and target[-1] == "mantle_tip"
            assert target[0] != sk.names[sk.roots()[0]]  # the root's bone would turn the whole squid
    assert legs == {"Left": {-1.0}, "Righ": {1.0}}  # as in a mirror, like the tentacles
    targets = [t[0] for _, t in squid.default_binds]
    assert len(targets) == len(set(targets)) == 2 + 6 + 1


def test_default_bind_sources_are_real_joints_of_the_builtin_walk(squid):
    data = Path(__file__).resolve().parents[2] / "scenes" / "data"
    files = sorted(data.glob("*.bvh"))
    if not files:
        pytest.skip("no built-in recording in scenes/data yet")
    text = "\n".join(f.read_text(errors="replace") for f in files)
    for source, _ in squid.default_binds:
        for name in source:
            assert f"JOINT {name}" in text, name


def test_camera_frames_the_whole_squid(squid):
    cam = squid.meta["camera"]
    eye, target, up = (np.asarray(cam[k], dtype=float) for k in ("eye", "target", "up"))
    assert np.allclose(up, [0, 1, 0])
    fwd = (target - eye) / np.linalg.norm(target - eye)
    assert fwd[2] < -0.9, "a front view, looking along -Z"
    rel = squid.skin.rest_vertices - eye
    cos = rel @ fwd / np.linalg.norm(rel, axis=1)
    assert np.degrees(np.arccos(cos.min())) < 20.0, "fits a 40° field of view"


# --- mesh -------------------------------------------------------------------------------------

def test_mesh_is_one_watertight_outward_solid(squid):
    s = squid.skin
    assert s.vertex_count >= 20000
    m = trimesh.Trimesh(s.rest_vertices, s.triangles, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert m.volume > 0.0, "outward winding"
    assert len(m.split(only_watertight=False)) == 1
    # stored normals agree with the faces around each vertex (trimesh weights them by angle;
    # only in the sharp creases where the arms' bases meet may the two differ much)
    agree = np.einsum("ij,ij->i", m.vertex_normals, s.rest_normals)
    assert agree.min() > 0.0 and np.mean(agree > 0.9) > 0.95
    assert s.colors.shape == (s.vertex_count, 3) and s.colors.min() >= 0 and s.colors.max() <= 1
    assert s.triangles.dtype == np.int32


def test_resolution_follows_the_vertex_argument():
    t0 = time.perf_counter()
    big = build_squid(50000)
    dt = time.perf_counter() - t0
    print(f"\nbuild_squid(50000): {big.skin.vertex_count} vertices in {dt:.3f} s")
    assert 45000 <= big.skin.vertex_count <= 55000
    small = build_squid(5000)
    assert 4000 <= small.skin.vertex_count <= 6500
    assert trimesh.Trimesh(small.skin.rest_vertices, small.skin.triangles, process=False).is_watertight


def test_build_is_deterministic(squid):
    again = build_squid()
    for a, b in ((squid.skin.rest_vertices, again.skin.rest_vertices), (squid.skin.triangles, again.skin.triangles),
                 (squid.skin.joints, again.skin.joints), (squid.skin.weights, again.skin.weights)):
        assert np.array_equal(a, b)


# --- skin -------------------------------------------------------------------------------------

def test_weights_are_normalised_and_every_joint_has_skin(squid):
    s, sk = squid.skin, squid.skeleton
    assert s.weights.dtype == np.float32 and s.joints.dtype == np.uint16
    assert np.all(s.weights >= 0.0)
    assert np.allclose(s.weights.sum(axis=1), 1.0, atol=1e-5)
    assert int(s.joints.max()) < sk.joint_count
    w = _dense(s, sk.joint_count)
    weak = [sk.names[j] for j in range(sk.joint_count) if w[:, j].max() < 0.3]
    assert not weak, f"joints with no skin of their own: {weak}"


def test_weights_vary_smoothly_over_the_mesh(squid):
    s, sk = squid.skin, squid.skeleton
    w = _dense(s, sk.joint_count)
    e = _edges(s.triangles)
    step = np.abs(w[e[:, 0]] - w[e[:, 1]]).max(axis=1)
    print(f"\nlargest weight change across an edge: {step.max():.3f}, 99.9th percentile {np.quantile(step, 0.999):.3f}")
    assert step.max() < 0.2


def test_every_inner_joint_of_an_arm_blends_with_its_neighbours(squid):
    """A hard step would leave no vertex half-way between two consecutive bones."""
    s, sk = squid.skin, squid.skeleton
    w = _dense(s, sk.joint_count)
    for name in ARMS + TENTACLES:
        _, idx = _chain(sk, name)
        for a, b in zip(idx[:-2], idx[1:-1]):
            share = w[:, a] / np.maximum(w[:, a] + w[:, b], 1e-12)
            both = (w[:, a] + w[:, b]) > 0.8
            mid = both & (share > 0.3) & (share < 0.7)
            assert mid.sum() >= 10, f"{sk.names[a]} → {sk.names[b]}"


def test_rest_pose_leaves_the_mesh_in_place(squid):
    sk, s = squid.skeleton, squid.skin
    world = _pose(sk, quat.identity(sk.joint_count))
    assert np.allclose(world @ s.inverse_bind, np.eye(4), atol=1e-12)
    assert np.abs(_lbs(s, world) - s.rest_vertices).max() < 1e-5


def test_bending_a_tentacle_moves_only_that_tentacle(squid):
    sk, s = squid.skeleton, squid.skin
    local = quat.identity(sk.joint_count)
    j = sk.index("tentacle0_1")
    local[j] = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]   # 90° about +Z
    moved = np.linalg.norm(_lbs(s, _pose(sk, local)) - s.rest_vertices, axis=1)
    pos, _ = sk.rest_world()
    tip = pos[sk.index("tentacle0_11")]
    near_tip = np.linalg.norm(s.rest_vertices - tip, axis=1) < 0.05
    assert moved[near_tip].min() > 0.3
    far = (s.rest_vertices[:, 0] > 0.05) | (s.rest_vertices[:, 1] > 0.1)   # other side, mantle
    assert moved[far].max() < 1e-6


def test_fins_are_skinned_to_the_fin_joints(squid):
    sk, s = squid.skeleton, squid.skin
    w = _dense(s, sk.joint_count)
    pos, _ = sk.rest_world()
    for name, other in (("fin_l", "fin_r"), ("fin_r", "fin_l")):
        j, o = sk.index(name), sk.index(other)
        near_tip = np.linalg.norm(s.rest_vertices - pos[j], axis=1) < 0.03
        assert near_tip.sum() >= 5 and w[near_tip, j].min() > 0.6
        # a fin joint's skin is its own fin and the mantle beside it: none on the far half (past
        # the smoothing's reach across the middle), nothing below the fins
        side = np.sign(pos[j, 0])
        assert np.all(w[side * s.rest_vertices[:, 0] < -0.02, j] == 0.0)
        assert np.all(w[s.rest_vertices[:, 1] < 0.3, j] == 0.0)
        assert w[:, o][near_tip].max() == 0.0
    # Flapping fin_l (a turn about its bone's up axis) moves the +X fin, and not the other fin,
    # the arms or the tentacles.
    local = quat.identity(sk.joint_count)
    local[sk.index("fin_l")] = [0.0, 0.0, np.sin(np.pi / 8), np.cos(np.pi / 8)]
    moved = np.linalg.norm(_lbs(s, _pose(sk, local)) - s.rest_vertices, axis=1)
    tip = np.linalg.norm(s.rest_vertices - pos[sk.index("fin_l")], axis=1) < 0.06
    assert moved[tip].max() > 0.01
    assert moved[(s.rest_vertices[:, 0] < -0.02) | (s.rest_vertices[:, 1] < 0.2)].max() < 1e-6


# --- skin_weights on small inputs -------------------------------------------------------------

def test_distance_weights_split_evenly_at_a_joint_and_favour_the_near_bone():
    start = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    end = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    pts = np.array([[1.0, 0.2, 0.0], [0.3, 0.2, 0.0], [1.7, -0.2, 0.0]])
    w = skin_weights.distance_weights(pts, start, end, np.array([0, 1]), 3)
    assert np.allclose(w[0], [0.5, 0.5, 0.0])
    assert w[1, 0] > 0.9 and w[2, 1] > 0.9 and np.all(w[:, 2] == 0.0)


def test_top_influences_keeps_the_largest_four():
    w = np.array([[0.05, 0.3, 0.1, 0.25, 0.2, 0.1], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    j, k = skin_weights.top_influences(w)
    assert j[0].tolist() == [1, 3, 4, 2] and np.isclose(k[0].sum(), 1.0)
    assert np.allclose(k[0], np.array([0.3, 0.25, 0.2, 0.1]) / 0.85)
    assert j[1, 0] == 2 and np.allclose(k[1], [1, 0, 0, 0])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6), st.integers(1, 40))
def test_distance_weights_are_a_partition_of_unity(seed, segments, points):
    rng = np.random.default_rng(seed)
    start, end = rng.normal(size=(segments, 3)), rng.normal(size=(segments, 3))
    joint = rng.integers(0, 5, size=segments)
    p = rng.normal(size=(points, 3))
    w = skin_weights.distance_weights(p, start, end, joint, 5, soft=float(rng.uniform(0, 0.2)))
    assert np.all(w >= 0) and np.allclose(w.sum(1), 1.0)
    unused = np.setdiff1d(np.arange(5), joint)
    assert np.all(w[:, unused] == 0.0)
    j, k = skin_weights.top_influences(w)
    assert np.allclose(k.sum(1), 1.0, atol=1e-6) and np.all(k >= 0)
    # the heaviest kept influence is the joint of the nearest segment
    d = skin_weights.segment_distances(p, start, end)
    nearest = joint[np.argmin(d, axis=1)]
    best = np.take_along_axis(w, nearest[:, None], 1)[:, 0]
    assert np.allclose(best, w.max(1))


def test_smoothing_keeps_rows_summing_to_one():
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    w = np.eye(4)
    out = skin_weights.smooth_weights(w, tri, iterations=5)
    assert np.allclose(out.sum(1), 1.0)
    assert out[1, 1] < 1.0 and out[1, 0] > 0.0
