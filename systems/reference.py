"""Float64 numpy twins of every numba kernel, written for clarity, not speed.

Tests compare each kernel against its twin on random and real inputs; ``animesh bench`` times
the twins beside the kernels. A topic's own twins live in its package's ``reference`` module
(``systems/matching/reference.py``) and are re-exported here so this module is the one index of
references.
"""
from __future__ import annotations

import numpy as np

from animesh.components import quat
from animesh.systems.matching.reference import rank_entries  # noqa: F401 (the matching twin, kept beside its topic)
from animesh.systems.modeling.reference import (  # noqa: F401 (the modeling twins, kept beside their topic)
    best_triangle, knn, ldl, ldl_solve, union_ball_height, nearest_on_sides, permuted_upper, segment_min_distances)


def forward_kinematics(parent, translation, rest_rot, modeling, animation):
    """parent (J,); translation (T, J, 3); rest_rot, modeling (J, 4); animation (T, J, 4)
    → world_pos (T, J, 3), world_rot (T, J, 4), all float64."""
    translation = np.asarray(translation, np.float64)
    animation = np.asarray(animation, np.float64)
    t, j = animation.shape[:2]
    local = quat.multiply(quat.multiply(rest_rot, modeling)[None], animation)
    pos = np.zeros((t, j, 3))
    rot = np.zeros((t, j, 4))
    for i in range(j):
        p = parent[i]
        if p < 0:
            rot[:, i] = quat.normalize(local[:, i])
            pos[:, i] = translation[:, i]
        else:
            rot[:, i] = quat.normalize(quat.multiply(rot[:, p], local[:, i]))
            pos[:, i] = pos[:, p] + quat.rotate(rot[:, p], translation[:, i])
    return pos, rot


def skin_matrices(world_pos, world_rot, inverse_bind):
    """(J, 3), (J, 4), (J, 4, 4) → (J, 3, 4) float64: top rows of world · inverse_bind."""
    world = np.tile(np.eye(4), (len(world_pos), 1, 1))
    world[:, :3, :3] = quat.to_matrix(world_rot)
    world[:, :3, 3] = world_pos
    return (world @ inverse_bind)[:, :3, :]


def lbs(rest_v, rest_n, joints, weights, mats):
    """Linear blend skinning in float64: (V, 3), (V, 3), (V, 4), (V, 4), (J, 3, 4) → (V, 3), (V, 3)."""
    m = np.einsum("vk,vkij->vij", np.asarray(weights, np.float64), np.asarray(mats, np.float64)[joints])
    v = np.einsum("vij,vj->vi", m[:, :, :3], np.asarray(rest_v, np.float64)) + m[:, :, 3]
    n = np.einsum("vij,vj->vi", m[:, :, :3], np.asarray(rest_n, np.float64))
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return v, n


def lbs_compact(rest, weights, joints, mesh_index, mats):
    """Twin of ``lbs_runs_kernel`` in float64: rest (V, 6), weights (V, 4) uint8 summing to
    255, joints (V, 4), mesh_index (V,) (rows in skinning order), mats (J, 3, 4)
    → out (V, 6) in mesh order (position, unit normal)."""
    rest = np.asarray(rest, np.float64)
    v, n = lbs(rest[:, :3], rest[:, 3:], np.asarray(joints, np.int64), np.asarray(weights, np.float64) / 255.0, mats)
    out = np.zeros((len(rest), 6))
    out[np.asarray(mesh_index, np.int64)] = np.concatenate([v, n], axis=1)
    return out


# Plain-numpy LBS formulations (float32), timed by ``animesh bench`` beside the kernels; the
# bench reports the fastest of them as the numpy figure, and which one it was.

def lbs_gemm(rest_v, joints, weights, mats):
    """Positions only, one batched matrix-vector product per influence (4 einsum passes over
    gathered (V, 3, 4) matrices)."""
    v4 = np.concatenate([rest_v, np.ones((len(rest_v), 1), rest_v.dtype)], axis=1)
    out = np.zeros((len(rest_v), 3), np.float32)
    flat = mats.reshape(len(mats), 12)
    for k in range(joints.shape[1]):
        m = flat[joints[:, k]].reshape(-1, 3, 4) * weights[:, k, None, None]
        out += np.einsum("vij,vj->vi", m, v4)
    return out


def lbs_blend_matmul(rest_v, rest_n, joints, weights, mats):
    """Positions and unit normals: the blended (V, 3, 4) matrices summed over the influences,
    then one batched matmul for positions and one for normals."""
    flat = mats.reshape(len(mats), 12)
    blend = flat[joints[:, 0]] * weights[:, 0, None]
    for k in range(1, joints.shape[1]):
        blend += flat[joints[:, k]] * weights[:, k, None]
    blend = blend.reshape(-1, 3, 4)
    pos = np.matmul(blend[:, :, :3], rest_v[:, :, None])[:, :, 0] + blend[:, :, 3]
    nrm = np.matmul(blend[:, :, :3], rest_n[:, :, None])[:, :, 0]
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), np.float32(1e-30))
    return pos, nrm


