"""Linear blend skinning (four influences): of a Skin by a world pose (its own layout), and the
compact runtime layout the World keeps (:class:`CompactSkin`, what the skin system poses)."""
from __future__ import annotations

import os
import weakref
from dataclasses import dataclass

import numpy as np

from animesh.engine.jit import use_parallel
from animesh.systems.fk import skin_matrices
from animesh.systems.kernels.skinning import (
    BLOCK,
    WEIGHT_SCALE,
    lbs4_kernel,
    lbs4_parallel_kernel,
    lbs_rows_kernel,
    lbs_rows_parallel_kernel,
    lbs_runs_kernel,
    lbs_runs_parallel_kernel,
)

_last_checked: tuple = (None, -1)


def _max_joint(joints) -> int:
    """Largest joint index of a skin, remembered for the array last seen: a skin's joints do
    not change from tick to tick, and the scan costs a third of the skinning itself."""
    global _last_checked
    ref, top = _last_checked
    if ref is not None and ref() is joints and not joints.flags.writeable:
        return top
    top = int(joints.max()) if joints.size else -1
    if not joints.flags.writeable:
        _last_checked = (weakref.ref(joints), top)
    return top


def lbs4(rest_v, rest_n, joints, weights, mats, out_v=None, out_n=None):
    """rest_v, rest_n (V, 3) float32; joints (V, 4) uint16; weights (V, 4) float32;
    mats (J, 3, 4) float32 → (out_v, out_n) (V, 3) float32. Parallel only above the jit
    policy's threshold, where it pays."""
    if out_v is None:
        out_v = np.empty_like(rest_v)
    if out_n is None:
        out_n = np.empty_like(rest_n)
    top = _max_joint(joints)
    if top >= len(mats):
        raise ValueError(f"skin references joint {top} but the pose has {len(mats)}")
    fn = lbs4_parallel_kernel if use_parallel(len(rest_v)) else lbs4_kernel
    fn(rest_v, rest_n, joints, weights, mats, out_v, out_n)
    return out_v, out_n


def skin_vertices(skin, world_pos, world_rot):
    """Pose ``skin`` (components.skin.Skin) in place by a world pose; returns (vertices, normals)."""
    mats = skin_matrices(world_pos, world_rot, skin.inverse_bind)
    return lbs4(skin.rest_vertices, skin.rest_normals, skin.joints, skin.weights, mats, skin.vertices, skin.normals)


@dataclass(frozen=True)
class SkinRuns:
    """How the rows of a compact skin group: run_start (R + 1,) int64 row offsets of the runs
    (rows sharing their four joints); run_joints (R, 4) int32; chunk_start (C + 1,) int64 run
    offsets of C chunks of about equal vertex count (the unit of parallel work); scratch
    (C, 6 BLOCK) float32, the kernel's per-chunk buffer (made once, so a tick allocates none)."""

    run_start: np.ndarray
    run_joints: np.ndarray
    chunk_start: np.ndarray
    scratch: np.ndarray
    grouped: bool = True  # False: runs too short to pay, rows kept in mesh order (lbs_rows_kernel)

    @property
    def run_count(self) -> int:
        return len(self.run_joints)

    @property
    def kernel_name(self) -> str:
        """The serial kernel (engine.jit name) that skins this layout."""
        return "lbs_runs_kernel" if self.grouped else "lbs_rows_kernel"


@dataclass(frozen=True)
class CompactSkin:
    """A Skin in the World's runtime layout, rows in skinning order (grouped into runs, see
    systems.kernels.skinning): rest (V, 6) float32 position and normal; weights (V, 4) uint8
    summing to 255; joints (V, 4) uint16 (each row's influences in canonical order); mesh_index
    (V,) int32, the mesh vertex each row is; runs (:class:`SkinRuns`)."""

    rest: np.ndarray
    weights: np.ndarray
    joints: np.ndarray
    mesh_index: np.ndarray
    runs: SkinRuns

    @property
    def bytes_per_vertex(self) -> int:
        """What one skinning pass reads and writes per vertex: rest 24, weights 4, output 24,
        and the mesh index (4) of a grouped layout or the joints (8) of an ungrouped one."""
        return 24 + 4 + 24 + (4 if self.runs.grouped else 8)

    @property
    def vertex_count(self) -> int:
        return len(self.rest)


