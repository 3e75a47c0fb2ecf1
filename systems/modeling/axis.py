"""The chordal axis of an outline and Teddy's pruning (Igarashi et al. 1999, §5.1; RigMesh §4.1).

The constrained Delaunay triangulation (CDT) of the outline, with no points added, has three
kinds of triangles: *terminal* (two sides on the outline: a tip), *sleeve* (one side: a piece of
a limb) and *junction* (none: where limbs meet). The chordal axis joins the midpoints of the
inner edges across each sleeve and, in a junction, its centroid to the midpoints of its edges.

Pruning (Teddy): from each terminal triangle the tip region grows across its inner edge while
every vertex of the region lies inside the circle whose diameter is that edge. Growth stops
(a) at an edge whose circle leaves a vertex out — the tip is significant, the axis ends at that
edge's midpoint; or (b) at a junction — the tip is an insignificant bump, its branch of the axis
is removed; or (c) where it meets the region grown from another tip — the whole outline is one
round blob, the axis is one point (the centre of the largest inscribed circle).

Each axis node is then moved up the distance to the outline onto the outline's medial ridge
(:func:`_recentre`), the chains are smoothed with junctions and ends held, and every node gets
its radius, the distance to the outline.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from animesh.systems.kernels.modeling import Grid, nearest_on_sides

SMOOTH_ITERATIONS = 8
RECENTRE_ITERATIONS = 8
CIRCLE_SLACK = 1e-9     # relative: a vertex on the circle counts as inside


@dataclass
class ChordalAxis:
    """nodes : (K, 2) float64 positions; edges : (E, 2) int64 node pairs (a tree);
    radius : (K,) float64 distance of each node to the outline; cdt : (T, 3) int64 the outline's
    constrained Delaunay triangles (vertex indices into the outline); kinds : (T,) int8, 1
    terminal, 2 sleeve, 3 junction (its count of inner edges); pruned : branches removed."""

    nodes: np.ndarray
    edges: np.ndarray
    radius: np.ndarray
    cdt: np.ndarray
    kinds: np.ndarray
    pruned: int = 0

    def degree(self) -> np.ndarray:
        return np.bincount(self.edges.ravel(), minlength=len(self.nodes)) if len(self.edges) else \
            np.zeros(len(self.nodes), np.int64)

    def length(self) -> float:
        if not len(self.edges):
            return 0.0
        return float(np.linalg.norm(self.nodes[self.edges[:, 0]] - self.nodes[self.edges[:, 1]], axis=1).sum())


class OutlineDistance:
    """Distance from points to a closed polygon (M, 2) and the nearest point on it.

    The nearest point lies on a side next to one of the nearest polygon vertices; for a
    uniformly resampled outline checking the sides of the few nearest vertices is exact."""

    def __init__(self, outline: np.ndarray, neighbours: int = 3):
        self.a = np.ascontiguousarray(outline, np.float64)
        self.b = np.roll(self.a, -1, axis=0)
        self.ab = self.b - self.a                                   # each side i→i+1, once
        self.ab2 = np.maximum(np.einsum("kj,kj->k", self.ab, self.ab), 1e-300)
        self.tree = Grid(self.a)
        self.k = min(neighbours, len(self.a))

    def __call__(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(D (N,) float64, nearest (N, 2) float64) for points (N, 2)."""
        p = np.asarray(points, np.float64).reshape(-1, 2)
        _, idx = self.tree.query(p, k=self.k)
        sides = np.concatenate([idx, (idx - 1) % len(self.a)], axis=1)   # sides i→i+1 and i-1→i
        dist, nearest = np.empty(len(p)), np.empty((len(p), 2))
        nearest_on_sides(np.ascontiguousarray(p), self.a, self.ab, self.ab2, sides.astype(np.int64), dist, nearest)
        return dist, nearest


