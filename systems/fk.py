"""Forward kinematics: modeling and animation rotations → world transforms (DESIGN §3)."""
from __future__ import annotations

import numpy as np

from animesh.components import quat
from animesh.systems.kernels.fk import fk_kernel, skin_matrices_kernel


def forward_kinematics(skeleton, modeling=None, animation=None, translation=None):
    """World pose of one skeleton.

    modeling : (J, 4) or None (identity); animation : (J, 4) or (T, J, 4) or None;
    translation : (J, 3) or (T, J, 3) local translations, or None for the rest offsets.
    Returns world_pos (…, J, 3) and world_rot (…, J, 4) float64, with a leading T axis when
    animation or translation had one."""
    j = skeleton.joint_count
    batched = (animation is not None and np.ndim(animation) == 3) or (translation is not None and np.ndim(translation) == 3)
    modeling = quat.identity(j) if modeling is None else np.ascontiguousarray(modeling, np.float64)
    if animation is None:
        animation = quat.identity(j)
    animation = np.asarray(animation, np.float64)
    if translation is None:
        translation = skeleton.offset
    translation = np.asarray(translation, np.float64)
    t = max(animation.shape[0] if animation.ndim == 3 else 1, translation.shape[0] if translation.ndim == 3 else 1)
    anim = _writable(np.broadcast_to(animation.reshape(-1, j, 4), (t, j, 4)))
    trans = _writable(np.broadcast_to(translation.reshape(-1, j, 3), (t, j, 3)))
    for name, a in (("modeling", modeling), ("animation", anim), ("translation", trans)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"forward_kinematics: non-finite {name}")
    wp = np.empty((t, j, 3))
    wr = np.empty((t, j, 4))
    fk_kernel(skeleton.parent.astype(np.int32), trans, np.ascontiguousarray(skeleton.rest_rotation), modeling, anim, wp, wr)
    return (wp, wr) if batched else (wp[0], wr[0])


def _writable(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous writable array (a copy only when it is not one): numba types a
    read-only array apart, and one signature per kernel is what start-up prepares."""
    if a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, order="C")


def skin_matrices(world_pos, world_rot, inverse_bind, out=None):
    """(J, 3), (J, 4), (J, 4, 4) → (J, 3, 4) float32 skinning matrices (world · inverse bind)."""
    if out is None:
        out = np.empty((len(world_pos), 3, 4), np.float32)
    skin_matrices_kernel(np.ascontiguousarray(world_pos, np.float64), np.ascontiguousarray(world_rot, np.float64),
                   np.ascontiguousarray(inverse_bind, np.float64), out)
    return out


def local_rotations(parent: np.ndarray, world_rot: np.ndarray) -> np.ndarray:
    """World rotations (T, J, 4) → full local rotations (T, J, 4): each joint's rotation
    relative to its parent's world rotation (a root's is its world rotation)."""
    local = np.array(world_rot, dtype=np.float64, copy=True)
    child = np.flatnonzero(parent >= 0)
    local[:, child] = quat.multiply(quat.conjugate(world_rot[:, parent[child]]), world_rot[:, child])
    return local