RUN_PIECE = 2048  # a longer run is cut, so chunks can balance
# Fewer vertices than this per joint group on average and the runs kernel's per-run cost loses
# to one vertex at a time (random joints: 16 against 80 Mv/s for 50k vertices).
MIN_MEAN_RUN = 8

# The vectorised serial kernel skins 50k vertices in about 0.28 ms on the 2-core development
# machine; the parallel twin's best was 0.23 ms (1.2x), and while other processes held the
# cores its median was 13 ms (the OpenMP team waits for a descheduled thread). Parallel pays
# only for much larger meshes. (animesh bench --only core prints both.)
RUNS_PARALLEL_THRESHOLD = int(os.environ.get("ANIMESH_SKIN_PARALLEL_THRESHOLD", str(1 << 17)))


def quantize_weights(weights) -> np.ndarray:
    """(V, 4) float weights → (V, 4) uint8 summing to exactly 255 per row (largest remainder;
    a row of zeros stays zeros). Each weight is within 1/255 of its normalised value."""
    w = np.asarray(weights, np.float64)
    total = w.sum(axis=1, keepdims=True)
    w = np.divide(w, total, out=np.zeros_like(w), where=total > 0) * WEIGHT_SCALE
    q = np.floor(w)
    short = (WEIGHT_SCALE - q.sum(axis=1)).astype(np.int64)
    short[total[:, 0] <= 0] = 0
    # Hand the missing units to the largest remainders, one each (at most 3 per row).
    order = np.argsort(-(w - q), axis=1, kind="stable")
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(4)[None].repeat(len(w), 0), axis=1)
    q += rank < short[:, None]
    return q.astype(np.uint8)


def compact_skin(joints, weights, rest_vertices, rest_normals, chunks: int = 16,
                 group: bool | None = None) -> CompactSkin:
    """The runtime layout of a skin: joints (V, 4) int, weights (V, 4) float, rest_vertices and
    rest_normals (V, 3). Influences of zero weight point at joint 0 and each row's four are
    sorted by joint, so vertices with the same joints share a run whatever order their file
    listed them in; rows are stably sorted by those joints (mesh order inside a run).
    ``group`` None: grouped when the vertices average at least MIN_MEAN_RUN per joint group;
    True or False forces it."""
    w8 = quantize_weights(weights)
    j = np.where(w8 > 0, np.asarray(joints, np.int64), 0)
    inner = np.argsort(j, axis=1, kind="stable")
    j = np.take_along_axis(j, inner, axis=1)
    w8 = np.take_along_axis(w8, inner, axis=1)
    v = len(j)
    if group is None:
        groups = len(np.unique(j, axis=0)) if v else 0
        group = not (groups and v / groups < MIN_MEAN_RUN)
    if not group:
        # Too few vertices per joint group for runs to pay: mesh order, one vertex at a time.
        rest = np.concatenate([np.asarray(rest_vertices, np.float32), np.asarray(rest_normals, np.float32)], axis=1)
        runs = SkinRuns(_frozen(np.array([0, v], np.int64)), _frozen(np.zeros((0, 4), np.int32)),
                        _frozen(np.array([0, 0], np.int64)), np.zeros((1, 6 * BLOCK), np.float32), grouped=False)
        return CompactSkin(rest=_frozen(rest), weights=_frozen(w8), joints=_frozen(j.astype(np.uint16)),
                           mesh_index=_frozen(np.arange(v, dtype=np.int32)), runs=runs)
    order = np.lexsort(j.T[::-1]) if v else np.zeros(0, np.int64)
    js = j[order]
    heads = np.r_[0, np.nonzero(np.any(js[1:] != js[:-1], axis=1))[0] + 1] if v else np.zeros(0, np.int64)
    ends = np.r_[heads[1:], v] if v else heads
    # Cut long runs so every chunk can get about the same number of vertices.
    pieces = [np.arange(h, e, RUN_PIECE) for h, e in zip(heads, ends)]
    starts = np.concatenate(pieces).astype(np.int64) if pieces else np.zeros(0, np.int64)
    run_start = np.r_[starts, v].astype(np.int64)
    run_joints = js[starts].astype(np.int32).reshape(-1, 4)
    n_chunks = max(1, min(int(chunks), len(starts)))
    chunk_start = np.searchsorted(run_start, np.linspace(0, v, n_chunks + 1), side="left").astype(np.int64)
    chunk_start[0], chunk_start[-1] = 0, len(starts)
    chunk_start = np.unique(chunk_start)
    rest = np.concatenate([np.asarray(rest_vertices, np.float32), np.asarray(rest_normals, np.float32)], axis=1)
    runs = SkinRuns(_frozen(run_start), _frozen(run_joints), _frozen(chunk_start),
                    np.zeros((max(len(chunk_start) - 1, 1), 6 * BLOCK), np.float32))
    return CompactSkin(rest=_frozen(rest[order]), weights=_frozen(w8[order]),
                       joints=_frozen(j[order].astype(np.uint16)), mesh_index=_frozen(order.astype(np.int32)),
                       runs=runs)


