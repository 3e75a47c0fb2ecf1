"""Live tracks: the newest frames of each bound source chain as cumulative rotations Q (paper
§5.1), in one buffer the sampling kernel reads in place every tick (no copy)."""
from __future__ import annotations

import numpy as np

from animesh.components import quat
from animesh.systems.fk import forward_kinematics
from animesh.systems.kernels.sampling import chain_rotations_kernel, sample_bindings_kernel
from animesh.systems.retarget.chains import (
    chain_basis,
    chain_params,
    cumulative_rotations,
    path_indices,
)


class LiveChain:
    """How one source chain turns a frame into cumulative rotations Q (K+1, 4)."""

    def __init__(self, skeleton, chain_names, kind: str, view, up, rest=None, flip_y=False):
        self.skeleton = skeleton
        self.names = list(chain_names)
        self.idx, down = path_indices(skeleton, self.names)
        # A path against parent→child is read from positions (rotations turn the wrong bones).
        self.kind = kind if down else "positions"
        self.view, self.up, self.flip_y = view, up, flip_y
        self.rest_pos = None
        self.rest_rot = None
        if rest is not None:
            self.set_rest(*rest)

    def set_rest(self, rest_pos, rest_rot=None) -> None:
        self.rest_pos = np.asarray(rest_pos)[self.idx]
        self.rest_rot = None if rest_rot is None else np.asarray(rest_rot)[self.idx[:-1]]
        self.basis, self.warning = chain_basis(self.rest_pos, self.view, self.up, self.flip_y)
        self.params = chain_params(self.rest_pos)
        self._basis_q = quat.from_matrix(self.basis)
        self._rest_conj = None if self.rest_rot is None else np.ascontiguousarray(quat.conjugate(self.rest_rot))
        self._bone_joints = np.ascontiguousarray(self.idx[:-1], np.int64)
        self._out = np.empty((len(self.idx), 4))

    def rotations(self, world_pos, world_rot=None) -> np.ndarray:
        if self.kind == "positions" or world_rot is None:
            d_rest = np.diff(self.rest_pos, axis=0)
            d_now = np.diff(world_pos[self.idx], axis=0)
            ok = np.isfinite(d_now).all(axis=1) & (np.linalg.norm(d_now, axis=1) > 1e-12)
            d_now = np.where(ok[:, None], d_now, d_rest)
            delta = quat.between(d_rest, d_now)
            return cumulative_rotations(delta[None], self.basis)[0]
        chain_rotations_kernel(world_rot, self._bone_joints, self._rest_conj, self._basis_q, self._out)
        return self._out  # valid until the next call: the library copies it in


