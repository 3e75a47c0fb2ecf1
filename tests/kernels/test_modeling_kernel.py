"""The modeling kernels (sparse LDLᵀ, nearest side, containing triangle, union of balls)
against their float64 numpy twins in systems.reference, on random inputs and a sketched part."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse
from scipy.spatial import Delaunay

from animesh.benchmarks.bench_model import star
from animesh.engine import jit
from animesh.systems import reference as ref
from animesh.systems.kernels.modeling import (Grid, best_triangle, ldl_numeric, ldl_solve, ldl_symbolic,
                                              nearest_on_sides, permuted_upper, union_ball_height,
                                              segment_min_distances)
from animesh.systems.modeling.axis import OutlineDistance
from animesh.systems.modeling.inflate import poisson
from animesh.systems.modeling.part import sketch_part
from animesh.systems.modeling.solve import spd_solver


def _factor(a):
    """The kernels' factor of a sparse SPD matrix (its upper triangle): (lp, li, lx, d, positive)."""
    upper = sparse.triu(sparse.csc_matrix(a)).tocsc()
    n = upper.shape[0]
    ap, ai = upper.indptr.astype(np.int64), upper.indices.astype(np.int64)
    parent, counts = np.empty(n, np.int64), np.empty(n, np.int64)
    nnz = ldl_symbolic(n, ap, ai, parent, counts)
    lp = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    li, lx, d = np.empty(nnz, np.int64), np.empty(nnz), np.empty(n)
    positive = ldl_numeric(n, ap, ai, upper.data.astype(np.float64), parent, lp, li, lx, d)
    return lp, li, lx, d, positive


def _mesh_laplacian(rng, n, fixed_share=0.2):
    """A planar mesh's uniform Laplacian on its free vertices (some fixed: SPD), shuffled."""
    pts = rng.random((n, 2))
    tri = Delaunay(pts).simplices
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    a = sparse.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                          shape=(n, n)).tocsr()
    a.data[:] = 1.0
    lap = (sparse.diags(np.asarray(a.sum(axis=1)).ravel()) - a).tocsr()
    free = np.sort(rng.permutation(n)[int(np.ceil(fixed_share * n)):])
    return lap[free][:, free]


@pytest.mark.parametrize("n,seed", [(4, 0), (12, 1), (60, 2), (150, 3)])
def test_ldl_matches_the_dense_twin_on_mesh_laplacians(n, seed):
    rng = np.random.default_rng(seed)
    a = _mesh_laplacian(rng, n)
    if seed % 2:                                  # and a weighted, diagonally heavier one
        a = a + sparse.diags(rng.random(a.shape[0]))
    m = a.shape[0]
    lp, li, lx, d, positive = _factor(a)
    assert positive == m
    lower = np.eye(m)
    for col in range(m):
        rows = li[lp[col]:lp[col + 1]]
        assert np.all(np.diff(rows) > 0) and np.all(rows > col)
        lower[rows, col] = lx[lp[col]:lp[col + 1]]
    t_lower, t_d = ref.ldl(a.toarray())
    np.testing.assert_allclose(d, t_d, rtol=1e-10)
    np.testing.assert_allclose(lower, t_lower, atol=1e-10)
    b = rng.normal(size=m)
    x = np.empty(m)
    ldl_solve(lp, li, lx, d, b, x)
    np.testing.assert_allclose(x, ref.ldl_solve(t_lower, t_d, b), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a @ x, b, atol=1e-9 * np.abs(b).max() * m)


def test_permuted_upper_matches_its_twin():
    rng = np.random.default_rng(4)
    a = _mesh_laplacian(rng, 80).tocsr()
    n = a.shape[0]
    rank = rng.permutation(n).astype(np.int64)
    ap, ai, ax = np.empty(n + 1, np.int64), np.empty(a.nnz, np.int64), np.empty(a.nnz)
    count = permuted_upper(n, a.indptr.astype(np.int64), a.indices.astype(np.int64), a.data, rank, ap, ai, ax)
    got = sparse.csc_matrix((ax[:count], ai[:count], ap), shape=(n, n)).toarray()
    np.testing.assert_array_equal(got, ref.permuted_upper(a.toarray(), rank))
    assert count == (a.nnz + n) // 2                # the diagonal and one of each symmetric pair


