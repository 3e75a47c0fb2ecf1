"""Inflation (Teddy §5.1, RigMesh §4.1, Monster Mash §4): a closed, smooth mesh whose
silhouette is the outline.

The part lies in a local frame: x, y in the drawing plane, z toward the viewer. The outline is
triangulated with a quality Delaunay mesh (``triangle``) that holds the outline's points on its
rim, two rows of points just inside it (:func:`rim_row`) and the chordal axis' nodes inside.
The front surface is

    z = k · g,   g = sqrt(2 u),   −Δu = 1 inside the outline, u = 0 on it,

u solved with linear finite elements. Across a tube of half-width R, u = (R² − s²)/2 at
distance s from its middle, so g is a circle of radius R; g is smooth everywhere with a
vertical tangent at the outline. The shape factor k is smooth too: the ratio of the union of
the axis' balls (a circle swept along the axis, its ends carried on to the outline: round ends,
a sphere for a blob) to g, diffused over the planar mesh (:func:`shape_factor`). Nothing is
pinned at a point, so there is no cone at the root or at a junction. The back is the mirror
image (z < 0), joined to the front along the outline, so the mesh is closed and its
silhouette from the drawing view is the outline itself.

The rim is steep: even spacing in the plane would leave one tall row of triangles there, so the
interior points are moved toward their nearest outline point until they sit at even angles of
the quarter circle of the local cross-section, and z is evaluated where they land. A move that
would flip a planar triangle is scaled back at that triangle's points; the points on the
outline's medial ridge do not move (past the axis' ends nothing else would sample it).

Each front triangle has a back twin, so the mesh is two discs glued along their rim: closed,
manifold and free of self-intersections as long as no planar triangle has all three corners, or
an inner edge both ends, on the rim — such edges are split before lifting.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from animesh.systems.kernels.modeling import Grid, best_triangle, union_ball_height
from animesh.systems.modeling.axis import ChordalAxis, OutlineDistance
from animesh.systems.modeling.solve import spd_solver

INTERIOR_SPACING = 1.2    # interior edge length / outline spacing
INTERIOR_RADIUS_SHARE = 0.15   # interior edge length / the axis radius (90th percentile), at least
MIN_ANGLE = 28.0           # degrees, triangle's quality bound
RIM_ROW_2 = 1.1           # and of a second row, over the outline's points
RIM_ROW = 0.35             # depth of the row of points next to the outline / the side's length
K_RANGE = (0.5, 2.0)       # the shape factor k: 1 for a tube, √2 for a disc, more at a round end
K_SMOOTHING = 4            # at least this many diffusion steps for k
K_MAX_STEPS = 400
K_WEIGHT_POWER = 1.0


@dataclass
class PlanarMesh:
    """The drawing-plane triangulation. points (P, 2) float64 (the outline's M first, the axis
    nodes next, then Steiner points); triangles (T, 3) int64 counter-clockwise; rim (P,) bool;
    axis_vertex (K,) int64 the vertex of each axis node (-1 where two nodes share one)."""

    points: np.ndarray
    triangles: np.ndarray
    rim: np.ndarray
    axis_vertex: np.ndarray
    _adjacency: tuple | None = field(default=None, repr=False, compare=False)

    def umbrella(self):
        """(adjacency CSR (P, P), degree (P,)) of the triangulation, built once."""
        if self._adjacency is None:
            self._adjacency = _umbrella(self.triangles, len(self.points))
        return self._adjacency


@dataclass
class InflatedMesh:
    """vertices (V, 3) float64 in the part's local frame (z toward the viewer); triangles (T, 3)
    int64, outward-facing; planar (V,) int64 the planar vertex each vertex is lifted from;
    plane : the PlanarMesh; distance (P,) D and radius (P,) H of each planar vertex."""

    vertices: np.ndarray
    triangles: np.ndarray
    planar: np.ndarray
    plane: PlanarMesh
    distance: np.ndarray
    radius: np.ndarray

    def mirror(self) -> np.ndarray:
        """(V,) int64 the vertex each vertex mirrors across the drawing plane: a back vertex
        its front twin, a front or rim vertex itself."""
        _, first, inverse = np.unique(self.planar, return_index=True, return_inverse=True)
        return first[inverse].astype(np.int64)


def _edges(tris):
    return np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])


def planar_mesh(outline: np.ndarray, axis: ChordalAxis, spacing: float) -> PlanarMesh:
    """Quality triangulation of the outline (M, 2) with the axis nodes as interior points;
    no inner edge has both ends on the outline."""
    import triangle
    from scipy.spatial import cKDTree

    m = len(outline)
    seg = np.stack([np.arange(m), (np.arange(m) + 1) % m], axis=1)
    # Axis nodes closer than a third of the spacing to one kept before share its vertex; nodes
    # nearly on the outline (a thin part's) are left to the triangulation.
    axis_vertex = np.full(len(axis.nodes), -1, np.int64)
    keep: list[int] = []
    close = cKDTree(axis.nodes).query_ball_point(axis.nodes, 0.33 * spacing) if len(axis.nodes) else []
    for i in range(len(axis.nodes)):
        if axis_vertex[i] >= 0 or axis.radius[i] < 0.3 * spacing:
            continue
        axis_vertex[i] = m + len(keep)
        for j in close[i]:
            if axis_vertex[j] < 0:
                axis_vertex[j] = axis_vertex[i]
        keep.append(i)
    extra = axis.nodes[keep].reshape(-1, 2)
    # Inside, triangles as big as a share of the typical radius (a round blob needs few rows
    # for its curvature); Triangle's quality bound grades them down to the outline's spacing.
    edge = INTERIOR_SPACING * spacing
    if len(axis.radius):
        edge = max(edge, INTERIOR_RADIUS_SHARE * float(np.percentile(axis.radius, 90)))
    max_area = 0.433 * edge ** 2
    opts = triangle_switches(max_area)
    pts = np.concatenate([outline, extra, rim_row(outline, extra, spacing)])
    for _ in range(4):
        out = triangle.triangulate({"vertices": pts, "segments": seg}, opts)
        v = np.asarray(out["vertices"], np.float64)
        t = np.asarray(out["triangles"], np.int64)
        rim = np.zeros(len(v), bool)
        rim[:m] = True
        e = np.sort(_edges(t), axis=1)
        e = e[rim[e[:, 0]] & rim[e[:, 1]]]
        chord = np.unique(e[:, 0] * len(v) + e[:, 1])
        chord = np.stack([chord // len(v), chord % len(v)], axis=1)
        # a side of the outline joins i and i+1 (mod m); any other rim-to-rim edge is a chord
        side = ((chord[:, 1] - chord[:, 0]) == 1) | ((chord[:, 0] == 0) & (chord[:, 1] == m - 1))
        chord = chord[~side]
        if not len(chord):
            return PlanarMesh(v, t, rim, axis_vertex)
        pts = np.concatenate([v, 0.5 * (v[chord[:, 0]] + v[chord[:, 1]])])
    raise ValueError("could not triangulate the outline without chords")


def rim_row(outline: np.ndarray, taken: np.ndarray, spacing: float) -> np.ndarray:
    """(R, 2) points a row in from the outline (M, 2, counter-clockwise): one over the middle
    of each side, RIM_ROW × the side's length inward, so each side's triangle is an isosceles
    one with 35° base angles (Triangle's quality bound keeps it). Without this row the first
    interior row can sit a whole spacing in, where the height √(2u) has already climbed far
    up the cross-section's circle: a crease along the rim. Points closer than half that depth
    to another (converging at a tip) or to ``taken`` (P, 2) are left out."""
    from scipy.spatial import cKDTree
    side = np.roll(outline, -1, axis=0) - outline
    length = np.linalg.norm(side, axis=1)
    inward = np.stack([-side[:, 1], side[:, 0]], axis=1) / np.maximum(length, 1e-300)[:, None]
    at = np.concatenate([outline + 0.5 * side, outline + 0.5 * (side - np.roll(side, 1, axis=0))])
    normal = np.concatenate([inward, inward + np.roll(inward, 1, axis=0)])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-300)[:, None]
    depth = np.concatenate([RIM_ROW * length, RIM_ROW_2 * 0.5 * (length + np.roll(length, 1))])
    row = at + depth[:, None] * normal
    # a point may not come closer to the outline than its own depth (a thin part's far side)
    gap, _ = cKDTree(outline).query(row)
    ok = gap > 0.9 * depth
    if len(taken):
        near_taken, _ = cKDTree(taken).query(row)
        ok &= near_taken >= depth
    # a greedy pass over the (few) pairs that crowd each other: the earlier point stays
    reach = 0.5 * depth + 0.25 * spacing
    dropped = ~ok
    pairs = cKDTree(row).query_pairs(float(reach.max()), output_type="ndarray")
    if len(pairs):
        close = np.linalg.norm(row[pairs[:, 0]] - row[pairs[:, 1]], axis=1) < reach[pairs[:, 0]]
        for i, j in pairs[close][np.argsort(pairs[close][:, 0], kind="stable")]:
            if not dropped[i]:
                dropped[j] = True
    keep = np.nonzero(~dropped)[0]
    return row[keep].reshape(-1, 2)


def triangle_switches(max_area: float) -> str:
    """Triangle's switches for a quality mesh with no triangle over ``max_area`` (m²). The area
    is written in fixed point: Triangle reads a number's digits only, so ``1.4e-05`` would be
    read as ``a1.4`` followed by an ``e`` switch."""
    digits = max(0, 6 - int(np.floor(np.log10(max_area)))) if max_area > 0 else 6
    return f"pq{MIN_ANGLE:g}a{max_area:.{digits}f}YQ"


def _umbrella(tris, n):
    """Row-normalised adjacency (CSR, n × n) over the mesh edges."""
    from scipy import sparse
    e = _edges(tris)
    a = sparse.coo_matrix((np.ones(len(e) * 2), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                          shape=(n, n)).tocsr()
    a.data[:] = 1.0
    deg = np.asarray(a.sum(axis=1)).ravel()
    return a, deg


def _harmonic(plane: PlanarMesh, fixed: np.ndarray, values: list[np.ndarray]) -> list[np.ndarray]:
    """Harmonic functions (P,) on the planar mesh (uniform weights, natural boundary), one per
    array in ``values``, each taking its values at the vertices ``fixed``."""
    from scipy import sparse
    n = len(plane.points)
    a, deg = plane.umbrella()
    is_fixed = np.zeros(n, bool)
    is_fixed[fixed] = True
    free = np.nonzero(~is_fixed)[0]
    out = []
    if not len(free):
        for v in values:
            f = np.zeros(n)
            f[fixed] = v
            out.append(f)
        return out
    # the uniform Laplacian deg − A: its free rows split into the free block and the coupling
    index = np.full(n, -1, np.int64)
    index[free] = np.arange(len(free))
    edges = a.tocoo()
    r, c = index[edges.row], index[edges.col]
    inner = (r >= 0) & (c >= 0)
    block = sparse.coo_matrix((np.r_[-edges.data[inner], deg[free]], (np.r_[r[inner], np.arange(len(free))],
                              np.r_[c[inner], np.arange(len(free))])), shape=(len(free), len(free)))
    solve = spd_solver(block)
    toward = (r >= 0) & (c < 0)                      # free row, fixed column
    for v in values:
        f = np.zeros(n)
        f[fixed] = v
        rhs = np.bincount(r[toward], weights=edges.data[toward] * f[edges.col[toward]], minlength=len(free))
        f[free] = solve(rhs)
        out.append(f)
    return out


def poisson(plane: PlanarMesh) -> np.ndarray:
    """(P,) u with −Δu = 1 inside, u = 0 on the rim: linear finite elements (cotangent
    stiffness, lumped mass)."""
    from scipy import sparse
    p, t = plane.points, plane.triangles
    n = len(p)
    rows, cols, vals = [], [], []
    area = np.abs(_signed_areas(p, t))
    diagonal = np.zeros(n)
    for k in range(3):
        i, j, o = t[:, (k + 1) % 3], t[:, (k + 2) % 3], t[:, k]
        u, v = p[i] - p[o], p[j] - p[o]
        cot = np.einsum("ij,ij->i", u, v) / np.maximum(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]), 1e-300)
        w = 0.5 * cot
        rows += [i, j]
        cols += [j, i]
        vals += [-w, -w]
        diagonal += np.bincount(i, weights=w, minlength=n) + np.bincount(j, weights=w, minlength=n)
    rows.append(np.arange(n))
    cols.append(np.arange(n))
    vals.append(diagonal)
    mass = np.bincount(t.T.ravel(), weights=np.tile(area / 3.0, 3), minlength=n)
    free = np.nonzero(~plane.rim)[0]
    index = np.full(n, -1, np.int64)             # the rim's rows and columns drop out (u = 0 there)
    index[free] = np.arange(len(free))
    r, c = index[np.concatenate(rows)], index[np.concatenate(cols)]
    keep = (r >= 0) & (c >= 0)
    stiff = sparse.coo_matrix((np.concatenate(vals)[keep], (r[keep], c[keep])), shape=(len(free), len(free)))
    u = np.zeros(n)
    u[free] = spd_solver(stiff)(mass[free])
    return np.maximum(u, 0.0)


def inflate(outline: np.ndarray, axis: ChordalAxis, spacing: float,
            distance: OutlineDistance | None = None) -> InflatedMesh:
    """The closed mesh of an outline (M, 2, counter-clockwise) around its chordal axis."""
    distance = distance if distance is not None else OutlineDistance(outline)
    plane = planar_mesh(outline, axis, spacing)
    p = plane.points
    inner = ~plane.rim                     # the rim stays where it is, at z = 0: no figures for it
    d, q = np.zeros(len(p)), p.copy()
    d[inner], q[inner] = distance(p[inner])
    g = np.sqrt(2.0 * poisson(plane))
    on_axis = plane.axis_vertex >= 0
    fixed, first = np.unique(plane.axis_vertex[on_axis], return_index=True)
    r_axis = axis.radius[on_axis][first]
    radius = np.maximum(_harmonic(plane, fixed, [r_axis])[0], 1e-9)
    k = shape_factor(plane, g, axis, spacing, radius, distance)
    # Where to move each point: toward its nearest outline point, to D' = R(1 − cos φ) for the
    # angle φ = (π/2)·D/R that even spacing would give it, R the radius of the cross-section's
    # circle through the point's height z: (z² + D²)/2D — smaller than the axis' near a tip.
    z0 = k * g
    section = np.where(d > 0, (z0 ** 2 + d ** 2) / np.maximum(2.0 * d, 1e-300), radius)
    section = np.maximum(_relax(np.minimum(section, radius), plane, 2), d)
    inward = np.where(d[:, None] > 0, (p - q) / np.maximum(d, 1e-300)[:, None], 0.0)
    phi = 0.5 * np.pi * np.clip(d / section, 0.0, 1.0)
    move = -(d - section * (1.0 - np.cos(phi)))[:, None] * inward
    move[plane.rim] = 0.0
    move *= (1.0 - ridge_band(inward, plane))[:, None]
    moved = _safe_move(p, move, plane.triangles)
    tri, bary = locate(p, plane.triangles, moved[inner])
    corners = plane.triangles[tri]
    u_at = np.einsum("nk,nk->n", bary, 0.5 * g[corners] ** 2)
    k_at = np.einsum("nk,nk->n", bary, k[corners])
    z = np.zeros(len(p))
    z[inner] = k_at * np.sqrt(2.0 * np.maximum(u_at, 0.0))
    return _lift(PlanarMesh(moved, plane.triangles, plane.rim, plane.axis_vertex, plane._adjacency), z, d, radius)


def ball_height(points: np.ndarray, axis: ChordalAxis, distance: OutlineDistance,
                spacing: float) -> np.ndarray:
    """(P,) height of the union of the axis' balls (each node's circle of its radius swept
    up into a sphere) above the points (P, 2): max_i sqrt(r_i² − |p − a_i|²), 0 outside.
    RigMesh sweeps circles along the bones the same way. The pruned axis stops short of a
    round end, so each end is carried on (:func:`_ends`) to where its ball meets the outline:
    past it the union is a hemisphere."""
    if not len(axis.nodes):
        return np.zeros(len(points))
    nodes, radius = _ends(axis, distance, spacing)
    # Every ball, not the nearest few: a larger ball further along often reaches higher (at a
    # round end, by up to half the largest radius). A part's few hundred balls over its few
    # thousand points cost a few million steps.
    out = np.empty(len(points))
    union_ball_height(np.ascontiguousarray(points, np.float64), np.ascontiguousarray(nodes, np.float64),
                      np.ascontiguousarray(radius, np.float64), out)
    return out


def _ends(axis: ChordalAxis, distance: OutlineDistance, spacing: float):
    """The axis' nodes (K', 2) and radii (K',) with each end node's branch carried straight on,
    a quarter spacing at a time, while the distance to the outline stays above a spacing."""
    nodes, radius = [axis.nodes], [axis.radius]
    deg = axis.degree()
    for leaf in np.nonzero(deg == 1)[0]:
        e = axis.edges[np.any(axis.edges == leaf, axis=1)][0]
        prev = e[0] if e[1] == leaf else e[1]
        d = axis.nodes[leaf] - axis.nodes[prev]
        n = np.linalg.norm(d)
        if n <= 0:
            continue
        d /= n
        step = 0.25 * spacing            # fine enough not to step over the end's centre
        count = int(np.ceil(axis.radius[leaf] / step)) + 1
        at = axis.nodes[leaf] + step * np.arange(1, count + 1)[:, None] * d
        rn = distance(at)[0]
        stop = np.nonzero(rn < spacing)[0]
        n_keep = int(stop[0]) if len(stop) else count
        nodes.append(at[:n_keep])
        radius.append(rn[:n_keep])
    return np.concatenate(nodes), np.concatenate(radius)


def shape_factor(plane: PlanarMesh, g: np.ndarray, axis: ChordalAxis, spacing: float,
                 radius: np.ndarray, distance: OutlineDistance) -> np.ndarray:
    """(P,) the smooth factor k of z = k·g (g = sqrt(2u), the Poisson height).

    The target is the union of the axis' balls (:func:`ball_height`): round ends, a sphere for
    a round blob, a circle across a tube. Its ratio to g is diffused over the planar mesh
    (weighted by g², so the rim, where both vanish, does not count) for about half the median
    axis radius (weights relative to the local radius ``radius`` (P,), so a wide palm does not
    drown a finger): k is then smooth — no point constraint, so no cone — and varies only as
    slowly as the shape does; the surface k·g keeps g's smoothness and vertical rim tangent."""
    from scipy import sparse
    target = np.zeros(len(g))
    lifted = g > 1e-12                      # only these count (the rim's weight is 0)
    target[lifted] = ball_height(plane.points[lifted], axis, distance, spacing)
    inner = (g > 1e-12) & (target > 0)
    w = np.where(inner, np.minimum(g / radius, 1.0) ** K_WEIGHT_POWER, 0.0)
    ratio = np.where(inner, target / np.maximum(g, 1e-300), 0.0)
    a, deg = plane.umbrella()
    step = sparse.diags(0.5 / np.maximum(deg, 1)) @ a
    edge = INTERIOR_SPACING * spacing
    sigma = 0.5 * float(np.percentile(axis.radius, 90)) if len(axis.radius) else edge
    # a lazy walk's spread after n steps is about edge·sqrt(n/4): n for a spread of sigma
    steps = int(np.clip(4.0 * (sigma / edge) ** 2, K_SMOOTHING, K_MAX_STEPS))
    lazy = (sparse.identity(len(g), format="csr") * 0.5 + step).tocsr()
    both = np.stack([w * ratio, w], axis=1)          # numerator and weight, diffused together
    for _ in range(steps):
        both = lazy @ both
    num, den = both[:, 0], both[:, 1]
    k = np.where(den > 1e-300, num / np.maximum(den, 1e-300), 1.0)
    return np.clip(k, K_RANGE[0], K_RANGE[1])


def locate(points: np.ndarray, triangles: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each query (N, 2): the triangle of the planar mesh holding it (N,) int64 and its
    barycentric coordinates (N, 3) float64 (the nearest triangle's, clamped, for a query just
    outside)."""
    cen = points[triangles].mean(axis=1)
    tree = Grid(cen)
    # The 4 triangles with the nearest centres hold almost every query; the few they miss
    # look among 8.
    tri, bary, inside = _best_of(points, triangles, queries, tree, min(4, len(triangles)))
    miss = np.nonzero(~inside)[0]
    if len(miss) and len(triangles) > 4:
        tri[miss], bary[miss], _ = _best_of(points, triangles, queries[miss], tree, min(8, len(triangles)))
    out = np.clip(bary, 0.0, 1.0)
    out /= out.sum(axis=1, keepdims=True)
    return tri, out


def _best_of(points, triangles, queries, tree, kk):
    """Among each query's ``kk`` triangles with the nearest centres, the one whose smallest
    barycentric coordinate is largest: (triangle (N,), barycentrics (N, 3), inside (N,) bool)."""
    _, cand = tree.query(queries, kk)
    tri, bary = np.empty(len(queries), np.int64), np.empty((len(queries), 3))
    best_triangle(np.ascontiguousarray(points, np.float64), np.ascontiguousarray(triangles, np.int64),
                  np.ascontiguousarray(queries, np.float64), cand, tri, bary)
    return tri, bary, bary.min(axis=1) >= 0.0


def _signed_areas(p, t):
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _safe_move(p, move, tris):
    """p + s·move with a scale s per point in {1, 1/2, 1/4, 1/8, 0}, as large as leaves no
    triangle flipped (or under a fiftieth of its area): only the points of the triangles that
    would flip are held back, so one tight corner does not flatten the whole rim."""
    a0 = _signed_areas(p, tris)
    scale = np.ones(len(p))
    for _ in range(5):
        q = p + scale[:, None] * move
        bad = _signed_areas(q, tris) <= 0.02 * a0
        if not bad.any():
            return q
        pts = np.unique(tris[bad])
        scale[pts] = np.where(scale[pts] > 0.125, 0.5 * scale[pts], 0.0)
    q = p + scale[:, None] * move
    bad = _signed_areas(q, tris) <= 0.02 * a0
    scale[np.unique(tris[bad])] = 0.0
    q = p + scale[:, None] * move
    return q if np.all(_signed_areas(q, tris) > 0.02 * a0) else p.copy()


def _relax(f, plane: PlanarMesh, steps: int) -> np.ndarray:
    a, deg = plane.umbrella()
    for _ in range(steps):
        f = 0.5 * f + 0.5 * (a @ f) / np.maximum(deg, 1)
    return f


def ridge_band(inward, plane: PlanarMesh, rings: int = 2) -> np.ndarray:
    """(P,) float in [0, 1]: 1 on the outline's medial ridge — the edges whose ends look at the
    outline in directions more than 60° apart — falling to 0 over ``rings`` rings of
    neighbours; 0 on the rim."""
    t = plane.triangles
    e = _edges(t)
    e = e[~plane.rim[e[:, 0]] & ~plane.rim[e[:, 1]]]
    ridge = np.zeros(len(inward), bool)
    cos = np.einsum("ij,ij->i", inward[e[:, 0]], inward[e[:, 1]])
    ridge[e[cos < 0.5].ravel()] = True
    a, _ = plane.umbrella()
    band = ridge.astype(np.float64)
    grown = ridge
    for k in range(rings):
        grown = grown | ((a @ grown.astype(np.float64)) > 0)
        band = np.maximum(band, grown * (1.0 - (k + 1) / (rings + 1)))
    band[plane.rim] = 0.0
    return band


def _lift(plane: PlanarMesh, z, d, h) -> InflatedMesh:
    """Front (z > 0) and back (z < 0) copies of the interior, sharing the rim."""
    p, t, rim = plane.points, plane.triangles, plane.rim
    n = len(p)
    inner = np.nonzero(~rim)[0]
    ring = np.nonzero(rim)[0]
    front = np.full(n, -1, np.int64)
    back = np.full(n, -1, np.int64)
    front[ring] = back[ring] = np.arange(len(ring))
    front[inner] = len(ring) + np.arange(len(inner))
    back[inner] = len(ring) + len(inner) + np.arange(len(inner))
    verts = np.concatenate([
        np.column_stack([p[ring], np.zeros(len(ring))]),
        np.column_stack([p[inner], z[inner]]),
        np.column_stack([p[inner], -z[inner]]),
    ])
    tris = np.concatenate([front[t], back[t][:, ::-1]])
    planar = np.concatenate([ring, inner, inner])
    return InflatedMesh(verts, tris, planar, plane, d, h)


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V, 3) float64 of an outward-facing mesh."""
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    # bincount adds in the order np.add.at would, corner 0 of every triangle first: the same sums
    at = t.T.ravel()
    vn = np.stack([np.bincount(at, weights=np.tile(fn[:, c], 3), minlength=len(v)) for c in range(3)], axis=1)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