class LiveLibrary:
    """Live tracks: the newest frames of each live source chain, in one buffer with a region of
    ``capacity`` frames per track, so the sampling kernel reads them in place every tick.

    A region is a sliding window: when it is full its older half is dropped (one copy every
    ``capacity / 2`` frames), so a session of any length holds at most ``capacity`` frames per
    chain. Live sampling only ever needs the newest frames; what is kept for good is the take
    the recorder builds while recording (systems.takes)."""

    def __init__(self, node_counts: list[int], capacity: int = 512) -> None:
        self.nk = np.asarray(node_counts, np.int64)
        nt = len(self.nk)
        self.capacity = max(int(capacity), 4)
        self.count = np.zeros(nt, np.int64)
        self.dropped = 0
        self.param_start = np.concatenate([[0], np.cumsum(self.nk)[:-1]]).astype(np.int64)
        self.params_buf = np.zeros(int(np.sum(self.nk)))
        self.times = np.zeros(nt * self.capacity)
        self.rots = np.zeros((int(np.sum(self.nk)) * self.capacity, 4))
        self.rots[:, 3] = 1.0
        self.time_start = (np.arange(nt) * self.capacity).astype(np.int64)
        self.rot_start = (self.param_start * self.capacity).astype(np.int64)
        self._time_end = self.time_start + 1
        self._param_end = self.param_start + self.nk

    def set_params(self, k: int, params) -> None:
        a = self.param_start[k]
        self.params_buf[a:a + self.nk[k]] = params

    def append(self, k: int, t: float, q) -> bool:
        """Append frame (time t, rotations (K+1, 4)) to track k; refuses times that go back."""
        n = int(self.count[k])
        ts, rs, nk = self.time_start[k], self.rot_start[k], int(self.nk[k])
        if n and t <= self.times[ts + n - 1]:
            return False
        if n >= self.capacity:
            keep = self.capacity // 2
            self.times[ts:ts + keep] = self.times[ts + n - keep:ts + n]
            self.rots[rs:rs + keep * nk] = self.rots[rs + (n - keep) * nk:rs + n * nk]
            self.dropped += n - keep
            n = keep
        self.times[ts + n] = t
        self.rots[rs + n * nk:rs + (n + 1) * nk] = q
        self.count[k] = n + 1
        self._time_end[k] = ts + n + 1
        return True

    def shift(self, seconds: float) -> None:
        """Move every stored frame's time by ``seconds`` (the source's clock re-anchored)."""
        self.times += seconds

    def sample(self, k: int, t: float):
        """Track k's rotations (K+1, 4) at time ``t``: between the two frames that bracket it,
        slerped in time as the sampling kernel does (held at the ends), or None before its
        first frame. What the recorder keeps of a tick, so a take from a sparse stream is as
        smooth as the stream."""
        n = int(self.count[k])
        if n == 0:
            return None
        ts, rs, nk = int(self.time_start[k]), int(self.rot_start[k]), int(self.nk[k])
        times = self.times[ts:ts + n]
        if n == 1 or t <= times[0]:
            return self.rots[rs:rs + nk].copy()
        if t >= times[-1]:
            return self.rots[rs + (n - 1) * nk:rs + n * nk].copy()
        f = int(np.searchsorted(times, t, side="right")) - 1
        span = times[f + 1] - times[f]
        alpha = 0.0 if span <= 0.0 else (t - times[f]) / span
        a = self.rots[rs + f * nk:rs + (f + 1) * nk]
        b = self.rots[rs + (f + 1) * nk:rs + (f + 2) * nk]
        return quat.slerp(a, b, alpha)

    def newest(self, k: int):
        """(time, rotations (K+1, 4) view) of track k's newest frame, or None before the first."""
        n = int(self.count[k])
        if n == 0:
            return None
        r = self.rot_start[k] + (n - 1) * self.nk[k]
        return float(self.times[self.time_start[k] + n - 1]), self.rots[r:r + self.nk[k]]

    @property
    def arrays(self):
        """(times, time_start, time_end, params, param_start, param_end, rots, rot_start): the
        layout of ``retarget.chains.TrackPack.arrays``."""
        return (self.times, self.time_start, self._time_end, self.params_buf, self.param_start,
                self._param_end, self.rots, self.rot_start)

    def sample_into(self, rows: "LiveRows", clock, out) -> None:
        """Right-multiply the live rows' animation rotations at ``clock`` (T,) onto ``out``
        (T, J, 4). Rows of a track with no frame yet are skipped (they hold the identity)."""
        if len(rows) and self.count.min() == 0:
            rows = rows.subset(self.count[rows.track] > 0)  # allocates only until every chain has a frame
        if len(rows):
            sample_bindings_kernel(clock, rows.joint, rows.track, rows.u0, rows.u1, rows.frame, rows.time_offset,
                                   *self.arrays, out)


class LiveRows:
    """Binding rows (components.binding layout) as the contiguous columns the sampling kernel
    takes, made once when a link is bound."""

    def __init__(self, rows) -> None:
        self.rows = rows
        self.joint = np.ascontiguousarray(rows["joint"])
        self.track = np.ascontiguousarray(rows["track"])
        self.u0 = np.ascontiguousarray(rows["u0"])
        self.u1 = np.ascontiguousarray(rows["u1"])
        self.frame = np.ascontiguousarray(rows["frame"])
        self.time_offset = np.ascontiguousarray(rows["time_offset"])

    def subset(self, mask) -> "LiveRows":
        return LiveRows(self.rows[mask])

    def __len__(self) -> int:
        return len(self.rows)


def source_world_pose(skeleton, frame):
    """World positions and rotations of a source frame (rotations, or positions only)."""
    if frame.rotations is not None:
        return forward_kinematics(skeleton, None, frame.rotations,
                                  frame.translations if frame.translations is not None else None)
    return np.asarray(frame.positions, np.float64), None
