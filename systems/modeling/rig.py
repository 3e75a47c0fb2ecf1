"""The part's rig (RigMesh §4.2–4.3): a skeleton along the pruned chordal axis and skin weights.

Skeleton. The axis is a tree. Its branches run between *special* nodes (ends and junctions).
Short spurs — leaf branches shorter than their junction's radius, what is left of a bump that
survived pruning — are dropped, and junctions closer to each other than their radius become one
(a round palm's Delaunay triangles give a cluster of junctions where one joint is meant). Each
branch is simplified Douglas–Peucker-style with a tolerance
of a share of its mean radius, so a joint stays wherever the axis bends; a bone longer than a few
radii is split evenly, so a long straight limb can still bend. Joints are the special nodes
and the nodes kept; they lie on the axis, in the drawing plane, inside the part. The root is the
joint nearest an anchor (where the part will be attached) or else the tree's centre (the joint
whose farthest joint along the bones is nearest), so a star is rooted at its middle and a
sausage halfway along.

Skin weights. Every mesh vertex is lifted from a point of the drawing plane; the axis node
nearest that point *inside the outline* (a Dijkstra search over the planar mesh, so a finger
never sees the finger beside it across the gap) names the bone the vertex belongs to. The
weights are :func:`systems.modeling.skin_weights.automatic_weights` — distances to bone
segments, Laplacian smoothing over the mesh, the four largest kept — with each vertex seeing
only its own bone and the bones that share a joint with it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from animesh.components.skeleton import Skeleton
from animesh.systems.modeling.skin_weights import automatic_weights, bone_segments
from animesh.systems.modeling.axis import ChordalAxis

BEND_TOLERANCE = 0.35     # Douglas–Peucker tolerance, share of the branch's mean radius
MAX_BONE = 3.2            # longest bone, in mean radii of its branch
SPUR = 1.0                # a leaf branch shorter than this many junction radii is dropped
JOIN = 1.0                # two junctions closer than this many radii become one joint


@dataclass
class AxisSkeleton:
    """points (J, 2) float64 joint positions in the drawing plane, depth-first; parent (J,)
    int64, -1 for the root; radius (J,) float64 the axis' distance to the outline at each joint;
    node_bone (K,) int64: for each axis node the joint whose incoming bone covers it (the root
    for a single-joint skeleton); node_kept (K,) bool nodes not dropped as spurs."""

    points: np.ndarray
    parent: np.ndarray
    radius: np.ndarray
    node_bone: np.ndarray
    node_kept: np.ndarray

    def bones(self) -> np.ndarray:
        """(B,) int64 joints that end a bone (every joint but the root)."""
        return np.nonzero(self.parent >= 0)[0]


def _adjacency(n, edges):
    adj: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges:
        adj[int(a)].append(int(b))
        adj[int(b)].append(int(a))
    return adj


def _branches(adj, alive):
    """Paths (node lists) between special nodes (degree ≠ 2) of the live part of a tree."""
    alive = np.asarray(alive, bool).tolist()     # Python bools: this loop is pure Python
    deg = [sum(alive[j] for j in nb) if alive[i] else 0 for i, nb in enumerate(adj)]
    special = [i for i in range(len(adj)) if alive[i] and deg[i] != 2]
    seen = set()
    out = []
    for s in special:
        for nb in adj[s]:
            if not alive[nb] or (s, nb) in seen:
                continue
            path = [s, nb]
            while deg[path[-1]] == 2:
                nxt = next(j for j in adj[path[-1]] if alive[j] and j != path[-2])
                path.append(nxt)
            seen.add((path[-1], path[-2]))
            seen.add((s, nb))
            out.append(path)
    return out


def _path_length(nodes, path):
    p = nodes[path]
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _drop_spurs(axis: ChordalAxis, adj):
    """Alive mask (K,) after dropping leaf branches shorter than SPUR junction radii, never the
    last two branches of a junction-free remainder."""
    alive = np.ones(len(axis.nodes), bool)
    while True:
        branches = _branches(adj, alive)
        if len(branches) <= 2:
            return alive
        deg = lambda i: sum(alive[j] for j in adj[i])  # noqa: E731
        spurs = []
        for path in branches:
            for end, junction in ((path[-1], path[0]), (path[0], path[-1])):
                if deg(end) == 1 and deg(junction) >= 3:
                    length = _path_length(axis.nodes, path)
                    if length < SPUR * axis.radius[junction]:
                        spurs.append((length, path, end))
        if not spurs:
            return alive
        _, path, end = min(spurs, key=lambda s: s[0])
        for i in path:
            if i != (path[0] if end == path[-1] else path[-1]):
                alive[i] = False


def _simplify(nodes, path, tol):
    """Indices into ``path`` kept by Douglas–Peucker with tolerance ``tol``."""
    keep = {0, len(path) - 1}
    stack = [(0, len(path) - 1)]
    p = nodes[path]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        seg = p[b] - p[a]
        n = np.linalg.norm(seg)
        rel = p[a + 1:b] - p[a]
        if n > 1e-12:
            d = np.abs(rel[:, 0] * seg[1] - rel[:, 1] * seg[0]) / n
        else:
            d = np.linalg.norm(rel, axis=1)
        k = int(np.argmax(d))
        if d[k] > tol:
            keep.add(a + 1 + k)
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    return sorted(keep)


def _split_long(nodes, path, kept, max_len):
    """``kept`` with extra indices so that no bone is longer than ``max_len`` along the axis."""
    p = nodes[path]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    out = [kept[0]]
    for a, b in zip(kept[:-1], kept[1:]):
        length = s[b] - s[a]
        pieces = int(np.ceil(length / max_len - 1e-9)) if max_len > 0 else 1
        for k in range(1, pieces):
            target = s[a] + length * k / pieces
            j = a + int(np.argmin(np.abs(s[a:b + 1] - target)))
            if out[-1] < j < b:
                out.append(j)
        out.append(b)
    return out


def axis_skeleton(axis: ChordalAxis, anchor=None) -> AxisSkeleton:
    """The skeleton of a part from its chordal axis; ``anchor`` (2,) picks the root."""
    from scipy.spatial import cKDTree
    k = len(axis.nodes)
    if k == 1 or len(axis.edges) == 0:
        return AxisSkeleton(axis.nodes[:1].copy(), np.array([-1]), axis.radius[:1].copy(),
                            np.zeros(k, np.int64), np.ones(k, bool))
    adj = _adjacency(k, axis.edges)
    alive = _drop_spurs(axis, adj)
    nodes, radius = axis.nodes.copy(), axis.radius.copy()
    _join_junctions(nodes, radius, adj, alive)
    joints: dict[int, int] = {}          # axis node → joint
    bones: list[tuple[int, int, list[int]]] = []   # (joint a, joint b, axis nodes strictly between)

    def joint_of(node):
        if node not in joints:
            joints[node] = len(joints)
        return joints[node]

    for path in _branches(adj, alive):
        r = float(np.mean(radius[path]))
        kept = _simplify(nodes, path, BEND_TOLERANCE * r)
        kept = _split_long(nodes, path, kept, MAX_BONE * r)
        for a, b in zip(kept[:-1], kept[1:]):
            bones.append((joint_of(path[a]), joint_of(path[b]), path[a + 1:b]))
    n = len(joints)
    node_of = np.empty(n, np.int64)
    for node, j in joints.items():
        node_of[j] = node
    pts = nodes[node_of]
    jadj = _adjacency(n, [(a, b) for a, b, _ in bones])
    root = _root(pts, jadj, anchor)
    order, parent = _depth_first(jadj, root)
    new_of = np.empty(n, np.int64)
    new_of[order] = np.arange(n)
    par = np.array([-1 if parent[j] < 0 else new_of[parent[j]] for j in order], np.int64)
    node_bone = np.full(k, -1, np.int64)
    for a, b, between in bones:
        child = b if parent[b] == a else a
        node_bone[between] = new_of[child]
        for end in (a, b):
            if node_bone[node_of[end]] < 0 and end != root:
                node_bone[node_of[end]] = new_of[end]
    node_bone[node_of[root]] = new_of[jadj[root][0]] if jadj[root] else 0
    # Nodes dropped with a spur follow the bone of the nearest kept node.
    lost = node_bone < 0
    if lost.any():
        kept_nodes = np.nonzero(~lost)[0]
        _, near = cKDTree(axis.nodes[kept_nodes]).query(axis.nodes[lost])
        node_bone[lost] = node_bone[kept_nodes[near]]
    return AxisSkeleton(pts[order], par, radius[node_of[order]], node_bone, alive)


def _join_junctions(nodes, radius, adj, alive) -> None:
    """Contract, shortest first, every branch between two junctions shorter than JOIN times
    the larger of their radii into one node at their radius-weighted mean (in place; the
    contracted nodes are marked dead and their neighbours move to the survivor)."""
    while True:
        deg = lambda i: sum(alive[j] for j in adj[i])  # noqa: E731
        best = None
        for path in _branches(adj, alive):
            a, b = path[0], path[-1]
            if a == b or deg(a) < 3 or deg(b) < 3:
                continue
            length = _path_length(nodes, path)
            if length < JOIN * max(radius[a], radius[b]) and (best is None or length < best[0]):
                best = (length, path)
        if best is None:
            return
        path = best[1]
        a, b = path[0], path[-1]
        wa, wb = radius[a], radius[b]
        nodes[a] = (wa * nodes[a] + wb * nodes[b]) / (wa + wb)
        radius[a] = max(wa, wb)
        for i in path[1:]:
            alive[i] = False
        for j in list(adj[b]):
            if alive[j] and j not in path:
                adj[j].append(a)
                adj[a].append(j)


def _root(pts, jadj, anchor):
    from scipy import sparse
    from scipy.sparse.csgraph import dijkstra
    if anchor is not None:
        return int(np.argmin(np.linalg.norm(pts - np.asarray(anchor, np.float64).reshape(2), axis=1)))
    n = len(pts)
    rows, cols, w = [], [], []
    for a, nbs in enumerate(jadj):
        for b in nbs:
            rows.append(a)
            cols.append(b)
            w.append(np.linalg.norm(pts[a] - pts[b]))
    g = sparse.coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    ecc = dijkstra(g, directed=False).max(axis=1)
    return int(np.argmin(ecc))


def _depth_first(jadj, root):
    order, parent = [], np.full(len(jadj), -1, np.int64)
    stack = [root]
    seen = {root}
    while stack:
        j = stack.pop()
        order.append(j)
        for c in sorted(jadj[j], reverse=True):
            if c not in seen:
                seen.add(c)
                parent[c] = j
                stack.append(c)
    return np.array(order, np.int64), parent


def vertex_bones(plane_points, plane_triangles, axis_vertex, node_bone) -> np.ndarray:
    """(P,) int64 for each planar vertex the bone (its end joint) of the axis node nearest to it
    through the mesh. axis_vertex (K,) the planar vertex of each axis node (-1: none)."""
    from scipy import sparse
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree
    p = np.asarray(plane_points, np.float64)
    t = np.asarray(plane_triangles, np.int64)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1) + 1e-15
    n = len(p)
    g = sparse.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    has = axis_vertex >= 0
    sources, first = np.unique(axis_vertex[has], return_index=True)
    bone_at_source = np.asarray(node_bone)[has][first]
    if len(sources) == 0:
        return np.zeros(n, np.int64)
    _, _, src = dijkstra(g, directed=False, indices=sources, min_only=True, return_predecessors=True)
    bone_of_source = np.full(n, -1, np.int64)
    bone_of_source[sources] = bone_at_source
    out = np.where(src >= 0, bone_of_source[np.maximum(src, 0)], -1)
    if np.any(out < 0):                                  # unreachable: the nearest source in the plane
        bad = out < 0
        _, near = cKDTree(p[sources]).query(p[bad])
        out[bad] = bone_at_source[near]
    return out


def part_weights(vertices, triangles, skeleton: Skeleton, vertex_bone, mirror=None) -> tuple[np.ndarray, np.ndarray]:
    """(joints (V, 4) uint16, weights (V, 4) float32 summing to 1) for a part's mesh at rest.
    vertex_bone (V,) the bone (end joint index) each vertex belongs to; a vertex sees the
    segments of that bone and of the bones sharing a joint with it. mirror (V,) int64: the
    front vertex each back one mirrors (see ``automatic_weights``; the bones lie in the plane)."""
    j = skeleton.joint_count
    v = len(vertices)
    if j == 1:
        return np.zeros((v, 4), np.uint16), np.tile(np.array([1.0, 0, 0, 0], np.float32), (v, 1))
    parent = skeleton.parent.astype(np.int64)
    _, _, _, seg_bone = bone_segments(skeleton)
    bones = np.nonzero(parent >= 0)[0]
    # bone (end joint) b touches joints parent[b] and b; two bones are neighbours when they share one
    ends = np.stack([parent[bones], bones], axis=1)
    touch = np.zeros((j, j), bool)
    for x, (pa, b) in zip(bones, ends):
        touch[x, pa] = touch[x, b] = True
    share = (touch.astype(np.int64) @ touch.T.astype(np.int64)) > 0       # (J, J) bones sharing a joint
    group_of = np.asarray(vertex_bone, np.int64)
    group_of = np.where(parent[group_of] >= 0, group_of, bones[0])       # the root ends no bone
    group_segments = share[:, seg_bone]                                   # (J, S): group = bone index
    return automatic_weights(vertices, triangles, skeleton, groups=group_of, group_segments=group_segments,
                             mirror=mirror)
