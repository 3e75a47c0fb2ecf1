"""Float64 numpy twin of ``systems.kernels.matching.rank_entries``, written for clarity.

It enumerates subsets and assignments with itertools instead of the kernel's index tables, so a
test comparing the two also checks the tables."""
from __future__ import annotations

from itertools import combinations, permutations

import numpy as np

__all__ = ["rank_entries"]


def rank_entries(root_pos, tip_pos, br_off, proj, src, endon_ratio: float = 0.05):
    """root_pos (C, 3), tip_pos (B, 3), br_off (C+1,), proj (2, 3), src (m, 2) normalised.
    Returns scores (E,) float64, best_perm (E,) int64 (index into ``permutations(range(m))``),
    endon (B,) bool, degenerate (C,) bool; entries ordered by candidate, then subsets in
    lexicographic order (candidates with fewer than m branches have none)."""
    root_pos = np.asarray(root_pos, np.float64)
    tip_pos = np.asarray(tip_pos, np.float64)
    proj = np.asarray(proj, np.float64)
    src = np.asarray(src, np.float64)
    m = len(src)
    perms = list(permutations(range(m)))
    scores, best, endon, degenerate = [], [], [], []
    for c in range(len(root_pos)):
        d3 = tip_pos[br_off[c]:br_off[c + 1]] - root_pos[c]
        v = d3 @ proj.T
        l2 = np.linalg.norm(v, axis=1)
        l3 = np.linalg.norm(d3, axis=1)
        endon.extend((l2 <= endon_ratio * l3).tolist())
        longest = l2.max() if len(l2) else 0.0
        bad = not (longest > 1e-12 * (l3.max() if len(l3) else 0.0))
        degenerate.append(bad)
        v = np.zeros_like(v) if bad else v / longest
        for subset in combinations(range(len(v)), m):
            totals = [sum(float(src[i] @ v[subset[p[i]]]) for i in range(m)) for p in perms]
            k = int(np.argmax(totals))
            scores.append(totals[k])
            best.append(k)
    return (np.array(scores, np.float64), np.array(best, np.int64),
            np.array(endon, bool), np.array(degenerate, bool))
