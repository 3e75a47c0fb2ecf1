"""A display level of detail for a skinned mesh: fewer vertices for a character drawn small.

:func:`decimate` clusters the rest mesh's vertices on a grid and keeps one original vertex per
cell (the first), so each kept vertex is skinned exactly as in the full mesh (its own joints
and weights: the skin system's output row of that vertex), and the triangles are remapped onto
the kept ones, those that collapse dropped. :class:`MeshLevels` holds a few levels (about ½, ¼,
⅛ of the vertices) and picks one for the size the character takes on screen. A software
rasterizer (llvmpipe) shades vertices on one core, so a small character with 24 k vertices
costs as much as a large one; the level keeps that cost in proportion to its pixels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PIXELS_PER_VERTEX = 12.0     # on screen, a vertex per this many pixels of the character's box is plenty
LEVEL_SHARES = (0.5, 0.25, 0.125)


@dataclass
class Level:
    """keep : (K,) int64 indices of the full mesh's vertices kept; triangles : (T', 3) int32
    into ``keep``."""

    keep: np.ndarray
    triangles: np.ndarray

    @property
    def vertex_count(self) -> int:
        return int(len(self.keep))


def decimate(vertices, triangles, cell: float) -> Level:
    """Cluster ``vertices`` (V, 3) on a grid of ``cell`` (> 0, same units): one vertex per
    occupied cell (the lowest index in it), ``triangles`` (T, 3) remapped onto them, those
    with two corners in one cell and repeats dropped."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    t = np.asarray(triangles, np.int64).reshape(-1, 3)
    if not cell > 0:
        raise ValueError(f"cell must be > 0, got {cell}")
    if len(v) == 0:
        return Level(np.zeros(0, np.int64), np.zeros((0, 3), np.int32))
    q = np.floor((v - v.min(axis=0)) / cell).astype(np.int64)
    dims = q.max(axis=0) + 1
    key = (q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    tt = inverse[t]
    ok = (tt[:, 0] != tt[:, 1]) & (tt[:, 1] != tt[:, 2]) & (tt[:, 0] != tt[:, 2])
    tt = tt[ok]
    if len(tt):
        # the same triangle from several original ones (any rotation of its corners) once
        canon = np.sort(tt, axis=1)
        _, uniq = np.unique(canon, axis=0, return_index=True)
        tt = tt[np.sort(uniq)]
    used = np.unique(tt.reshape(-1)) if len(tt) else np.zeros(0, np.int64)
    remap = np.full(len(first), -1, np.int64)
    remap[used] = np.arange(len(used))
    return Level(first[used].astype(np.int64), remap[tt].astype(np.int32).reshape(-1, 3))


def level_with(vertices, triangles, share: float, tries: int = 12) -> Level:
    """The decimation whose vertex count is nearest ``share`` × V (a search over the cell)."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    size = float(np.linalg.norm(np.ptp(v, axis=0))) if len(v) else 1.0
    want = max(int(share * len(v)), 4)
    lo, hi = size * 1e-4, size
    best = None
    for _ in range(tries):
        cell = np.sqrt(lo * hi)
        lev = decimate(v, triangles, cell)
        if best is None or abs(lev.vertex_count - want) < abs(best.vertex_count - want):
            best = lev
        if lev.vertex_count > want:
            lo = cell
        else:
            hi = cell
    return best


class MeshLevels:
    """The levels of one skin's rest mesh (made once), and the choice among them."""

    def __init__(self, rest_vertices, triangles, shares=LEVEL_SHARES) -> None:
        self.full_vertices = int(len(rest_vertices))
        self.levels = [level_with(rest_vertices, triangles, s) for s in shares]

    def choose(self, screen_pixels: float, pixels_per_vertex: float = PIXELS_PER_VERTEX) -> Level | None:
        """The finest level with at most ``screen_pixels / pixels_per_vertex`` vertices (None:
        the full mesh fits that budget); the coarsest when none does."""
        budget = max(float(screen_pixels), 0.0) / pixels_per_vertex
        if self.full_vertices <= budget or not self.levels:
            return None
        for lev in self.levels:
            if lev.vertex_count <= budget:
                return lev
        return self.levels[-1]
