"""Independent checks of a triangle mesh for the modeling tests: self-intersections between
triangles that share no corner, and the generalised winding number (inside = 1, outside = 0)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _segments_hit_triangles(p0, p1, a, b, c, eps=1e-12):
    """(N,) bool: segment p0→p1 crosses triangle abc strictly inside both (Möller–Trumbore)."""
    d = p1 - p0
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > eps * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p0 - a
    u = inv * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = inv * np.einsum("ij,ij->i", d, q)
    t = inv * np.einsum("ij,ij->i", e2, q)
    tol = 1e-9
    return ok & (u > tol) & (v > tol) & (u + v < 1 - tol) & (t > tol) & (t < 1 - tol)


def self_intersections(vertices, triangles) -> int:
    """How many pairs of triangles that share no corner intersect (an edge of one passing
    through the other). 0 for a mesh without self-intersections."""
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    cen = v[t].mean(axis=1)
    rad = np.linalg.norm(v[t] - cen[:, None], axis=2).max(axis=1)
    pairs = cKDTree(cen).query_pairs(2.0 * rad.max(), output_type="ndarray")
    if not len(pairs):
        return 0
    i, j = pairs[:, 0], pairs[:, 1]
    near = np.linalg.norm(cen[i] - cen[j], axis=1) <= rad[i] + rad[j]
    i, j = i[near], j[near]
    shared = (t[i][:, :, None] == t[j][:, None, :]).any(axis=(1, 2))
    i, j = i[~shared], j[~shared]
    hit = np.zeros(len(i), bool)
    for x, y in ((i, j), (j, i)):
        a, b, c = v[t[y, 0]], v[t[y, 1]], v[t[y, 2]]
        for k in range(3):
            p0, p1 = v[t[x, k]], v[t[x, (k + 1) % 3]]
            hit |= _segments_hit_triangles(p0, p1, a, b, c)
    return int(hit.sum())


def winding_numbers(points, vertices, triangles) -> np.ndarray:
    """(N,) generalised winding number of each point (Jacobson et al. 2013): the solid angle
    the outward-facing mesh subtends at the point over 4π."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    out = np.empty(len(p))
    for n, x in enumerate(p):
        a, b, c = v[t[:, 0]] - x, v[t[:, 1]] - x, v[t[:, 2]] - x
        la, lb, lc = (np.linalg.norm(y, axis=1) for y in (a, b, c))
        num = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la \
            + np.einsum("ij,ij->i", c, a) * lb
        out[n] = 2.0 * np.arctan2(num, den).sum() / (4.0 * np.pi)
    return out


def dihedral_angles(vertices, triangles) -> np.ndarray:
    """(E,) degrees between the normals of the two triangles at each interior edge of a
    closed, consistently oriented mesh: 0 where the surface is flat across the edge."""
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    face = np.tile(np.arange(len(t)), 3)
    key = np.minimum(e[:, 0], e[:, 1]) * len(v) + np.maximum(e[:, 0], e[:, 1])
    order = np.argsort(key, kind="stable")
    k = key[order]
    pair = np.nonzero(k[1:] == k[:-1])[0]
    a, b = face[order][pair], face[order][pair + 1]
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", fn[a], fn[b]), -1.0, 1.0)))
