"""Kernels of sketch modeling (systems.modeling): the sparse solves and per-point loops that
turn a stroke into a part within the modeling budget (DESIGN §6: < 100 ms for 200 points).

- ``permuted_upper``, ``ldl_symbolic`` / ``ldl_numeric`` / ``ldl_solve``: LDLᵀ of a sparse symmetric positive
  definite matrix, the up-looking algorithm of QDLDL (Stellato et al.) on its upper triangle in
  CSC. The planar meshes' Laplacians factor with a few tens of thousands of nonzeros under a
  reverse Cuthill–McKee ordering; SuperLU spends most of its time around that (ordering,
  supernodes, the general LU's bookkeeping). No pivoting: the matrices are SPD.
- ``nearest_on_sides``: the distance from points to a polygon given candidate sides.
- ``best_triangle``: the candidate triangle holding each query, and its barycentrics.
- ``union_ball_height``: the height of the union of balls over points.
- ``segment_min_distances``: each point's distance to each joint's nearest bone segment it
  sees (the skin weights' first step).
- ``grid_build`` / ``grid_knn`` (through :class:`Grid`): k nearest points in the plane by a
  uniform grid, three to four times faster than scipy's k-d tree (build and query) on the
  few thousand points of a part, with the same neighbours.

Twins: ``systems.reference.permuted_upper``, ``ldl`` / ``ldl_solve``, ``nearest_on_sides``, ``best_triangle``,
``union_ball_height``, ``knn``, ``segment_min_distances``.
"""
from __future__ import annotations

import numpy as np

from animesh.engine.jit import njit, register_warmup


@njit
def permuted_upper(n, indptr, indices, data, rank, ap, ai, ax):
    """The upper triangle of P·A·Pᵀ in CSC (ap (n+1,), ai, ax: as long as data) from A in CSR
    (indptr, indices, data), P taking row i to rank[i]; duplicates are kept (the factor adds
    them). Returns the number of entries written."""
    for c in range(n + 1):
        ap[c] = 0
    for i in range(n):
        for p in range(indptr[i], indptr[i + 1]):
            r, c = rank[i], rank[indices[p]]
            if r <= c:
                ap[c + 1] += 1
    for c in range(n):
        ap[c + 1] += ap[c]
    fill = ap[:n].copy()
    for i in range(n):
        for p in range(indptr[i], indptr[i + 1]):
            r, c = rank[i], rank[indices[p]]
            if r <= c:
                ai[fill[c]] = r
                ax[fill[c]] = data[p]
                fill[c] += 1
    return ap[n]


@njit
def ldl_symbolic(n, ap, ai, parent, counts):
    """Elimination tree and column counts of L for the upper triangle (CSC: ap (n+1,), ai (nnz,)
    int64, rows ≤ column, sorted or not) of an n × n matrix. Fills parent (n,) int64 (-1 for a
    root) and counts (n,) int64 (nonzeros below the diagonal of each column of L); returns
    their sum, or -1 if an entry lies below the diagonal."""
    work = np.empty(n, np.int64)
    for i in range(n):
        parent[i] = -1
        counts[i] = 0
    for j in range(n):
        work[j] = j
        for p in range(ap[j], ap[j + 1]):
            i = ai[p]
            if i > j:
                return -1
            while work[i] != j:
                if parent[i] == -1:
                    parent[i] = j
                counts[i] += 1
                work[i] = j
                i = parent[i]
    total = 0
    for i in range(n):
        total += counts[i]
    return total


@njit
def ldl_numeric(n, ap, ai, ax, parent, lp, li, lx, d):
    """L (unit lower triangular, CSC lp (n+1,) given from the column counts, li/lx filled here,
    rows ascending in each column) and D (n,) with A = L·D·Lᵀ, from the upper triangle of A (ap,
    ai, ax) and its elimination tree ``parent``. Returns the number of positive pivots: n for a
    positive definite matrix (the factor is meaningless otherwise)."""
    marked = np.zeros(n, np.bool_)
    y = np.zeros(n)
    pattern = np.empty(n, np.int64)
    stack = np.empty(n, np.int64)
    fill = np.empty(n, np.int64)
    for i in range(n):
        fill[i] = lp[i]
    positive = 0
    for k in range(n):
        # the pattern of row k of L: the etree paths from the column's rows up to k, in topological order
        d[k] = 0.0
        top = 0
        for p in range(ap[k], ap[k + 1]):
            i = ai[p]
            if i == k:
                d[k] += ax[p]
                continue
            y[i] += ax[p]
            if marked[i]:
                continue
            depth = 0
            while i != -1 and i < k and not marked[i]:
                marked[i] = True
                stack[depth] = i
                depth += 1
                i = parent[i]
            while depth > 0:
                depth -= 1
                pattern[top] = stack[depth]
                top += 1
        # the sparse triangular solve for row k, columns in topological order
        for t in range(top - 1, -1, -1):
            c = pattern[t]
            yc = y[c]
            for q in range(lp[c], fill[c]):
                y[li[q]] -= lx[q] * yc
            lkc = yc / d[c]
            li[fill[c]] = k
            lx[fill[c]] = lkc
            fill[c] += 1
            d[k] -= yc * lkc
            y[c] = 0.0
            marked[c] = False
        if d[k] > 0.0:
            positive += 1
    return positive