def constrained_delaunay(outline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The CDT of a simple counter-clockwise polygon (M, 2), no points added: (triangles (T, 3)
    int64, neighbours (T, 3) int64: the triangle across the side opposite each corner, -1 on the
    outline)."""
    import triangle

    m = len(outline)
    seg = np.stack([np.arange(m), (np.arange(m) + 1) % m], axis=1)
    out = triangle.triangulate({"vertices": outline, "segments": seg}, "pnQ")
    if len(out["vertices"]) != m:
        raise ValueError("the outline's triangulation added points: the outline is not simple")
    return np.asarray(out["triangles"], np.int64), np.asarray(out["neighbors"], np.int64)


def _side(tri, k):
    """The two corners of triangle ``tri`` (3,) on the side opposite corner k."""
    return tri[(k + 1) % 3], tri[(k + 2) % 3]


def _prune(outline, tris, nbr, kinds):
    """Teddy's pruning. Returns (absorbed (T,) bool: triangles of tip regions, cut: set of
    (junction, side) whose branch is removed, blob: True when the whole outline was absorbed).

    Where a region stops at a significant tip the axis ends at that side's midpoint, which is
    where the triangle beyond starts its own piece of the axis. A junction that two pruned
    regions reach becomes the tip of their union and growth goes on from its third side (Teddy
    stops there; going on keeps a near-circular outline, whose Delaunay triangles are all
    ears and junctions, from leaving a tree of stubs)."""
    absorbed = np.zeros(len(tris), bool)
    cut = set()
    arrived: dict[int, list] = {}
    work = []
    for t0 in np.nonzero(kinds == 1)[0]:
        work.append((int(t0), int(np.nonzero(nbr[t0] >= 0)[0][0]), list(tris[t0])))
    blob = False
    while work:
        cur, k, verts = work.pop()
        absorbed[cur] = True
        while True:
            a, b = _side(tris[cur], k)
            centre = 0.5 * (outline[a] + outline[b])
            r = 0.5 * np.linalg.norm(outline[a] - outline[b])
            d = np.linalg.norm(outline[verts] - centre, axis=1)
            nxt = int(nbr[cur, k])
            if np.any(d > r * (1.0 + CIRCLE_SLACK) + 1e-12):
                break                                                # (a) a significant tip
            if absorbed[nxt] or kinds[nxt] == 1:
                blob = True                                          # (c) the fronts met: one round blob
                absorbed[:] = True
                return absorbed, cut, blob
            came = _side_index(tris[nxt], a, b)
            if kinds[nxt] == 3:
                cut.add((nxt, came))                                 # (b) an insignificant bump
                arrived.setdefault(nxt, []).extend(verts)
                if sum(1 for (j, _) in cut if j == nxt) == 2:
                    rest = next(j for j in range(3) if (nxt, j) not in cut)
                    work.append((nxt, rest, arrived[nxt] + [int(tris[nxt][rest])]))
                elif sum(1 for (j, _) in cut if j == nxt) == 3:
                    absorbed[:] = True
                    return absorbed, cut, True
                break
            # a sleeve: absorb it and go on across its other inner side
            absorbed[nxt] = True
            k = next(j for j in range(3) if j != came and nbr[nxt, j] >= 0)
            verts.append(int(tris[nxt][came]))                       # the corner facing the side we came in by
            cur = nxt
    return absorbed, cut, blob


def _side_index(tri, a, b) -> int:
    """Which side (by its opposite corner) of triangle ``tri`` joins corners a and b."""
    for k in range(3):
        u, v = _side(tri, k)
        if {int(u), int(v)} == {int(a), int(b)}:
            return k
    raise ValueError("the triangles do not share that side")


def chordal_axis(outline: np.ndarray, distance: OutlineDistance | None = None, refine: bool = True) -> ChordalAxis:
    """The pruned, smoothed chordal axis of a simple counter-clockwise polygon (M, 2).
    ``refine=False`` leaves the nodes where the triangulation put them (no re-centring, no
    smoothing): enough to judge how thin the outline is."""
    outline = np.asarray(outline, np.float64)
    distance = distance if distance is not None else OutlineDistance(outline)
    tris, nbr = constrained_delaunay(outline)
    kinds = (nbr >= 0).sum(axis=1).astype(np.int8)
    absorbed, cut, blob = _prune(outline, tris, nbr, kinds)

    # Nodes are named first (a side's two corners, or a junction's triangle) and placed at the
    # end in one go: a small numpy sum per node would cost more than the whole loop.
    m = len(outline)
    key_of: dict = {}
    made: list = []                  # per node: (a, b) of a side's midpoint, or (-1, t) of a centroid

    def node(t):
        key = -1 - t
        if key not in key_of:
            key_of[key] = len(made)
            made.append((-1, t))
        return key_of[key]

    corners = tris.tolist()          # Python ints: the loop below runs once per triangle side

    def mid(t, k):
        tri = corners[t]
        a, b = tri[(k + 1) % 3], tri[(k + 2) % 3]
        key = min(a, b) * m + max(a, b)
        if key not in key_of:
            key_of[key] = len(made)
            made.append((a, b))
        return key_of[key]

    edges = []
    if not blob:
        across, kind_of = nbr.tolist(), kinds.tolist()
        for t in np.nonzero(~absorbed)[0].tolist():
            inner = [k for k in range(3) if across[t][k] >= 0]
            if kind_of[t] == 2:
                edges.append((mid(t, inner[0]), mid(t, inner[1])))
            elif kind_of[t] == 3:
                c = node(t)
                live = [k for k in inner if (t, k) not in cut]
                for k in live:                                       # none: a lone junction, one node
                    edges.append((c, mid(t, k)))
    if blob or not made:
        nodes, edges = _inscribed_centre(outline).reshape(1, 2), []
    else:
        ab = np.array(made, np.int64).reshape(-1, 2)
        side = ab[:, 0] >= 0
        nodes = np.empty((len(ab), 2))
        nodes[side] = 0.5 * (outline[ab[side, 0]] + outline[ab[side, 1]])
        nodes[~side] = outline[tris[ab[~side, 1]]].mean(axis=1)
    e = np.array(edges, np.int64).reshape(-1, 2)
    if refine:
        nodes = _smooth_chains(_recentre(nodes, distance), e, distance)
    radius, _ = distance(nodes)
    return ChordalAxis(nodes, e, radius, tris, kinds, pruned=len(cut))


def _inscribed_centre(outline: np.ndarray) -> np.ndarray:
    import shapely

    poly = shapely.Polygon(outline)
    line = shapely.maximum_inscribed_circle(poly, tolerance=1e-3 * np.sqrt(max(poly.area, 1e-300)))
    return np.asarray(shapely.get_coordinates(line)[0], np.float64)


def _recentre(nodes, distance, iterations: int = RECENTRE_ITERATIONS):
    """Each node climbed up the distance to the outline (away from its nearest outline point,
    a step accepted only where the distance grows) until it sits on the outline's medial ridge.

    The midpoints of the Delaunay edges stray from the middle where the triangles fan out from
    one corner — a round palm triangulated from the notch between two fingers puts the axis on
    an arc around the palm instead of at its centre — and zigzag by half an edge elsewhere."""
    p = nodes.copy()
    d, q = distance(p)
    step = 0.5 * d
    for _ in range(iterations):
        g = (p - q) / np.maximum(d, 1e-300)[:, None]
        cand = p + step[:, None] * g
        dc, qc = distance(cand)
        up = dc > d * (1.0 + 1e-9)
        p[up], d[up], q[up] = cand[up], dc[up], qc[up]
        step = np.where(up, step, 0.5 * step)
    return p


def _smooth_chains(nodes, edges, distance):
    """Laplacian smoothing of the axis' chain nodes (degree 2); ends and junctions stay. A node
    that smoothing would bring much closer to the outline keeps its place (a tight bend)."""
    if len(edges) == 0:
        return nodes
    n = len(nodes)
    deg = np.bincount(edges.ravel(), minlength=n)
    free = deg == 2
    if not free.any():
        return nodes
    nb_sum_idx = np.concatenate([edges, edges[:, ::-1]])
    r0, _ = distance(nodes)
    p = nodes.copy()
    for _ in range(SMOOTH_ITERATIONS):
        nb = p[nb_sum_idx[:, 1]]                 # bincount adds in np.add.at's order: the same sums
        acc = np.stack([np.bincount(nb_sum_idx[:, 0], weights=nb[:, c], minlength=n) for c in range(2)], axis=1)
        avg = acc / np.maximum(deg, 1)[:, None]
        p = np.where(free[:, None], 0.5 * p + 0.5 * avg, p)
    r1, _ = distance(p)
    bad = free & (r1 < 0.5 * r0)
    p[bad] = nodes[bad]
    return p


def nearest_node(axis: ChordalAxis, points) -> np.ndarray:
    """Index (N,) of the axis node nearest each point (N, 2)."""
    from scipy.spatial import cKDTree
    return cKDTree(axis.nodes).query(np.asarray(points, np.float64).reshape(-1, 2))[1]
