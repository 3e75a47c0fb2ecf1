"""The next-best pairing of a ranked entry's branches (DESIGN §4 "Match ranking", runner-ups).

An entry is one subset of a candidate's branches, scored by its best assignment of source
branches to those branches. A target with few sub-trees that fit the source (a skeleton matched
with its own full body: one candidate, one subset) ranks fewer entries than a person asks for,
and the only alternatives that still bind are the same branches paired another way. The one a
person most often wants is the other side: the source seen without the mirror where it was
mirrored (a file played onto the rig it was made for, left driving left), or with it where it
was not. :func:`runner_up_pairing` scores every assignment of one entry exactly as
``systems.kernels.matching`` does and returns that one, or, where the other side pairs the
branches as the entry already does (a symmetric source), the next-best pairing as seen.

Arrays: root_pos (C, 3), tip_pos (B, 3), branch_offsets (C+1,) as on a ``Hierarchy``; proj (2, 3)
float64; src (m, 2) the source's normalised screen vectors and unit (m, 2) their unit directions
(zero rows: seen end-on), as ``rank`` computes them.
"""
from __future__ import annotations

import numpy as np

from animesh.systems.kernels.matching import ENDON_RATIO, TIE
from animesh.systems.matching.views import mirror_screen

LABELS = {"other side": "the same branches, the performer's other side",
          "next best": "the same branches, the next-best pairing"}
"""What a person is shown for a ``Match.runner_up`` kind."""


def candidate_vectors(root_pos, tip_pos, branch_offsets, c: int, proj) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) screen vectors of candidate ``c``'s branches scaled so its longest has length 1,
    and (n, 2) their unit directions (zero rows: seen end-on or of no length)."""
    b0, b1 = int(branch_offsets[c]), int(branch_offsets[c + 1])
    d3 = np.asarray(tip_pos[b0:b1], np.float64) - np.asarray(root_pos[c], np.float64)
    v = d3 @ np.asarray(proj, np.float64).T
    l2 = np.linalg.norm(v, axis=1)
    l3 = np.linalg.norm(d3, axis=1)
    ok = (l2 > ENDON_RATIO * l3) & (l2 > 0)
    unit = np.zeros_like(v)
    unit[ok] = v[ok] / l2[ok, None]
    longest = float(l2.max()) if len(l2) else 0.0
    if not longest > 1e-12 * (float(l3.max()) if len(l3) else 0.0):
        return np.zeros_like(v), unit
    return v / longest, unit


def ranked_pairings(v, u, subset, src, unit, perms: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every assignment of the source's m branches to ``subset`` (m candidate branch indices) of
    a candidate whose branches are ``v``, ``u`` (:func:`candidate_vectors`): (P,) permutation
    indices best first, with (P,) scores and (P,) length errors by permutation index. ``perms``
    (P, m) int64, row p pairing source branch i with ``subset[perms[p, i]]``. Ordering as the
    kernel's: score descending (within ``TIE`` equal), then the smaller length error, then the
    first."""
    paired = np.asarray(subset, np.int64)[perms]           # (P, m) candidate branch per source branch
    scores = np.einsum("pmk,mk->p", u[paired], np.asarray(unit, np.float64))
    ssd = ((v[paired] - np.asarray(src, np.float64)[None]) ** 2).sum(axis=(1, 2))
    quant = np.rint(scores / TIE).astype(np.int64)
    qssd = np.rint(ssd / TIE).astype(np.int64)
    return np.lexsort((np.arange(len(perms)), qssd, -quant)), scores, ssd


def runner_up_pairing(root_pos, tip_pos, branch_offsets, c: int, subset, proj, src, unit,
                      perms: np.ndarray, best: int) -> tuple[int, float, float, bool] | None:
    """(permutation index, score, length error, seen the other way?) of the runner-up pairing of
    an entry whose own best is ``best``: the best pairing with the source seen the other way
    round (mirrored where it was not, not where it was; see ``systems.matching.ranking``), the
    performer's other side driving each part, when that differs from ``best``; otherwise the
    next-best pairing as seen. Scores are as the pairing is seen. None when m < 2."""
    if len(perms) < 2:
        return None
    v, u = candidate_vectors(root_pos, tip_pos, branch_offsets, c, proj)
    order, scores, ssd = ranked_pairings(v, u, subset, mirror_screen(src), mirror_screen(unit), perms)
    p = int(order[0])
    if p != int(best):
        return p, float(scores[p]), float(ssd[p]), True
    order, scores, ssd = ranked_pairings(v, u, subset, src, unit, perms)
    p = int(order[order != int(best)][0])
    return p, float(scores[p]), float(ssd[p]), False
