"""Motion data: a source skeleton's clip, and MotionTrack, the paper's §5.1 representation."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from animesh.components.skeleton import Skeleton


class _Timed:
    """Frame count and duration of anything with ``times (F,)``."""

    times: np.ndarray

    @property
    def frame_count(self) -> int:
        return len(self.times)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0


@dataclass
class Clip(_Timed):
    """Motion of a whole source skeleton, as read from a file or a recording.

    times : (F,) float64 seconds, 0 at the first frame, increasing;
    local_rotations : (F, J, 4) float64 local joint rotations (x, y, z, w), relative to the
        rest rotation (the joint's local rotation is ``rest_rotation * local_rotations[f]``);
    local_translations : (F, J, 3) float64 local joint translations (the offsets, replaced by
        position channels where a file has them);
    world_positions : (F, J, 3) float64 or None, for position-only sources (Kinect, Leap):
        when set, rotations are derived from bone directions (swing only).
    """

    skeleton: Skeleton
    times: np.ndarray
    local_rotations: np.ndarray
    local_translations: np.ndarray
    name: str = ""
    world_positions: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    def from_frame(self, first: int) -> "Clip":
        """The clip from frame ``first`` on, its times starting at 0 (the same arrays, sliced)."""
        if not 0 <= first < self.frame_count:
            raise ValueError(f"frame {first} is outside the clip's {self.frame_count} frames")
        return Clip(self.skeleton, self.times[first:] - self.times[first], self.local_rotations[first:],
                    self.local_translations[first:], self.name,
                    None if self.world_positions is None else self.world_positions[first:],
                    list(self.warnings), dict(self.meta))

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64)
        f, j = len(self.times), self.skeleton.joint_count
        self.local_rotations = np.asarray(self.local_rotations, dtype=np.float64).reshape(f, j, 4)
        self.local_translations = np.asarray(self.local_translations, dtype=np.float64).reshape(f, j, 3)
        if self.world_positions is not None:
            self.world_positions = np.asarray(self.world_positions, dtype=np.float64).reshape(f, j, 3)


@dataclass
class MotionTrack(_Timed):
    """One source chain's motion (paper §5.1, DESIGN §3).

    times : (F,) float64 seconds;
    params : (K+1,) float64 unit arc-length parameters of the source nodes, 0 … 1;
    basis : (3, 3) float64, columns x, y, z of the chain's basis in world (source) space;
    rotations : (F, K+1, 4) float64 cumulative rotations Q_j in the chain's basis,
        Q_0 = identity, Q_{j+1} = rotation of source bone j from its rest orientation;
    source_joints : the K+1 source joint names, root→tip.
    """

    times: np.ndarray
    params: np.ndarray
    basis: np.ndarray
    rotations: np.ndarray
    source_joints: list[str] = field(default_factory=list)
    name: str = ""

    def __post_init__(self) -> None:
        self.times = np.ascontiguousarray(self.times, dtype=np.float64)
        self.params = np.ascontiguousarray(self.params, dtype=np.float64)
        self.basis = np.ascontiguousarray(self.basis, dtype=np.float64).reshape(3, 3)
        self.rotations = np.ascontiguousarray(self.rotations, dtype=np.float64)
        f, k1 = len(self.times), len(self.params)
        if self.rotations.shape != (f, k1, 4):
            raise ValueError(f"MotionTrack rotations {self.rotations.shape} do not fit {f} frames × {k1} nodes")
        if k1 < 2 or abs(self.params[0]) > 1e-12 or abs(self.params[-1] - 1.0) > 1e-12 or np.any(np.diff(self.params) <= 0):
            raise ValueError("MotionTrack params must rise strictly from 0 to 1")


@dataclass
class Take:
    """A recorded pass (paper §3): the live motion of a part between record start and stop.

    name : shown in the timeline ("take 1"); tracks : indices of its MotionTracks in the
    character's library (one per chain recorded together); part : the root joint of the first
    target chain when it was recorded; start : timeline seconds where it begins (its chains'
    time offset is ``-start``); duration : seconds; layer : composition order (later takes
    compose on top); muted : a muted take drives nothing until unmuted; root : (F, 4) float64
    or None, the root travel it recorded — per row the take time and the world translation
    (x, y, z) added to the skeleton roots then (systems.retarget.root_motion)."""

    name: str
    tracks: list[int]
    part: str
    start: float
    duration: float
    layer: int = 0
    muted: bool = False
    root: np.ndarray | None = None
