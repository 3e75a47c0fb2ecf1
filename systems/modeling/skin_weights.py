"""Automatic smooth skin weights from the distance of each vertex to the skeleton's bones.

A bone parent→child moves with the parent's world transform (a joint's rotation orients every
bone that leaves it), so each bone segment votes for its *parent* joint. A leaf joint has no
outgoing bone; it gets a short segment continuing its incoming bone, so the mesh beyond the
last joint (a tube's tip) follows it.

Steps, all vectorised numpy and deterministic:
1. per vertex and joint, the distance to the nearest of the joint's segments the vertex may see
   (an optional per-vertex group restricts which segments, so an arm is not pulled by the arm
   lying next to it);
2. weights ∝ (d_min / d)^power, so the falloff is scale-free;
3. a few steps of Laplacian smoothing over the mesh edges, which removes the residual steps
   where two groups meet;
4. the four largest kept and renormalised.
"""
from __future__ import annotations

import numpy as np

from animesh.components.skeleton import Skeleton
from animesh.systems.kernels.modeling import segment_min_distances


def bone_segments(skeleton: Skeleton, tip_extension: float = 0.5
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segments of the rest pose: (start (S, 3) float64, end (S, 3) float64, joint (S,) int64,
    bone (S,) int64), one per bone (voting for the bone's parent joint; ``bone`` is the joint it
    ends at) and one per leaf joint that has a parent (``tip_extension`` times its incoming bone
    beyond it, voting for the leaf; ``bone`` is the leaf)."""
    pos, _ = skeleton.rest_world()
    a, b, j, k = [], [], [], []
    parent = skeleton.parent
    has_child = np.zeros(skeleton.joint_count, dtype=bool)
    has_child[parent[parent >= 0]] = True
    for i in range(skeleton.joint_count):
        p = int(parent[i])
        if p < 0:
            continue
        a.append(pos[p])
        b.append(pos[i])
        j.append(p)
        k.append(i)
        if not has_child[i]:
            a.append(pos[i])
            b.append(pos[i] + tip_extension * (pos[i] - pos[p]))
            j.append(i)
            k.append(i)
    return (np.array(a).reshape(-1, 3), np.array(b).reshape(-1, 3), np.array(j, dtype=np.int64),
            np.array(k, dtype=np.int64))


def segment_distances(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Euclidean distance (V, S) float64 from each point (V, 3) to each segment start→end (S, 3)."""
    p = np.asarray(points, dtype=np.float64)
    out = np.empty((len(p), len(start)))
    for s in range(len(start)):
        out[:, s] = _distance_to_segment(p, start[s], end[s])
    return out


def _distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    ap = p - a
    denom = float(ab @ ab)
    t = np.clip(ap @ ab / denom, 0.0, 1.0) if denom > 0.0 else np.zeros(len(p))
    q = ap - t[:, None] * ab
    return np.sqrt(np.einsum("ij,ij->i", q, q))


def distance_weights(points: np.ndarray, start: np.ndarray, end: np.ndarray, seg_joint: np.ndarray,
                     joint_count: int, allowed: np.ndarray | None = None, power: float = 4.0,
                     soft=0.0) -> np.ndarray:
    """Dense weights (V, J) float64, rows summing to 1, from the distances of ``points`` (V, 3)
    to the segments (S, 3)+(S, 3) of joints ``seg_joint`` (S,). ``allowed`` (V, S) bool masks the
    segments each point may see; every point must see at least one. ``soft`` (S,) or scalar,
    metres: each distance becomes sqrt(d² + soft²), which sets the width of the blend at a joint
    even where the mesh hugs the bone (a thin tentacle tip)."""
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    soft = np.ascontiguousarray(np.broadcast_to(np.asarray(soft, dtype=np.float64), (len(seg_joint),)))
    per_joint = np.full((len(p), joint_count), np.inf)
    sees = np.ones((len(p), len(seg_joint)), bool) if allowed is None else np.ascontiguousarray(allowed, bool)
    segment_min_distances(p, np.ascontiguousarray(start, np.float64).reshape(-1, 3),
                          np.ascontiguousarray(end, np.float64).reshape(-1, 3),
                          np.ascontiguousarray(seg_joint, np.int64), sees, soft, per_joint)
    dmin = per_joint.min(axis=1, keepdims=True)
    if not np.all(np.isfinite(dmin)):
        raise ValueError("a vertex sees no bone segment: check the skin-weight groups")
    # (dmin / d)^p is 1 for the nearest joint and well scaled even on a bone's axis.
    ratio = np.maximum(dmin, 1e-12) / np.maximum(per_joint, 1e-12)   # 0 where unseen (d = inf)
    w = ratio ** power
    return w / w.sum(axis=1, keepdims=True)


def vertex_adjacency(triangles: np.ndarray, vertex_count: int):
    """Row-normalised vertex adjacency (scipy CSR, V × V float64) over the mesh edges; an
    isolated vertex is its own neighbour."""
    from scipy import sparse

    tri = np.asarray(triangles, dtype=np.int32 if vertex_count < 2 ** 31 else np.int64)   # int32: a faster sort
    i = np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2], tri[:, 1], tri[:, 2], tri[:, 0]])
    j = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0], tri[:, 0], tri[:, 1], tri[:, 2]])
    a = sparse.csr_matrix((np.ones(len(i)), (i, j)), shape=(vertex_count, vertex_count))
    a.sum_duplicates()
    lonely = np.nonzero(np.diff(a.indptr) == 0)[0]
    if len(lonely):
        a = (a + sparse.csr_matrix((np.ones(len(lonely)), (lonely, lonely)), shape=a.shape)).tocsr()
        a.sum_duplicates()
    # an edge shared by two triangles counts once: each row's entries are 1 / its neighbour count
    count = np.diff(a.indptr)
    a.data = np.repeat(1.0 / count, count)
    return a


