"""Constructed trees shared by the matching benchmark and the matching tests."""
from __future__ import annotations

import numpy as np

__all__ = ["random_tree", "bone_length", "tree_from_paths", "mirror_across_screen"]


def random_tree(n: int, seed: int = 0, chain_bias: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """A random tree with both long chains and branchy parts: parent (n,) int64, positions (n, 3)
    float64. Joint i hangs off joint i-1 with probability ``chain_bias``, else off a random
    earlier joint, one standard-normal step away."""
    rng = np.random.default_rng(seed)
    parent = np.full(n, -1, np.int64)
    pos = np.zeros((n, 3))
    for i in range(1, n):
        parent[i] = i - 1 if rng.random() < chain_bias else int(rng.integers(0, i))
        pos[i] = pos[parent[i]] + rng.normal(size=3)
    return parent, pos


def bone_length(parent, pos) -> float:
    """Sum of the bone lengths of a tree: parent (N,), pos (N, 3)."""
    parent = np.asarray(parent)
    c = np.nonzero(parent >= 0)[0]
    return float(np.linalg.norm(pos[c] - pos[parent[c]], axis=1).sum())


def tree_from_paths(paths, points):
    """(names, parent (N,), positions (N, 3) float64) of the tree made of root→tip ``paths`` of
    named points (``points``: name → xyz); joints in order of first appearance."""
    names: list[str] = []
    parent: list[int] = []
    for path in paths:
        for a, b in zip([None] + path[:-1], path):
            if b in names:
                continue
            names.append(b)
            parent.append(-1 if a is None else names.index(a))
    return names, np.array(parent), np.array([points[n] for n in names], float)


def mirror_across_screen(positions, right) -> np.ndarray:
    """Positions (N, 3) reflected in the plane through the origin perpendicular to the screen's
    ``right`` axis (3,): what a mirror shows of them, seen with that camera."""
    r = np.asarray(right, np.float64)
    r = r / np.linalg.norm(r)
    p = np.asarray(positions, np.float64)
    return p - 2.0 * np.outer(p @ r, r)
