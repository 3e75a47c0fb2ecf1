"""The match-ranking kernel (paper §4.2, DESIGN §4 "Match ranking"): one call scores every
(candidate, m-subset) entry of every level.

Inputs are flat: candidate roots and abstracted branch endpoints in world space, the 2×3
screen projection, the normalised 2D source vectors, and precomputed index tables (subsets of
each branch count n, permutations of m). Each candidate is projected, translated to its root and
scaled so its longest projected branch has length 1 inside the kernel, because the view changes
every tick while the hierarchy does not.
"""
from __future__ import annotations

import numpy as np

from engine.jit import njit, register_warmup

ENDON_RATIO = 0.05  # projected / 3D length below this: the branch points (almost) at the camera


@njit
def _kernel(root_pos, tip_pos, br_off, proj, src, comb, comb_off, perms, entry_off, endon_ratio,
            scores, best_perm, endon, degenerate):
    c_count = root_pos.shape[0]
    m = src.shape[0]
    f_count = perms.shape[0]
    max_n = 0
    for c in range(c_count):
        k = br_off[c + 1] - br_off[c]
        if k > max_n:
            max_n = k
    vx = np.empty(max_n)
    vy = np.empty(max_n)
    dots = np.empty((m, max(max_n, 1)))
    for c in range(c_count):
        b0 = br_off[c]
        n = br_off[c + 1] - b0
        longest = 0.0
        longest3 = 0.0
        for k in range(n):
            dx = tip_pos[b0 + k, 0] - root_pos[c, 0]
            dy = tip_pos[b0 + k, 1] - root_pos[c, 1]
            dz = tip_pos[b0 + k, 2] - root_pos[c, 2]
            x = proj[0, 0] * dx + proj[0, 1] * dy + proj[0, 2] * dz
            y = proj[1, 0] * dx + proj[1, 1] * dy + proj[1, 2] * dz
            vx[k] = x
            vy[k] = y
            l2 = np.sqrt(x * x + y * y)
            l3 = np.sqrt(dx * dx + dy * dy + dz * dz)
            endon[b0 + k] = l2 <= endon_ratio * l3
            if l2 > longest:
                longest = l2
            if l3 > longest3:
                longest3 = l3
        # Relative test so that the verdict does not depend on the target's units.
        degenerate[c] = not (longest > 1e-12 * longest3)
        inv = 0.0 if degenerate[c] else 1.0 / longest
        for k in range(n):
            vx[k] *= inv
            vy[k] *= inv
        e0 = entry_off[c]
        e1 = entry_off[c + 1]
        if e1 == e0:
            continue
        for i in range(m):
            for k in range(n):
                dots[i, k] = src[i, 0] * vx[k] + src[i, 1] * vy[k]
        t0 = comb_off[n]
        for j in range(e1 - e0):
            row = t0 + j
            best = -np.inf
            bp = 0
            for p in range(f_count):
                s = 0.0
                for i in range(m):
                    s += dots[i, comb[row, perms[p, i]]]
                if s > best:
                    best = s
                    bp = p
            scores[e0 + j] = best
            best_perm[e0 + j] = bp


def rank_entries(root_pos, tip_pos, br_off, proj, src, comb, comb_off, perms, entry_off,
                 endon_ratio: float = ENDON_RATIO):
    """Score every (candidate, subset) entry.

    root_pos (C, 3), tip_pos (B, 3) float64; br_off (C+1,) int64 branch offsets; proj (2, 3)
    float64 screen rows; src (m, 2) float64 normalised source vectors; comb (T, m) int64 subsets
    (rows of branch count n start at comb_off[n]); perms (m!, m) int64; entry_off (C+1,) int64.
    Returns scores (E,) float64 (best assignment), best_perm (E,) int64 (row of ``perms``: source
    branch i pairs with subset element perms[p, i]), endon (B,) bool, degenerate (C,) bool."""
    root_pos = np.ascontiguousarray(root_pos, np.float64)
    tip_pos = np.ascontiguousarray(tip_pos, np.float64)
    br_off = np.ascontiguousarray(br_off, np.int64)
    entry_off = np.ascontiguousarray(entry_off, np.int64)
    c = root_pos.shape[0]
    if br_off.shape != (c + 1,) or entry_off.shape != (c + 1,) or tip_pos.shape[0] != br_off[-1]:
        raise ValueError("rank_entries: candidate arrays disagree on the candidate or branch count")
    src = np.ascontiguousarray(src, np.float64)
    e = int(entry_off[-1])
    scores = np.empty(e)
    best_perm = np.zeros(e, np.int64)
    endon = np.zeros(tip_pos.shape[0], np.bool_)
    degenerate = np.zeros(c, np.bool_)
    _kernel(root_pos, tip_pos, br_off, np.ascontiguousarray(proj, np.float64), src,
            np.ascontiguousarray(comb, np.int64), np.ascontiguousarray(comb_off, np.int64),
            np.ascontiguousarray(perms, np.int64), entry_off, float(endon_ratio),
            scores, best_perm, endon, degenerate)
    return scores, best_perm, endon, degenerate


def _warm() -> None:
    root = np.zeros((1, 3))
    tips = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    comb = np.array([[0, 1], [0, 2], [1, 2]], np.int64)
    comb_off = np.array([0, 0, 0, 0], np.int64)
    perms = np.array([[0, 1], [1, 0]], np.int64)
    rank_entries(root, tips, np.array([0, 3]), np.eye(3)[:2], np.eye(2), comb, comb_off, perms,
                 np.array([0, 3]))


register_warmup("matching.rank_entries", _warm)
