"""Bindings: which target bone samples which MotionTrack, and where (DESIGN §3).

Stored per bone as a structure of arrays so one kernel call samples every binding. A chain
binding of K target bones is K rows sharing a ``chain_id``.

A target bone k on a chain rotated by joint ``joint[k]`` gets the local animation rotation
``A_k = C_k^-1 · R_k · C_k`` with ``R_k = q(u0_k)^-1 · q(u1_k)`` sampled from its track, and
``C_k = B_t^T · G0_k`` the fixed change of frame from the joint's rest world frame to the target
chain's basis (both fixed when the binding is made).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BINDING_DTYPE = np.dtype([
    ("joint", np.int32),        # target joint whose rotation the bone takes
    ("track", np.int32),        # index into the motion library
    ("u0", np.float64),         # track parameter at the bone's start node
    ("u1", np.float64),         # track parameter at the bone's end node
    ("frame", np.float64, (4,)),  # C_k quaternion (x, y, z, w)
    ("time_offset", np.float64),  # seconds added to the clock before sampling
    ("layer", np.int32),
    ("chain_id", np.int32),
])


def empty_bindings(n: int = 0) -> np.ndarray:
    b = np.zeros(n, dtype=BINDING_DTYPE)
    b["frame"][:, 3] = 1.0
    return b


@dataclass
class ChainBinding:
    """How a chain binding was made (kept so edits and the project file can rebuild rows)."""

    chain_id: int
    track: int
    target_joints: list[str]     # root→tip, K+1 names
    params: np.ndarray            # (K+1,) u on the track
    basis: np.ndarray             # (3, 3) target basis (columns x, y, z)
    frames: np.ndarray            # (K, 4) C_k per bone, fixed when the binding is made
    time_offset: float = 0.0
    layer: int = 0
    source_joints: list[str] | None = None  # the track's source chain, for display