def lbs_transform_blend(rest_v, rest_n, joints, weights, mats):
    """Positions and unit normals: every vertex transformed by each of its four matrices (one
    (V, 3, 4) @ (V, 4) product per influence), the results blended by weight."""
    v4 = np.concatenate([rest_v, np.ones((len(rest_v), 1), rest_v.dtype)], axis=1)
    n4 = np.concatenate([rest_n, np.zeros((len(rest_n), 1), rest_n.dtype)], axis=1)
    pos = np.zeros((len(rest_v), 3), np.float32)
    nrm = np.zeros((len(rest_v), 3), np.float32)
    for k in range(joints.shape[1]):
        m = mats[joints[:, k]]
        w = weights[:, k, None]
        pos += w * np.matmul(m, v4[:, :, None])[:, :, 0]
        nrm += w * np.matmul(m, n4[:, :, None])[:, :, 0]
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), np.float32(1e-30))
    return pos, nrm


NUMPY_LBS = {"gemm per influence (positions only)": lbs_gemm, "blend then matmul": lbs_blend_matmul,
             "transform then blend": lbs_transform_blend}


def sample_track(times, params, rotations, u, t):
    """q(u, t) of one MotionTrack (times (F,), params (K+1,), rotations (F, K+1, 4)) for scalar
    u and t: slerp along the chain at the two bracketing frames, then slerp in time."""
    nf = len(times)
    j = int(np.clip(np.searchsorted(params, u, side="right") - 1, 0, len(params) - 2))
    s0, s1 = params[j], params[j + 1]
    beta = float(np.clip((u - s0) / (s1 - s0), 0.0, 1.0))
    if nf == 1 or t <= times[0]:
        f, alpha = 0, 0.0
    elif t >= times[-1]:
        f, alpha = nf - 2, 1.0
    else:
        f = int(np.searchsorted(times, t, side="right") - 1)
        alpha = (t - times[f]) / (times[f + 1] - times[f])
    qa = quat.slerp(rotations[f, j], rotations[f, j + 1], beta)
    if nf == 1:
        return qa
    qb = quat.slerp(rotations[f + 1, j], rotations[f + 1, j + 1], beta)
    return quat.slerp(qa, qb, alpha)


def sample_bindings(clock, rows, tracks, joint_count):
    """clock (T,); rows BINDING_DTYPE in composition order; tracks list of MotionTrack →
    animation (T, J, 4): identity composed with each row's A = C^-1 · q(u0)^-1 q(u1) · C."""
    out = np.zeros((len(clock), joint_count, 4))
    out[..., 3] = 1.0
    for ti, t in enumerate(clock):
        for r in rows:
            tr = tracks[r["track"]]
            tt = t + r["time_offset"]
            q0 = sample_track(tr.times, tr.params, tr.rotations, r["u0"], tt)
            q1 = sample_track(tr.times, tr.params, tr.rotations, r["u1"], tt)
            rr = quat.multiply(quat.conjugate(q0), q1)
            c = r["frame"]
            a = quat.multiply(quat.conjugate(c), quat.multiply(rr, c))
            out[ti, r["joint"]] = quat.multiply(out[ti, r["joint"]], a)
    return out


def chain_rotations(world_rot, joints, rest_conj, basis_q):
    """Twin of ``chain_rotations_kernel``: (J, 4), (K,), (K, 4), (4,) → (K+1, 4) with Q_0 = I and
    Q_{j+1} = b^-1 · (G_j · G0_j^-1) · b."""
    delta = quat.multiply(np.asarray(world_rot, np.float64)[joints], rest_conj)
    q = quat.multiply(quat.conjugate(basis_q), quat.multiply(delta, basis_q))
    return np.concatenate([quat.identity(1), quat.normalize(q)])


def blend_poses(prev_pos, prev_rot, pos, rot, alpha):
    """Twin of ``blend_poses_kernel``: lerp of positions, normalised lerp of rotations along the
    shorter arc, float64."""
    prev_pos, prev_rot = np.asarray(prev_pos, np.float64), np.asarray(prev_rot, np.float64)
    pos, rot = np.asarray(pos, np.float64), np.asarray(rot, np.float64)
    sign = np.where(np.sum(prev_rot * rot, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return prev_pos + alpha * (pos - prev_pos), quat.normalize(prev_rot + alpha * (sign * rot - prev_rot))
