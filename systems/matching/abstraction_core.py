"""The level loop of the hierarchical skeleton abstraction (paper §4.1, DESIGN §4 "Skeleton
abstraction") and its data types; ``systems.matching.abstraction`` is the public face (hierarchies, the
cache) and ``systems.matching.abstraction_source`` the one-step simplification of a source.

A tree with no given root is abstracted from its leaves inward, one level per iteration:

1. from every (new) leaf, walk inward through chain nodes (degree 2) to the next branch node
   (degree ≥ 3) and remove them;
2. move the leaf to the average of the removed nodes weighted by their outgoing bone lengths
   (the bone leaving a removed node towards the leaf, root-inward convention) and add the
   removed chain's length to the leaf's accumulated length;
3. sub-tree roots are branch nodes with exactly one non-leaf neighbour; each, with its leaf
   neighbours, is a candidate of this level (a branch node whose neighbours are all leaves is the
   last candidate, the whole remaining shape);
4. each candidate collapses into one leaf (keeping the root's joint index) at the average of its
   leaves weighted by their accumulated lengths.

The shape's root is the last single node, or, when a chain remains, its node nearest the shape's
centre of mass (bones as uniform rods), among the chain's inner nodes (see below).

Choices where DESIGN is silent (all reduce to the rule as written at level 1):

- a leaf that already carries length (a collapsed sub-tree) takes part in its own step-2 average
  with that length as weight; an original leaf carries 0, so level 1 is the literal rule;
- the accumulated length of a leaf includes every bone of the removed chain, the bone to the
  branch node included, so that a leaf hanging directly off a branch node still weighs its bone
  and the total length of the skeleton is conserved up the hierarchy;
- a remaining chain (also a target that is a single chain from the start) is one more candidate:
  its root with the two halves of the chain as branches. The root is the chain's *inner* node
  nearest the centre (an end only when the chain has two nodes): when two sub-trees of very
  different mass are joined by a chain (the squid's arm crown and fins), the centre lies near
  the heavy end, and a root there would leave the whole shape a one-branch candidate;
- a forest (a skeleton after a cut) is abstracted shape by shape, in the same level loop.

Everything is iterative (no recursion), amortised O(N) over all levels; positions are kept as
Python floats because the per-node work is too small for numpy calls to pay off.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import comb

import numpy as np

from animesh.engine.errors import UserError


@dataclass(frozen=True)
class Branch:
    """One abstracted branch of a candidate.

    joints : original joint indices from the sub-tree root (first) outward to the tip node (last);
    end : (3,) float64 abstracted endpoint; length : accumulated (original) bone length."""

    joints: tuple[int, ...]
    end: tuple[float, float, float]
    length: float

    @property
    def tip(self) -> int:
        return self.joints[-1]


@dataclass(frozen=True)
class Candidate:
    """A candidate sub-tree: ``level`` (1 = first iteration), ``root`` (original joint index),
    ``root_position`` (3,), ``branches`` sorted by tip index, ``kind`` "subtree" or "chain",
    ``root_length`` the length the root itself already stands for (a chain's root may be a
    collapsed sub-tree; 0 for a sub-tree candidate)."""

    level: int
    root: int
    root_position: tuple[float, float, float]
    branches: tuple[Branch, ...]
    kind: str = "subtree"
    root_length: float = 0.0

    @property
    def n(self) -> int:
        return len(self.branches)


@dataclass
class Hierarchy:
    """The LOD hierarchy of a target tree.

    candidates : sorted by (level, root), the order that breaks ranking ties;
    roots : the root of each connected shape, largest shape first;
    arrays for the ranking kernel: root_pos (C, 3) float64, tip_pos (B, 3) float64 abstracted
    branch endpoints, branch_offsets (C+1,) int64, level (C,) int32, root (C,) int64,
    branch_joint_tip (B,) int64 the tip joint of each branch."""

    node_count: int
    candidates: list[Candidate]
    roots: list[int]
    notes: list[str] = field(default_factory=list)
    key: str = ""
    root_pos: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    tip_pos: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    branch_offsets: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    level: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    root_index: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        c = self.candidates
        self.root_pos = np.array([k.root_position for k in c], dtype=np.float64).reshape(-1, 3)
        ends = [b.end for k in c for b in k.branches]
        self.tip_pos = np.array(ends, dtype=np.float64).reshape(-1, 3)
        counts = np.array([k.n for k in c], dtype=np.int64)
        self.branch_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.level = np.array([k.level for k in c], dtype=np.int32)
        self.root_index = np.array([k.root for k in c], dtype=np.int64)

    @property
    def root(self) -> int:
        """The global root (of the largest shape)."""
        return self.roots[0] if self.roots else -1

    @property
    def levels(self) -> list[list[Candidate]]:
        """Candidates per level: ``levels[0]`` is level 1."""
        top = max((k.level for k in self.candidates), default=0)
        out: list[list[Candidate]] = [[] for _ in range(top)]
        for k in self.candidates:
            out[k.level - 1].append(k)
        return out

    @property
    def max_branches(self) -> int:
        return max((k.n for k in self.candidates), default=0)

    def match_count(self, m: int) -> int:
        """Σ over candidates of C(n, m): the number of entries a source with m branches scores."""
        return sum(comb(k.n, m) for k in self.candidates if k.n >= m)


@dataclass(frozen=True)
class SourceShape:
    """The one-step simplification of a source: ``root`` (original joint index),
    ``root_position`` (3,), ``branches`` (original joint indices root→tip), ``joints`` the source
    joints that took part, ``notes`` what was decided on the way."""

    root: int
    root_position: tuple[float, float, float]
    branches: tuple[Branch, ...]
    joints: tuple[int, ...]
    notes: tuple[str, ...] = ()

    @property
    def m(self) -> int:
        return len(self.branches)


# --------------------------------------------------------------------------------------------
# input checks and helpers


def edges_from_parent(parent) -> np.ndarray:
    """(E, 2) int64 undirected edges (child, parent) of a parent array (-1 for a root)."""
    parent = np.asarray(parent, dtype=np.int64).reshape(-1)
    child = np.nonzero(parent >= 0)[0]
    return np.stack([child, parent[child]], axis=1)


def check_tree(parent: np.ndarray, n: int) -> None:
    if np.any(parent >= n) or np.any(parent < -1):
        bad = int(np.nonzero((parent >= n) | (parent < -1))[0][0])
        raise UserError(f"joint {bad} has parent {int(parent[bad])}, outside 0…{n - 1}")
    if np.any(parent == np.arange(n)):
        raise UserError("a joint is its own parent: the skeleton is not a tree")
    # Pointer jumping reaches -1 from every joint of a forest in log2(n) rounds; a cycle never does.
    jump = parent.copy()
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2))))) + 1):
        jump = np.where(jump >= 0, jump[np.maximum(jump, 0)], -1)
        if not np.any(jump >= 0):
            return
    bad = int(np.nonzero(jump >= 0)[0][0])
    raise UserError(f"joint {bad} is on a cycle of parents: the skeleton is not a tree")


def tree_components(n: int, edges: np.ndarray) -> np.ndarray:
    """Component label (the smallest joint index of the component) per node, (n,) int64."""
    label = np.arange(n)
    if len(edges) == 0:
        return label
    a, b = edges[:, 0], edges[:, 1]
    # Min-label propagation with pointer jumping: converges in O(log n) sweeps on trees.
    while True:
        m = np.minimum(label[a], label[b])
        new = label.copy()
        np.minimum.at(new, a, m)
        np.minimum.at(new, b, m)
        new = new[new]
        if np.array_equal(new, label):
            return label
        label = new


def _wire_centres(n: int, edges: np.ndarray, positions: np.ndarray, label: np.ndarray) -> dict[int, np.ndarray]:
    """Centre of mass of each shape with its bones as uniform rods (mean of joints if no length)."""
    out: dict[int, np.ndarray] = {}
    lab = np.unique(label)
    sums = np.zeros((n, 3))
    wsum = np.zeros(n)
    if len(edges):
        pa, pb = positions[edges[:, 0]], positions[edges[:, 1]]
        w = np.linalg.norm(pa - pb, axis=1)
        np.add.at(sums, label[edges[:, 0]], w[:, None] * 0.5 * (pa + pb))
        np.add.at(wsum, label[edges[:, 0]], w)
    cnt = np.bincount(label, minlength=n)
    psum = np.zeros((n, 3))
    np.add.at(psum, label, positions)
    for k in lab.tolist():
        out[k] = sums[k] / wsum[k] if wsum[k] > 0 else psum[k] / cnt[k]
    return out


# --------------------------------------------------------------------------------------------
# the abstraction loop


def _step_two_end(tip: int, inward, adj, pos, carried):
    """Step 2's position for the leaf ``tip``: the average of the tip (weighted by the length it
    already carries) and the removed chain nodes ``inward`` (from the tip inward), each weighted
    by its bone towards the tip. None when every weight is 0 (the leaf stays where it is)."""
    w_sum = carried[tip]
    pt = pos[tip]
    ax, ay, az = w_sum * pt[0], w_sum * pt[1], w_sum * pt[2]
    outer = tip
    for c in inward:
        w = adj[c][outer]
        w_sum += w
        pc = pos[c]
        ax += w * pc[0]
        ay += w * pc[1]
        az += w * pc[2]
        outer = c
    if w_sum > 0:
        return (ax / w_sum, ay / w_sum, az / w_sum)
    return None


def run_abstraction(positions: np.ndarray, edges: np.ndarray, max_levels: int | None, label=None,
                    chain_root: int | None = None):
    """The level loop of DESIGN §4 on an undirected forest. Returns (candidates, roots, notes).
    ``label`` : the component labels of the nodes, when the caller already has them;
    ``chain_root`` : a node that roots a remaining chain when it is one of its inner nodes,
    instead of the node nearest the centre (a body part whose anatomical root is known: the
    nearest node of two symmetric arms is an elbow, left or right by the sensor's jitter)."""
    n = len(positions)
    pos = positions.tolist()
    adj: list[dict[int, float]] = [dict() for _ in range(n)]
    if len(edges):
        lens = np.linalg.norm(positions[edges[:, 0]] - positions[edges[:, 1]], axis=1).tolist()
        for (a, b), w in zip(edges.tolist(), lens):
            adj[a][b] = w
            adj[b][a] = w
    if label is None:
        label = tree_components(n, edges)
    centres: dict[int, np.ndarray] = {}   # filled when the first chain remains
    carried = [0.0] * n
    alive = [True] * n
    path_of: list[tuple[int, ...]] = [()] * n
    candidates: list[Candidate] = []
    roots: list[int] = []
    notes: list[str] = []

    for v in range(n):
        if not adj[v]:
            roots.append(v)
            alive[v] = False
    frontier = [v for v in range(n) if len(adj[v]) == 1]
    level = 0

    def half(path: list[int], root_at: int, step: int, lvl: int) -> Branch:
        """Branch from path[root_at] to the end of ``path`` in direction ``step`` (±1)."""
        stop = 0 if step < 0 else len(path) - 1
        tip = path[stop]
        joints = tuple(path[root_at::step]) if step > 0 else tuple(path[root_at::-1])
        total = carried[tip]
        for a, b in zip(joints[:-1], joints[1:]):
            total += adj[a][b]
        end = _step_two_end(tip, reversed(joints[1:-1]), adj, pos, carried)
        if end is None:
            end = tuple(pos[tip])
        return Branch(joints, end, total)  # type: ignore[arg-type]

    def finish_chain(path: list[int], lvl: int) -> None:
        if not centres:
            centres.update(_wire_centres(n, edges, positions, label))
        centre = centres[int(label[path[0]])]
        d = [(pos[v][0] - centre[0]) ** 2 + (pos[v][1] - centre[1]) ** 2 + (pos[v][2] - centre[2]) ** 2 for v in path]
        # Inner nodes only (an end only for a two-node chain): rooted at an end, the chain would
        # be a candidate with a single branch that no source of two or more branches can match.
        inner = range(1, len(path) - 1) if len(path) > 2 else range(len(path))
        if chain_root is not None and chain_root in path[1:-1]:
            i = path.index(chain_root)
        else:
            i = min(inner, key=lambda k: (d[k], path[k]))
        r = path[i]
        brs = []
        if i > 0:
            brs.append(half(path, i, -1, lvl))
        if i < len(path) - 1:
            brs.append(half(path, i, 1, lvl))
        brs.sort(key=lambda b: b.tip)
        candidates.append(Candidate(lvl, r, tuple(pos[r]), tuple(brs), "chain", carried[r]))  # type: ignore[arg-type]
        if lvl == 1:
            notes.append(f"shape of joint {r} is a single chain: one candidate, rooted at its joint "
                         f"nearest the centre, with the two ends as branches")
        for v in path:
            alive[v] = False
        roots.append(r)

    while frontier and (max_levels is None or level < max_levels):
        level += 1
        touched: dict[int, None] = {}
        for leaf in frontier:
            if not alive[leaf] or len(adj[leaf]) != 1:
                continue
            (cur, total), = adj[leaf].items()
            prev = leaf
            chain: list[int] = []
            while len(adj[cur]) == 2:
                chain.append(cur)
                a, b = adj[cur]
                nxt = b if a == prev else a
                total += adj[cur][nxt]
                prev, cur = cur, nxt
            if len(adj[cur]) == 1:
                finish_chain([leaf] + chain + [cur], level)
                continue
            if chain:
                end = _step_two_end(leaf, chain, adj, pos, carried)
                if end is not None:
                    pos[leaf] = list(end)
                for c in chain:
                    alive[c] = False
                    adj[c] = {}
                del adj[cur][chain[-1]]
                chain.reverse()
                path_of[leaf] = tuple(chain)
            else:
                path_of[leaf] = ()
            # The removed length now lives in the leaf, so the new edge carries none.
            adj[cur][leaf] = 0.0
            adj[leaf] = {cur: 0.0}
            carried[leaf] += total
            touched[cur] = None
        last = max_levels is not None and level >= max_levels
        found = []
        for v in touched:
            if not alive[v] or len(adj[v]) < 3:
                continue
            leaves = [u for u in adj[v] if len(adj[u]) == 1]
            if len(adj[v]) - len(leaves) <= 1:
                found.append((v, leaves))
        frontier = []
        for v, leaves in found:
            brs = sorted((Branch((v,) + path_of[u] + (u,), tuple(pos[u]), carried[u]) for u in leaves),  # type: ignore[arg-type]
                         key=lambda b: b.tip)
            candidates.append(Candidate(level, v, tuple(pos[v]), tuple(brs)))  # type: ignore[arg-type]
            w_sum = sum(carried[u] for u in leaves)
            if w_sum > 0 and not last:  # the collapsed position only matters to a next level
                pos[v] = [sum(carried[u] * pos[u][k] for u in leaves) / w_sum for k in range(3)]
            carried[v] = w_sum
            for u in leaves:
                alive[u] = False
                adj[u] = {}
                del adj[v][u]
            if adj[v]:
                frontier.append(v)
            else:
                alive[v] = False
                roots.append(v)
    if max_levels is None and any(alive):
        raise UserError("the skeleton is not a tree (a part never reduces to leaves)")
    size = np.bincount(label, minlength=n)
    roots.sort(key=lambda r: (-int(size[label[r]]), r))
    candidates.sort(key=lambda k: (k.level, k.root))
    return candidates, roots, notes
