"""The source side of matching (paper §4.1, DESIGN §4): one step of the abstraction, for any
source topology (Kinect 20/25/32 joints, a Leap hand, any BVH skeleton), with the choice of the
joints that take part."""
from __future__ import annotations

from collections import OrderedDict

import numpy as np

from animesh.engine.errors import UserError
from animesh.systems.matching.abstraction_core import (
    Branch,
    Candidate,
    SourceShape,
    check_tree,
    edges_from_parent,
    run_abstraction,
    tree_components,
)

__all__ = ["simplify_source"]


_TOPOLOGY: OrderedDict[bytes, tuple] = OrderedDict()


def _source_topology(parent: np.ndarray, mask: np.ndarray):
    """The part of a source that takes part, from its parent array and the (J,) bool mask of
    joints with positions that were chosen: (keep (K,) original indices, local edges (E, 2),
    component label (K,), note or ""). Cached: a live source sends the same topology and mostly
    the same mask every frame, and these checks cost more than the step itself."""
    key = parent.tobytes() + b"|" + mask.tobytes()
    hit = _TOPOLOGY.get(key)
    if hit is not None:
        _TOPOLOGY.move_to_end(key)
        return hit
    j = len(parent)
    keep = np.nonzero(mask)[0]
    if len(keep) < 2:
        raise UserError("the source needs at least two joints with positions to match")
    check_tree(parent, j)
    e = edges_from_parent(parent)
    e = e[mask[e[:, 0]] & mask[e[:, 1]]]
    local = -np.ones(j, dtype=np.int64)
    local[keep] = np.arange(len(keep))
    le = local[e]
    label = tree_components(len(keep), le)
    sizes = np.bincount(label, minlength=len(keep))
    note = ""
    if int((sizes > 0).sum()) > 1:
        best = int(np.argmax(sizes))  # first maximum: the part with the lowest joint index
        note = (f"source joints split into {int((sizes > 0).sum())} parts; using the largest "
                f"({int(sizes[best])} joints)")
        keep = keep[label == best]
        local[:] = -1
        local[keep] = np.arange(len(keep))
        le = local[e]
        le = le[(le[:, 0] >= 0) & (le[:, 1] >= 0)]
        label = np.zeros(len(keep), np.int64)
    if len(keep) < 2:
        raise UserError("the source needs at least two connected joints to match")
    for a in (keep, le, label):
        a.setflags(write=False)  # shared by every frame that hits the cache
    out = (keep, le, label, note)
    _TOPOLOGY[key] = out
    while len(_TOPOLOGY) > 64:
        _TOPOLOGY.popitem(last=False)
    return out


def simplify_source(positions, parent, names=None, joints=None, root=None) -> SourceShape:
    """One step of the abstraction for a source.

    positions : (J, 3) float64 world positions (rows with NaN do not take part);
    parent : (J,) parent array; names : J joint names (needed when ``joints`` names joints);
    joints : the joints that take part (names or indices), None for all. The induced sub-forest
    is used; if it splits, the largest part (most joints, then lowest index) and a note.
    When the first step yields several sub-trees, the longest one (the sum of its branches'
    lengths: a body's hips rather than a hand's many finger joints; then the one covering most
    joints, then the lowest root index) is the source and a note names the others.
    root : a joint (name or index) that roots the source when it simplifies to a chain and the
    joint is one of the chain's inner nodes (None: the node nearest the centre, as DESIGN says)."""
    positions = np.asarray(positions, dtype=np.float64)
    parent = np.asarray(parent, dtype=np.int64).reshape(-1)
    j = len(parent)
    if positions.shape != (j, 3):
        raise UserError(f"source positions {positions.shape} do not fit {j} joints")
    notes: list[str] = []
    mask = np.all(np.isfinite(positions), axis=1)
    if not np.all(mask):
        notes.append(f"{int(j - mask.sum())} source joints have no position data and are left out")
    if joints is not None:
        want = np.zeros(j, dtype=bool)
        for q in joints:
            if isinstance(q, (int, np.integer)):
                if not 0 <= int(q) < j:
                    raise UserError(f"source joint index {int(q)} is outside 0…{j - 1}")
                want[int(q)] = True
            else:
                if names is None or q not in names:
                    raise UserError(f"source has no joint named {q!r}")
                want[list(names).index(q)] = True
        mask &= want
    keep, le, label, split = _source_topology(parent, mask)
    if split:
        notes.append(split)
    chain_root = None
    if root is not None:
        r = root if isinstance(root, (int, np.integer)) else (list(names).index(root) if names is not None
                                                                and root in names else None)
        if r is None:
            raise UserError(f"source has no joint named {root!r}")
        hit = np.nonzero(keep == int(r))[0]
        chain_root = int(hit[0]) if len(hit) else None
    cands, _roots, _n = run_abstraction(positions[keep], le, 1, label, chain_root=chain_root)
    if not cands:
        raise UserError("the source simplifies to nothing (internal error: no candidate at level 1)")

    def covered(k: Candidate) -> int:
        return 1 + sum(len(b.joints) - 1 for b in k.branches)

    cands.sort(key=lambda k: (-round(sum(b.length for b in k.branches), 9), -covered(k), k.root))
    best = cands[0]
    g = keep.tolist()
    if len(cands) > 1:
        others = ", ".join(_jname(names, g[k.root]) for k in cands[1:4])
        notes.append(f"source simplifies to {len(cands)} sub-trees; using the one at "
                     f"{_jname(names, g[best.root])} (others: {others}{'…' if len(cands) > 4 else ''}); "
                     f"choose with --source-joints")
    brs = tuple(Branch(tuple(g[i] for i in b.joints), b.end, b.length) for b in best.branches)
    if best.kind == "chain":
        notes.append(f"source is a single chain: rooted at {_jname(names, g[best.root])} with its two ends as branches")
    return SourceShape(g[best.root], best.root_position, brs, tuple(g), tuple(notes))


def _jname(names, i: int) -> str:
    return repr(names[i]) if names is not None else f"joint {i}"
