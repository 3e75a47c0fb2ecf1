"""Hierarchical skeleton abstraction (paper §4.1, DESIGN §4 "Skeleton abstraction"): the LOD
hierarchy of a target, cached per skeleton, and (re-exported from ``systems.matching.abstraction_source``)
the one-step simplification of a source.

The level loop and its choices are described in ``systems.matching.abstraction_core``; this module is
where the rest of the engine imports them from.
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

from animesh.engine.errors import UserError
from animesh.systems.matching.abstraction_core import (
    Branch,
    Candidate,
    Hierarchy,
    SourceShape,
    check_tree,
    edges_from_parent,
    run_abstraction,
)
from animesh.systems.matching.abstraction_source import simplify_source

__all__ = ["Branch", "Candidate", "Hierarchy", "SourceShape", "edges_from_parent", "abstract_tree",
           "content_key", "hierarchy_for", "clear_cache", "simplify_source"]


def _prepare(positions, parent=None, edges=None) -> tuple[np.ndarray, np.ndarray]:
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3 or len(positions) == 0:
        raise UserError(f"joint positions must be (N, 3) with N ≥ 1, got {positions.shape}")
    if not np.all(np.isfinite(positions)):
        raise UserError("joint positions contain NaN or infinity")
    n = len(positions)
    if edges is None:
        parent = np.asarray(parent, dtype=np.int64).reshape(-1)
        if parent.shape != (n,):
            raise UserError(f"parent array has {parent.shape[0]} entries for {n} joints")
        check_tree(parent, n)
        edges = edges_from_parent(parent)
    else:
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if len(edges) and (edges.min() < 0 or edges.max() >= n):
            raise UserError(f"an edge names a joint outside 0…{n - 1}")
    return positions, edges


def abstract_tree(positions, parent=None, *, edges=None) -> Hierarchy:
    """LOD hierarchy of a tree (or forest) given by ``positions`` (N, 3) float64 and either a
    ``parent`` array (N,) (direction ignored) or undirected ``edges`` (E, 2). No cache."""
    positions, edges = _prepare(positions, parent, edges)
    candidates, roots, notes = run_abstraction(positions, edges, None)
    if len(positions) == 1:
        notes.append("target has a single joint: nothing to match")
    return Hierarchy(len(positions), candidates, roots, notes)


_CACHE: OrderedDict[str, Hierarchy] = OrderedDict()
_CACHE_SIZE = 16


def content_key(positions, parent) -> str:
    """Hash of a skeleton's topology and joint positions: equal keys, equal hierarchies."""
    h = hashlib.blake2b(digest_size=16)
    h.update(np.ascontiguousarray(parent, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(positions, dtype=np.float64).tobytes())
    return h.hexdigest()


def hierarchy_for(positions, parent) -> Hierarchy:
    """Cached :func:`abstract_tree`: rebuilt only when topology or positions change."""
    key = content_key(positions, parent)
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    h = abstract_tree(positions, parent)
    h.key = key
    _CACHE[key] = h
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return h


def clear_cache() -> None:
    _CACHE.clear()