def test_ldl_reports_a_matrix_that_is_not_positive_definite():
    rng = np.random.default_rng(5)
    lap = _mesh_laplacian(rng, 40, fixed_share=0.0)        # nothing fixed: singular
    *_, positive = _factor(lap + sparse.diags(np.r_[-1.0, np.zeros(39)]))
    assert positive < 40


def test_spd_solver_solves_and_leaves_an_indefinite_matrix_to_superlu():
    rng = np.random.default_rng(6)
    a = _mesh_laplacian(rng, 300)
    b = rng.normal(size=a.shape[0])
    np.testing.assert_allclose(spd_solver(a)(b), sparse.linalg.spsolve(a.tocsc(), b), rtol=1e-9, atol=1e-12)
    shifted = (a - 2.5 * sparse.identity(a.shape[0])).tocsr()       # negative pivots: not for LDLᵀ
    x = spd_solver(shifted)(b)
    np.testing.assert_allclose(shifted @ x, b, atol=1e-8)


def test_a_sketched_parts_poisson_height_solves_its_system():
    part = sketch_part(star())
    plane = part.mesh.plane
    u = poisson(plane)
    # the same finite-element system solved by SuperLU
    p, t = plane.points, plane.triangles
    n = len(p)
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = t[:, (k + 1) % 3], t[:, (k + 2) % 3], t[:, k]
        du, dv = p[i] - p[o], p[j] - p[o]
        w = 0.5 * np.einsum("ij,ij->i", du, dv) / np.abs(du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0])
        rows += [i, j, i, j]
        cols += [j, i, i, j]
        vals += [-w, -w, w, w]
    stiff = sparse.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(n, n)).tocsc()
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    mass = np.bincount(t.T.ravel(), weights=np.tile(area / 3.0, 3), minlength=n)
    free = np.nonzero(~plane.rim)[0]
    want = sparse.linalg.spsolve(stiff[free][:, free], mass[free])
    np.testing.assert_allclose(u[free], np.maximum(want, 0.0), atol=1e-12 * want.max(), rtol=0)


def test_nearest_on_sides_matches_its_twin():
    rng = np.random.default_rng(7)
    ang = np.sort(rng.random(50)) * 2 * np.pi
    outline = np.c_[np.cos(ang), np.sin(ang)] * (1 + 0.3 * rng.random(50))[:, None]
    dist = OutlineDistance(outline)
    pts = rng.normal(size=(500, 2))
    _, idx = dist.tree.query(pts, k=3)
    sides = np.concatenate([idx, (idx - 1) % 50], axis=1).astype(np.int64)
    d, q = np.empty(500), np.empty((500, 2))
    nearest_on_sides(pts, dist.a, dist.ab, dist.ab2, sides, d, q)
    td, tq = ref.nearest_on_sides(pts, dist.a, dist.ab, dist.ab2, sides)
    np.testing.assert_allclose(d, td, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(q, tq, rtol=1e-12, atol=1e-15)
    got_d, got_q = dist(pts)                     # the public call gives the kernel's figures
    np.testing.assert_array_equal(got_d, d)
    np.testing.assert_array_equal(got_q, q)


def test_best_triangle_matches_its_twin():
    rng = np.random.default_rng(8)
    pts = rng.random((80, 2))
    tris = Delaunay(pts).simplices.astype(np.int64)
    queries = rng.random((400, 2)) * 1.2 - 0.1               # some outside the hull
    cand = rng.integers(0, len(tris), size=(400, 6)).astype(np.int64)
    cand[:, 0] = Delaunay(pts).find_simplex(queries).clip(0)
    tri, bary = np.empty(400, np.int64), np.empty((400, 3))
    outside = best_triangle(pts, tris, queries, cand, tri, bary)
    t_tri, t_bary, t_out = ref.best_triangle(pts, tris, queries, cand)
    np.testing.assert_array_equal(tri, t_tri)
    np.testing.assert_allclose(bary, t_bary, atol=1e-12)
    assert outside == int(t_out.sum()) and 0 < outside < 400


def test_union_ball_height_matches_its_twin():
    rng = np.random.default_rng(9)
    centres, radius = rng.random((30, 2)), 0.3 * rng.random(30)
    pts = rng.random((300, 2))
    out = np.empty(300)
    union_ball_height(pts, centres, radius, out)
    want = ref.union_ball_height(pts, centres, radius)
    np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)
    assert (out == 0).any() and (out > 0).any()