def smooth_weights(weights: np.ndarray, triangles: np.ndarray, iterations: int = 8, rate: float = 0.5,
                   mirror: np.ndarray | None = None) -> np.ndarray:
    """``iterations`` steps of W ← (1 − rate)·W + rate·(mean of the neighbours' W) over the mesh
    edges. weights (V, J) float64; returns (V, J) float64 with rows still summing to 1. With
    ``mirror`` (V,) int64 (see :func:`automatic_weights`) the rows of ``weights`` are the kept
    vertices' (K, J), in index order, and the steps run as if each vertex carried its mirror's."""
    w = np.asarray(weights, dtype=np.float64)
    if iterations <= 0:
        return w.copy()
    from scipy import sparse

    adjacency = vertex_adjacency(triangles, len(w) if mirror is None else len(mirror))
    if mirror is not None:
        adjacency = _folded(adjacency, np.asarray(mirror, np.int64))
    step = ((1.0 - rate) * sparse.identity(len(w), format="csr") + rate * adjacency).tocsr()
    for _ in range(int(iterations)):
        w = step @ w
    return w


def _folded(adjacency, mirror: np.ndarray):
    """The (K, K) operator on the kept vertices (mirror[i] == i) of a (V, V) one, each column
    of a vertex added onto its mirror's: what it does to weights that are equal on mirrored
    vertices."""
    from scipy import sparse
    keep = np.nonzero(mirror == np.arange(len(mirror)))[0]
    at = np.full(len(mirror), -1, np.int64)
    at[keep] = np.arange(len(keep))
    into = at[mirror]
    if np.any(into < 0):
        raise ValueError("a vertex mirrors one that is not kept (mirror[mirror] must be mirror)")
    fold = sparse.csr_matrix((np.ones(len(mirror)), (np.arange(len(mirror)), into)), shape=(len(mirror), len(keep)))
    return (adjacency[keep] @ fold).tocsr()


def top_influences(weights: np.ndarray, k: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Keep the ``k`` largest weights of each row of (V, J) and renormalise.
    Returns (joints (V, k) uint16 by decreasing weight, weights (V, k) float32 summing to 1).
    Ties break towards the lower joint index, so the result is deterministic."""
    w = np.asarray(weights, dtype=np.float64)
    v, j = w.shape
    if j < k:
        w = np.concatenate([w, np.zeros((v, k - j))], axis=1)
    # A stable sort on -w keeps equal weights in joint order.
    order = np.argsort(-w, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(w, order, axis=1)
    top = np.maximum(top, 0.0)
    total = top.sum(axis=1, keepdims=True)
    top = top / np.where(total > 0.0, total, 1.0)
    order = np.where(top > 0.0, order, order[:, :1])  # unused slots point at the main joint
    return order.astype(np.uint16), top.astype(np.float32)


def automatic_weights(vertices: np.ndarray, triangles: np.ndarray, skeleton: Skeleton,
                      groups: np.ndarray | None = None, group_segments: np.ndarray | None = None,
                      power: float = 4.0, iterations: int = 16, rate: float = 0.5,
                      tip_extension: float = 0.5, extra_segments=None,
                      soft: float | None = None, mirror: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Smooth four-influence weights for a mesh at the skeleton's rest pose.

    vertices (V, 3), triangles (T, 3); ``extra_segments`` (start (E, 3), end (E, 3), joint (E,))
    adds segments after :func:`bone_segments`' (e.g. a joint's share of a body with no bone
    inside it); groups (V,) int and group_segments (G, S + E) bool say which segments each group
    of vertices sees (give both or neither). ``soft`` (metres, see :func:`distance_weights`)
    defaults to 0.3 × the median bone length: one value for the whole mesh, so a long bone (the
    root's, into each appendage) still owns the skin around it. ``mirror`` (V,) int64, for a
    mesh symmetric about a plane that holds every segment (a sketched part's front and back):
    the vertex each vertex mirrors, its own index for the half kept (with the plane's own
    vertices); the weights are worked out on that half and copied to the other — the same
    figures for half the work. Returns (joints (V, 4) uint16, weights (V, 4) float32 summing
    to 1)."""
    start, end, seg_joint, seg_bone = bone_segments(skeleton, tip_extension)
    if soft is None:
        bones = np.linalg.norm(end - start, axis=1)[seg_joint != seg_bone]
        soft = 0.3 * float(np.median(bones)) if len(bones) else 0.0
    if extra_segments is not None:
        ea, eb, ej = extra_segments
        start = np.concatenate([start, np.asarray(ea, dtype=np.float64).reshape(-1, 3)])
        end = np.concatenate([end, np.asarray(eb, dtype=np.float64).reshape(-1, 3)])
        seg_joint = np.concatenate([seg_joint, np.asarray(ej, dtype=np.int64).ravel()])
    points = np.asarray(vertices, dtype=np.float64)
    if mirror is not None:
        mirror = np.asarray(mirror, dtype=np.int64)
        keep = np.nonzero(mirror == np.arange(len(mirror)))[0]
        points = points[keep]
        groups = None if groups is None else np.asarray(groups)[keep]
    allowed = None
    if groups is not None:
        allowed = np.asarray(group_segments, dtype=bool)[np.asarray(groups)]
    w = distance_weights(points, start, end, seg_joint, skeleton.joint_count, allowed, power, soft)
    w = smooth_weights(w, triangles, iterations, rate, mirror)
    joints, weights = top_influences(w, 4)
    if mirror is None:
        return joints, weights
    at = np.cumsum(mirror == np.arange(len(mirror))) - 1      # a kept vertex's row
    return joints[at[mirror]], weights[at[mirror]]
