"""Float64 numpy twins of the modeling kernels (systems.kernels.modeling), written for clarity,
not speed; re-exported by systems.reference."""
from __future__ import annotations

import numpy as np


def permuted_upper(a: np.ndarray, rank: np.ndarray) -> np.ndarray:
    """Twin of ``permuted_upper``: the dense upper triangle (n, n) of P·A·Pᵀ for a dense A
    (n, n), P taking row i to rank[i]."""
    a = np.asarray(a, np.float64)
    b = np.empty_like(a)
    b[np.ix_(rank, rank)] = a
    return np.triu(b)


def ldl(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Twin of ``ldl_symbolic`` + ``ldl_numeric``: the dense factor (L (n, n) unit lower
    triangular, D (n,)) with A = L·diag(D)·Lᵀ of a symmetric positive definite A (n, n), no
    pivoting."""
    a = np.array(a, np.float64)
    n = len(a)
    lower, d = np.eye(n), np.zeros(n)
    for k in range(n):
        d[k] = a[k, k] - np.sum(lower[k, :k] ** 2 * d[:k])
        lower[k + 1:, k] = (a[k + 1:, k] - lower[k + 1:, :k] @ (lower[k, :k] * d[:k])) / d[k]
    return lower, d


def ldl_solve(lower: np.ndarray, d: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Twin of ``ldl_solve``: x (n,) with L·diag(D)·Lᵀ x = b, by two triangular solves."""
    y = np.linalg.solve(lower, np.asarray(b, np.float64))
    return np.linalg.solve(lower.T, y / d)


def nearest_on_sides(points, a, ab, ab2, sides) -> tuple[np.ndarray, np.ndarray]:
    """Twin of ``nearest_on_sides``: (distance (N,), nearest point (N, 2)) of points (N, 2) to
    their candidate sides (N, C) of a polygon (a (M, 2) starts, ab (M, 2) sides, ab2 (M,) their
    squared lengths); the first of equally near candidates wins."""
    p = np.asarray(points, np.float64)
    a_, ab_ = a[sides], ab[sides]
    t = np.einsum("nkj,nkj->nk", p[:, None] - a_, ab_) / ab2[sides]
    q = a_ + np.clip(t, 0.0, 1.0)[..., None] * ab_
    d2 = np.einsum("nkj,nkj->nk", p[:, None] - q, p[:, None] - q)
    best = np.argmin(d2, axis=1)
    rows = np.arange(len(p))
    return np.sqrt(d2[rows, best]), q[rows, best]


def best_triangle(points, triangles, queries, cand) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Twin of ``best_triangle``: among each query's candidate triangles (N, C) the one whose
    smallest barycentric coordinate is largest (the first on a tie): (triangle (N,),
    barycentrics (N, 3), outside (N,) bool: negative even there)."""
    a, b, c = (points[triangles[cand, i]] for i in range(3))
    v0, v1, v2 = b - a, c - a, queries[:, None] - a
    den = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    den = np.where(np.abs(den) > 1e-300, den, 1e-300)
    l1 = (v2[..., 0] * v1[..., 1] - v2[..., 1] * v1[..., 0]) / den
    l2 = (v0[..., 0] * v2[..., 1] - v0[..., 1] * v2[..., 0]) / den
    bary = np.stack([1.0 - l1 - l2, l1, l2], axis=-1)
    low = bary.min(axis=-1)
    best = np.argmax(low, axis=1)
    rows = np.arange(len(queries))
    return cand[rows, best], bary[rows, best], low[rows, best] < 0.0


def union_ball_height(points, centres, radius) -> np.ndarray:
    """Twin of ``union_ball_height``: (N,) sqrt(max(0, max over every ball of r² − |p − c|²))."""
    d2 = np.sum((np.asarray(points, np.float64)[:, None] - np.asarray(centres, np.float64)[None]) ** 2, axis=-1)
    return np.sqrt(np.maximum((np.asarray(radius, np.float64)[None] ** 2 - d2).max(axis=1), 0.0))


def knn(ref, queries, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Twin of ``grid_knn`` (through ``Grid``): (distances (M, k), indices (M, k)) of the k
    points of ref (N, 2) nearest each query (M, 2), nearest first, the lower index first at
    equal distance — by brute force."""
    ref, q = np.asarray(ref, np.float64), np.asarray(queries, np.float64)
    d2 = ((q[:, None, :] - ref[None, :, :]) ** 2).sum(axis=-1)
    idx = np.argsort(d2, axis=1, kind="stable")[:, :k]
    return np.sqrt(np.take_along_axis(d2, idx, axis=1)), idx


def segment_min_distances(points, start, end, seg_joint, joint_count: int, allowed, soft) -> np.ndarray:
    """Twin of ``segment_min_distances``: (V, J) each joint's smallest sqrt(d² + soft²) over
    its segments the point sees (allowed (V, S) bool), inf where it sees none."""
    p = np.asarray(points, np.float64)
    out = np.full((len(p), joint_count), np.inf)
    for s, j in enumerate(seg_joint):
        ab, ap = end[s] - start[s], p - start[s]
        denom = float(ab @ ab)
        t = np.clip(ap @ ab / denom, 0.0, 1.0) if denom > 0.0 else np.zeros(len(p))
        q = ap - t[:, None] * ab
        d = np.sqrt(np.sqrt(np.einsum("ij,ij->i", q, q)) ** 2 + soft[s] ** 2)
        out[:, j] = np.where(allowed[:, s], np.minimum(out[:, j], d), out[:, j])
    return out