def _frozen(a) -> np.ndarray:
    """A read-only contiguous copy: the layout is checked once and never written (and numba
    types read-only arrays apart, so every caller passes the same kind)."""
    a = np.array(a, copy=True, order="C")
    a.setflags(write=False)
    return a


def compact_layout(skin) -> CompactSkin:
    """The compact layout of a components.skin.Skin, made once per Skin and kept on it (a Skin
    never changes in place: an edit makes a new one), so storing a character again after an
    edit of its motion costs no re-sort."""
    layout = skin.__dict__.get("_compact_layout")
    if layout is None:
        layout = compact_skin(skin.joints, skin.weights, skin.rest_vertices, skin.rest_normals)
        skin.__dict__["_compact_layout"] = layout
    return layout


def lbs_compact(layout: CompactSkin, mats, out=None, parallel: bool | None = None):
    """Skin the compact layout by mats (J, 3, 4) float32 → out (V, 6) float32 in mesh order
    (position, unit normal). Parallel above ``RUNS_PARALLEL_THRESHOLD`` vertices unless told."""
    mats = np.ascontiguousarray(mats, np.float32)
    runs = layout.runs
    top = int(layout.joints.max()) if layout.vertex_count else -1
    if top >= len(mats):
        raise ValueError(f"skin references joint {top} but the pose has {len(mats)}")
    if out is None:
        out = np.empty((layout.vertex_count, 6), np.float32)
    if parallel is None:
        parallel = use_parallel(layout.vertex_count, RUNS_PARALLEL_THRESHOLD)
    skin_compact(layout.rest, layout.weights, layout.joints, layout.mesh_index, runs, mats, out, parallel)
    return out


def skin_compact(rest, weights, joints, mesh_index, runs: SkinRuns, mats, out, parallel: bool) -> None:
    """The kernel call for the compact layout's columns (what the skin system runs on the
    World's vertices table): the runs kernel or, for an ungrouped layout, the rows kernel."""
    if runs.grouped:
        fn = lbs_runs_parallel_kernel if parallel else lbs_runs_kernel
        fn(rest, weights, mesh_index, runs.run_start, runs.run_joints, runs.chunk_start, mats, out, runs.scratch)
    else:
        fn = lbs_rows_parallel_kernel if parallel else lbs_rows_kernel
        fn(rest, weights, joints, mats, out)
