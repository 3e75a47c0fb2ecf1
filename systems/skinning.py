"""Linear blend skinning (four influences) of a Skin by a world pose."""
from __future__ import annotations

import numpy as np

from engine.jit import use_parallel
from .fk import skin_matrices
from .kernels.skinning import _lbs4, _lbs4_parallel


def lbs4(rest_v, rest_n, joints, weights, mats, out_v=None, out_n=None):
    """rest_v, rest_n (V, 3) float32; joints (V, 4) uint16; weights (V, 4) float32;
    mats (J, 3, 4) float32 → (out_v, out_n) (V, 3) float32. Parallel only above the jit
    policy's threshold, where it pays."""
    if out_v is None:
        out_v = np.empty_like(rest_v)
    if out_n is None:
        out_n = np.empty_like(rest_n)
    if joints.size and int(joints.max()) >= len(mats):
        raise ValueError(f"skin references joint {int(joints.max())} but the pose has {len(mats)}")
    fn = _lbs4_parallel if use_parallel(len(rest_v)) else _lbs4
    fn(rest_v, rest_n, joints, weights, mats, out_v, out_n)
    return out_v, out_n


def skin_vertices(skin, world_pos, world_rot):
    """Pose ``skin`` (components.skin.Skin) in place by a world pose; returns (vertices, normals)."""
    mats = skin_matrices(world_pos, world_rot, skin.inverse_bind)
    return lbs4(skin.rest_vertices, skin.rest_normals, skin.joints, skin.weights, mats, skin.vertices, skin.normals)
