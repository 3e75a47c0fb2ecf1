"""Procedural mesh helpers: closed tubes along curves, bodies of revolution, ellipsoids, and a
boolean union that welds closed parts into one watertight, manifold mesh.

Every part is closed and wound counter-clockwise seen from outside (outward normals), because
the union (manifold3d) rejects open or inverted inputs.
"""
from __future__ import annotations

import numpy as np

from animesh.engine.errors import UserError
from animesh.systems.editing.mesh import closed_manifold


def arc_resample(s: np.ndarray, r: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Resample a profile ``r(s)`` (both (M,) float64, densely sampled) at ``n`` points evenly
    spaced by arc length in the (s, r) plane, so rounded caps where r drops to 0 get as many
    rings as straight stretches of the same length. Returns (s (n,), r (n,)) float64."""
    s = np.asarray(s, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    seg = np.hypot(np.diff(s), np.diff(r))
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, arc[-1], int(n))
    return np.interp(t, arc, s), np.interp(t, arc, r)


def transport_frames(centres: np.ndarray, normal0=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotation-minimising frames along a polyline ``centres`` (N, 3) float64.

    Returns tangents T, normals N, binormals B, each (N, 3) float64 with N × B = T, so a tube's
    rings do not twist along the curve (a twist would shear the quads)."""
    c = np.asarray(centres, dtype=np.float64)
    t = np.gradient(c, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    n = np.empty_like(c)
    if normal0 is None:
        # Any vector not parallel to the first tangent seeds the frame.
        seed = np.eye(3)[int(np.argmin(np.abs(t[0])))]
    else:
        seed = np.asarray(normal0, dtype=np.float64)
    prev = seed - np.dot(seed, t[0]) * t[0]
    prev /= np.linalg.norm(prev)
    n[0] = prev
    for i in range(1, len(c)):
        # Projecting the previous normal onto the new normal plane is the discrete parallel
        # transport; enough for curves sampled densely compared with their curvature.
        v = prev - np.dot(prev, t[i]) * t[i]
        nv = np.linalg.norm(v)
        prev = v / nv if nv > 1e-12 else prev
        n[i] = prev
    b = np.cross(t, n)
    return t, n, b


def tube(centres: np.ndarray, radii: np.ndarray, segments: int, normal0=None):
    """A closed tube around the polyline ``centres`` (N, 3) with ring radii ``radii`` (N,).

    The first and last radius must be 0: those samples become single pole vertices, closing the
    tube. Returns (vertices (V, 3) float64, triangles (T, 3) int32, directions (V, 3) float64:
    each vertex's unit offset from its ring centre, the tangent at the poles)."""
    c = np.asarray(centres, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    if len(c) < 3 or r[0] != 0.0 or r[-1] != 0.0 or np.any(r[1:-1] <= 0.0):
        raise ValueError("a tube needs at least 3 samples, zero radius at both ends and positive radii between")
    m = int(segments)
    t, n, b = transport_frames(c, normal0)
    theta = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False)
    ring = c.shape[0] - 2
    dirs = (np.cos(theta)[None, :, None] * n[1:-1, None, :]
            + np.sin(theta)[None, :, None] * b[1:-1, None, :])          # (ring, m, 3)
    body = c[1:-1, None, :] + r[1:-1, None, None] * dirs
    verts = np.concatenate([c[:1], body.reshape(-1, 3), c[-1:]])
    dirs_all = np.concatenate([-t[:1], dirs.reshape(-1, 3), t[-1:]])

    idx = 1 + np.arange(ring * m).reshape(ring, m)
    a = idx[:-1]
    bb = np.roll(idx[:-1], -1, axis=1)
    cc = idx[1:]
    d = np.roll(idx[1:], -1, axis=1)
    # Winding (theta step, then s step) makes (p1 - p0) × (p2 - p0) point outward.
    quads = np.concatenate([np.stack([a, bb, cc], -1).reshape(-1, 3),
                            np.stack([bb, d, cc], -1).reshape(-1, 3)])
    first = idx[0]
    last = idx[-1]
    end = len(verts) - 1
    cap0 = np.stack([np.zeros(m, dtype=np.int64), np.roll(first, -1), first], -1)
    cap1 = np.stack([last, np.roll(last, -1), np.full(m, end)], -1)
    tris = np.concatenate([cap0, quads, cap1]).astype(np.int32)
    return verts, tris, dirs_all


def ellipsoid(centre, radii, rings: int, segments: int):
    """Closed ellipsoid with semi-axes ``radii`` (3,) along x, y, z, poles on ±y.
    Returns (vertices, triangles, directions) like :func:`tube`."""
    phi = np.linspace(0.0, np.pi, int(rings))
    y = -np.cos(phi)
    r = np.sin(phi)
    r[0] = r[-1] = 0.0
    centres = np.stack([np.zeros_like(y), y, np.zeros_like(y)], -1)
    v, tri, d = tube(centres, r, segments, normal0=(1.0, 0.0, 0.0))
    radii = np.asarray(radii, dtype=np.float64)
    return v * radii + np.asarray(centre, dtype=np.float64), tri, d


def signed_volume(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """Volume enclosed by a closed mesh; positive when its normals point outward."""
    v = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3) float64 of a mesh wound outward."""
    v = np.asarray(vertices, dtype=np.float64)
    tri = np.asarray(triangles)
    fn = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, tri[:, k], fn)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return out / np.where(norm > 0.0, norm, 1.0)


def union(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Boolean union of closed parts [(vertices (V, 3), triangles (T, 3)), ...] into one
    watertight, manifold mesh. Returns (vertices (V, 3) float64, triangles (T, 3) int32)."""
    import manifold3d as m3d

    solids = []
    for k, (v, tri) in enumerate(parts):
        solid = closed_manifold(v, tri)
        if solid is None:
            raise UserError(f"mesh part {k} is not a closed manifold")
        solids.append(solid)
    out = m3d.Manifold.batch_boolean(solids, m3d.OpType.Add).to_mesh()
    verts = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    return verts, np.asarray(out.tri_verts, dtype=np.int32)