@pytest.mark.parametrize("case", ["one", "cloud", "flat", "duplicates", "circle", "line"])
def test_grid_knn_matches_its_twin(case):
    rng = np.random.default_rng(len(case))
    ref_pts = {"one": np.array([[0.3, -0.2]]), "cloud": rng.normal(size=(3000, 2)),
               "flat": rng.normal(size=(700, 2)) * [1.0, 1e-3],
               "duplicates": np.repeat(rng.random((40, 2)), 5, axis=0),
               "circle": np.c_[np.cos(np.arange(500) * 0.0125), np.sin(np.arange(500) * 0.0125)] * 3,
               "line": np.c_[np.linspace(0, 1, 300), np.zeros(300)]}[case]
    queries = np.concatenate([rng.normal(size=(400, 2)) * 2, [[1e9, -1e9], [-1e12, 3.0], [0.0, 0.0]],
                              ref_pts[:20]])                      # far outside, and on points
    grid = Grid(ref_pts)
    for k in sorted({1, min(3, len(ref_pts)), min(16, len(ref_pts))}):
        d, i = grid.query(queries, k)
        td, ti = ref.knn(ref_pts, queries, k)
        np.testing.assert_allclose(d, td, rtol=1e-13, atol=1e-13)
        # the same neighbours, but for points at equal distance up to rounding
        mine = np.linalg.norm(queries[:, None] - ref_pts[i], axis=-1)
        same = (i == ti) | np.isclose(mine, td, rtol=1e-12, atol=1e-14)
        assert same.all()
        assert np.all(np.diff(d, axis=1) >= 0)
    with pytest.raises(ValueError):
        grid.query(queries, len(ref_pts) + 1)


def test_segment_min_distances_matches_its_twin():
    rng = np.random.default_rng(10)
    pts = rng.normal(size=(600, 3))
    start, end = rng.normal(size=(9, 3)), rng.normal(size=(9, 3))
    end[4] = start[4]                                    # a zero-length segment
    seg_joint = np.array([0, 1, 1, 2, 3, 3, 4, 0, 2], np.int64)
    allowed = rng.random((600, 9)) < 0.6
    soft = 0.1 * rng.random(9)
    out = np.full((600, 5), np.inf)
    segment_min_distances(pts, start, end, seg_joint, allowed, soft, out)
    want = ref.segment_min_distances(pts, start, end, seg_joint, 5, allowed, soft)
    np.testing.assert_array_equal(np.isinf(out), np.isinf(want))
    fin = np.isfinite(want)
    np.testing.assert_allclose(out[fin], want[fin], rtol=1e-12)
    assert np.isinf(out).any() and fin.mean() > 0.5


def test_warmups_are_registered():
    for name in ("ldl", "modeling_points", "grid_knn"):
        assert name in jit.registered()
    jit.warm_up(["ldl", "modeling_points", "grid_knn"])


def test_union_ball_height_matches_its_twin_on_a_sketched_star(monkeypatch):
    # The balls and points a real part inflates with: every ball counts, not only the nearest.
    import animesh.systems.modeling.inflate as inflate

    seen = []

    def keep(points, centres, radius, out):
        seen.append((points.copy(), centres.copy(), radius.copy()))
        union_ball_height(points, centres, radius, out)

    monkeypatch.setattr(inflate, "union_ball_height", keep)
    sketch_part(star())
    assert seen
    for points, centres, radius in seen:
        out = np.empty(len(points))
        union_ball_height(points, centres, radius, out)
        np.testing.assert_allclose(out, ref.union_ball_height(points, centres, radius), rtol=1e-12, atol=1e-12)