@njit
def ldl_solve(lp, li, lx, d, b, x):
    """x (n,) = (L·D·Lᵀ)⁻¹ b (n,) from the factor of :func:`ldl_numeric` (x may be b)."""
    n = len(d)
    for i in range(n):
        x[i] = b[i]
    for i in range(n):
        xi = x[i]
        for q in range(lp[i], lp[i + 1]):
            x[li[q]] -= lx[q] * xi
    for i in range(n):
        x[i] /= d[i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for q in range(lp[i], lp[i + 1]):
            s -= lx[q] * x[li[q]]
        x[i] = s


@njit
def nearest_on_sides(points, a, ab, ab2, sides, dist, nearest):
    """For each point (N, 2) the nearest point on its candidate sides (N, C) int64 of a polygon
    (side s from a[s] along ab[s], squared length ab2[s]): dist (N,) and nearest (N, 2). The
    first of equally near candidates wins."""
    for n in range(points.shape[0]):
        px, py = points[n, 0], points[n, 1]
        best = np.inf
        bx = by = 0.0
        for c in range(sides.shape[1]):
            s = sides[n, c]
            ax, ay, ux, uy = a[s, 0], a[s, 1], ab[s, 0], ab[s, 1]
            t = ((px - ax) * ux + (py - ay) * uy) / ab2[s]
            t = min(max(t, 0.0), 1.0)
            qx, qy = ax + t * ux, ay + t * uy
            d2 = (px - qx) * (px - qx) + (py - qy) * (py - qy)
            if d2 < best:
                best, bx, by = d2, qx, qy
        dist[n] = np.sqrt(best)
        nearest[n, 0], nearest[n, 1] = bx, by


@njit
def best_triangle(points, triangles, queries, cand, tri, bary):
    """Among each query's (N, 2) candidate triangles cand (N, C) int64 of a planar mesh
    (points (P, 2), triangles (T, 3)), the one whose smallest barycentric coordinate is largest
    (the first on a tie): tri (N,) and its barycentrics bary (N, 3); returns how many queries
    lie outside all their candidates."""
    outside = 0
    for n in range(queries.shape[0]):
        qx, qy = queries[n, 0], queries[n, 1]
        best = -np.inf
        for c in range(cand.shape[1]):
            t = cand[n, c]
            i, j, k = triangles[t, 0], triangles[t, 1], triangles[t, 2]
            ax, ay = points[i, 0], points[i, 1]
            v0x, v0y = points[j, 0] - ax, points[j, 1] - ay
            v1x, v1y = points[k, 0] - ax, points[k, 1] - ay
            v2x, v2y = qx - ax, qy - ay
            den = v0x * v1y - v0y * v1x
            if not abs(den) > 1e-300:
                den = 1e-300
            l1 = (v2x * v1y - v2y * v1x) / den
            l2 = (v0x * v2y - v0y * v2x) / den
            l0 = 1.0 - l1 - l2
            low = min(l0, min(l1, l2))
            if low > best:
                best = low
                tri[n] = t
                bary[n, 0], bary[n, 1], bary[n, 2] = l0, l1, l2
        if best < 0.0:
            outside += 1
    return outside


@njit
def union_ball_height(points, centres, radius, out):
    """out (N,) = sqrt(max(0, max over every ball of radius² − |point − centre|²)) for points
    (N, 2), centres (K, 2), radius (K,): the height of the union of the balls."""
    for n in range(points.shape[0]):
        px, py = points[n, 0], points[n, 1]
        best = -np.inf
        for b in range(centres.shape[0]):
            dx, dy = px - centres[b, 0], py - centres[b, 1]
            h2 = radius[b] * radius[b] - (dx * dx + dy * dy)
            if h2 > best:
                best = h2
        out[n] = np.sqrt(max(best, 0.0))


@njit
def segment_min_distances(points, start, end, seg_joint, allowed, soft, per_joint):
    """per_joint (V, J), filled with inf by the caller, lowered to each joint's smallest
    sqrt(d² + soft²) over its segments s (start (S, 3) → end (S, 3), joint seg_joint (S,),
    soft (S,)) that the point sees (allowed (V, S) bool), d the distance from the point (V, 3)
    to the segment."""
    for s in range(start.shape[0]):
        ax, ay, az = start[s, 0], start[s, 1], start[s, 2]
        ux, uy, uz = end[s, 0] - ax, end[s, 1] - ay, end[s, 2] - az
        denom = ux * ux + uy * uy + uz * uz
        j = seg_joint[s]
        soft2 = soft[s] * soft[s]
        for v in range(points.shape[0]):
            if not allowed[v, s]:
                continue
            px, py, pz = points[v, 0] - ax, points[v, 1] - ay, points[v, 2] - az
            t = 0.0
            if denom > 0.0:
                t = min(max((px * ux + py * uy + pz * uz) / denom, 0.0), 1.0)
            qx, qy, qz = px - t * ux, py - t * uy, pz - t * uz
            d = np.sqrt(qx * qx + qy * qy + qz * qz)
            d = np.sqrt(d * d + soft2)
            if d < per_joint[v, j]:
                per_joint[v, j] = d


def _warm_ldl() -> None:
    one = np.zeros(1, np.int64)
    permuted_upper(1, np.array([0, 1], np.int64), one, np.ones(1), one, np.empty(2, np.int64), np.empty(1, np.int64),
                   np.empty(1))
    ap = np.array([0, 1, 3], np.int64)
    ai = np.array([0, 0, 1], np.int64)
    ax = np.array([2.0, -1.0, 2.0])
    parent, counts = np.empty(2, np.int64), np.empty(2, np.int64)
    nnz = ldl_symbolic(2, ap, ai, parent, counts)
    lp = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    li, lx, d = np.empty(nnz, np.int64), np.empty(nnz), np.empty(2)
    ldl_numeric(2, ap, ai, ax, parent, lp, li, lx, d)
    x = np.empty(2)
    ldl_solve(lp, li, lx, d, np.ones(2), x)


def _warm_points() -> None:
    p = np.zeros((1, 2))
    one = np.zeros((1, 1), np.int64)
    nearest_on_sides(p, np.zeros((1, 2)), np.ones((1, 2)), np.ones(1), one, np.empty(1), np.empty((1, 2)))
    best_triangle(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.array([[0, 1, 2]], np.int64), p, one,
                  np.empty(1, np.int64), np.empty((1, 3)))
    union_ball_height(p, np.zeros((1, 2)), np.ones(1), np.empty(1))
    segment_min_distances(np.zeros((1, 3)), np.zeros((1, 3)), np.ones((1, 3)), np.zeros(1, np.int64),
                          np.ones((1, 1), np.bool_), np.zeros(1), np.full((1, 1), np.inf))


register_warmup("ldl", _warm_ldl)
register_warmup("modeling_points", _warm_points)


@njit
def grid_build(ref, per_cell, origin, shape, start, order):
    """A uniform grid over the points ref (N, 2) for :func:`grid_knn`: about ``per_cell`` points
    a cell of its bounding box. Fills origin (2,) and shape (2,) int64 (cells along x, y), start
    (cells + 1,) int64 (start must hold N + 2) and order (N,) int64 (the points by cell,
    in index order within one); returns the cell's side."""
    n = ref.shape[0]
    lo_x = hi_x = ref[0, 0]
    lo_y = hi_y = ref[0, 1]
    for i in range(n):
        lo_x, hi_x = min(lo_x, ref[i, 0]), max(hi_x, ref[i, 0])
        lo_y, hi_y = min(lo_y, ref[i, 1]), max(hi_y, ref[i, 1])
    span = max(hi_x - lo_x, hi_y - lo_y, 1e-300)
    area = max((hi_x - lo_x) * (hi_y - lo_y), span * span * 1e-6)
    side = max(np.sqrt(area * per_cell / n), span * 1e-6)
    nx = min(int((hi_x - lo_x) / side) + 1, n + 1)
    ny = min(int((hi_y - lo_y) / side) + 1, max((n + 1) // nx, 1))
    side = max(side, (hi_x - lo_x) / nx * (1.0 + 1e-12), (hi_y - lo_y) / ny * (1.0 + 1e-12))
    origin[0], origin[1] = lo_x, lo_y
    shape[0], shape[1] = nx, ny
    cells = nx * ny
    for c in range(cells + 1):
        start[c] = 0
    cell_of = np.empty(n, np.int64)
    for i in range(n):
        cx = min(int((ref[i, 0] - lo_x) / side), nx - 1)
        cy = min(int((ref[i, 1] - lo_y) / side), ny - 1)
        cell_of[i] = cy * nx + cx
        start[cell_of[i] + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    fill = start[:cells].copy()
    for i in range(n):
        order[fill[cell_of[i]]] = i
        fill[cell_of[i]] += 1
    return side


@njit
def _take_cell(ref, start, order, c, qx, qy, best_d, best_i, found):
    """Offer the points of grid cell c to the query's k best (squared distances best_d, ascending,
    the lower index first on a tie); returns how many are held."""
    k = len(best_d)
    for s in range(start[c], start[c + 1]):
        i = order[s]
        dx, dy = qx - ref[i, 0], qy - ref[i, 1]
        d2 = dx * dx + dy * dy
        if found == k and (d2 > best_d[k - 1] or (d2 == best_d[k - 1] and i > best_i[k - 1])):
            continue
        j = found if found < k else k - 1
        while j > 0 and (best_d[j - 1] > d2 or (best_d[j - 1] == d2 and best_i[j - 1] > i)):
            best_d[j] = best_d[j - 1]
            best_i[j] = best_i[j - 1]
            j -= 1
        best_d[j] = d2
        best_i[j] = i
        if found < k:
            found += 1
    return found


@njit
def grid_knn(ref, origin, shape, side, start, order, queries, dist, idx):
    """The k = idx.shape[1] (≤ N) points of ref (N, 2) nearest each query (M, 2), nearest
    first (the lower index first at equal distance), through the grid of :func:`grid_build`:
    idx (M, k) int64 and dist (M, k) float64 Euclidean."""
    k = idx.shape[1]
    nx, ny = shape[0], shape[1]
    best_d = np.empty(k)
    best_i = np.empty(k, np.int64)
    big = float(1 << 61)
    for m in range(queries.shape[0]):
        qx, qy = queries[m, 0], queries[m, 1]
        fx = min(max((qx - origin[0]) / side, -big), big)
        fy = min(max((qy - origin[1]) / side, -big), big)
        cx, cy = int(np.floor(fx)), int(np.floor(fy))
        # rings of cells (Chebyshev distance r) round the query's cell, which may lie outside
        # the grid: from the first ring that meets the grid to the one holding its far corner
        near = max(max(-cx, cx - (nx - 1)), max(-cy, cy - (ny - 1)))
        r = max(near, 0)
        far = max(max(abs(cx), abs(cx - (nx - 1))), max(abs(cy), abs(cy - (ny - 1))))
        found = 0
        while r <= far:
            if found == k and r >= 1 and best_d[k - 1] < ((r - 1) * side) ** 2:
                break                     # every cell from ring r on is at least (r − 1)·side away
            for gy in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
                if gy == cy - r or gy == cy + r:
                    for gx in range(max(cx - r, 0), min(cx + r, nx - 1) + 1):
                        found = _take_cell(ref, start, order, gy * nx + gx, qx, qy, best_d, best_i, found)
                else:
                    if 0 <= cx - r < nx:
                        found = _take_cell(ref, start, order, gy * nx + cx - r, qx, qy, best_d, best_i, found)
                    if 0 <= cx + r < nx:
                        found = _take_cell(ref, start, order, gy * nx + cx + r, qx, qy, best_d, best_i, found)
            r += 1
        for j in range(k):
            dist[m, j] = np.sqrt(best_d[j])
            idx[m, j] = best_i[j]


class Grid:
    """A uniform grid over points (N, 2) float64 answering k-nearest queries (:func:`grid_knn`),
    in place of a k-d tree for the modeling's small 2D point sets."""

    def __init__(self, points: np.ndarray, per_cell: float = 2.0):
        self.points = np.ascontiguousarray(points, np.float64).reshape(-1, 2)
        n = len(self.points)
        if n == 0:
            raise ValueError("a grid needs at least one point")
        self.origin, self.shape = np.empty(2), np.empty(2, np.int64)
        self.start, self.order = np.empty(n + 2, np.int64), np.empty(n, np.int64)
        self.side = grid_build(self.points, float(per_cell), self.origin, self.shape, self.start, self.order)

    def query(self, queries: np.ndarray, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """(distances (M, k) float64, indices (M, k) int64) of the k ≤ N nearest points,
        nearest first."""
        q = np.ascontiguousarray(queries, np.float64).reshape(-1, 2)
        k = int(k)
        if not 1 <= k <= len(self.points):
            raise ValueError(f"k = {k} outside 1..{len(self.points)}")
        dist, idx = np.empty((len(q), k)), np.empty((len(q), k), np.int64)
        grid_knn(self.points, self.origin, self.shape, self.side, self.start, self.order, q, dist, idx)
        return dist, idx


def _warm_grid() -> None:
    Grid(np.array([[0.0, 0.0], [1.0, 1.0]])).query(np.zeros((1, 2)), 2)


register_warmup("grid_knn", _warm_grid)
