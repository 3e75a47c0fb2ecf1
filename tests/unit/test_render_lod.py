"""The display level of detail (systems.render.lod): fewer vertices, each an original one (so
skinned with its own weights), the surface kept, and the level chosen by size on screen."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from animesh.systems.render.lod import MeshLevels, decimate, level_with


def sphere(n=40):
    u, v = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, 2 * n, endpoint=False), indexing="ij")
    pts = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    idx = np.arange(n * 2 * n).reshape(n, 2 * n)
    a, b = idx[:-1], np.roll(idx, -1, axis=1)[:-1]
    c, d = idx[1:], np.roll(idx, -1, axis=1)[1:]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])
    return pts, tris


def test_a_level_keeps_original_vertices_and_the_shape_with_fewer_of_them(small_squid):
    skin = small_squid.skin
    lev = level_with(skin.rest_vertices, skin.triangles, 0.25)
    V = skin.vertex_count
    assert 0.15 * V < lev.vertex_count < 0.35 * V
    assert np.all(np.diff(np.sort(lev.keep)) > 0) and lev.keep.max() < V
    assert lev.triangles.min() >= 0 and lev.triangles.max() < lev.vertex_count
    t = lev.triangles
    assert np.all((t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2]))
    # every full-mesh vertex is near the decimated surface's vertices (the shape holds)
    kept = skin.rest_vertices[lev.keep]
    size = np.linalg.norm(np.ptp(skin.rest_vertices, axis=0))
    d = np.min(np.linalg.norm(skin.rest_vertices[::7, None] - kept[None], axis=2), axis=1)
    assert d.max() < 0.06 * size


def test_the_level_follows_the_size_on_screen():
    pts, tris = sphere()
    levels = MeshLevels(pts, tris)
    counts = [lv.vertex_count for lv in levels.levels]
    assert counts == sorted(counts, reverse=True) and counts[-1] < 0.2 * len(pts)
    assert levels.choose(len(pts) * 12.0 * 2) is None                 # big on screen: the full mesh
    assert levels.choose(counts[0] * 12.0).vertex_count == counts[0]  # half the pixels: the first level
    assert levels.choose(10.0) is levels.levels[-1]                   # tiny: the coarsest


@settings(max_examples=30, deadline=None)
@given(hs.floats(0.02, 1.0))
def test_any_cell_gives_a_valid_mesh_on_the_kept_vertices(cell):
    pts, tris = sphere(16)
    lev = decimate(pts, tris, cell)
    if lev.vertex_count:
        assert lev.triangles.max() < lev.vertex_count and lev.keep.max() < len(pts)
        used = np.unique(lev.triangles)
        assert len(used) == lev.vertex_count  # no vertex kept that no triangle uses
    with pytest.raises(ValueError):
        decimate(pts, tris, 0.0)
