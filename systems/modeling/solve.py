"""Sparse symmetric positive definite solves for the modeling (the planar meshes' Poisson
height and harmonic radius): :func:`spd_solver`."""
from __future__ import annotations

import numpy as np

from animesh.systems.kernels.modeling import ldl_numeric, ldl_solve, ldl_symbolic, permuted_upper


def spd_solver(matrix):
    """The solve function (b (n,) → x (n,)) of a sparse symmetric positive definite matrix:
    LDLᵀ (systems.kernels.modeling) under a reverse Cuthill–McKee ordering, a few times faster
    than SuperLU here. A matrix that is not positive definite (a free vertex no fixed one
    reaches) goes to SuperLU, which says so as it always did."""
    from scipy import sparse
    from scipy.sparse.csgraph import reverse_cuthill_mckee
    from scipy.sparse.linalg import splu
    a = sparse.csr_matrix(matrix)
    n = a.shape[0]
    perm = reverse_cuthill_mckee(a, symmetric_mode=True).astype(np.int64)
    rank = np.empty(n, np.int64)
    rank[perm] = np.arange(n)
    ap, ai, ax = np.empty(n + 1, np.int64), np.empty(a.nnz, np.int64), np.empty(a.nnz)
    permuted_upper(n, a.indptr.astype(np.int64), a.indices.astype(np.int64), a.data.astype(np.float64), rank,
                   ap, ai, ax)
    parent, counts = np.empty(n, np.int64), np.empty(n, np.int64)
    nnz = ldl_symbolic(n, ap, ai, parent, counts)
    lp = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=lp[1:])
    li, lx, d = np.empty(nnz, np.int64), np.empty(nnz), np.empty(n)
    if ldl_numeric(n, ap, ai, ax, parent, lp, li, lx, d) < n:
        return splu(a.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                    options={"SymmetricMode": True}).solve

    def solve(b):
        x = np.empty(n)
        ldl_solve(lp, li, lx, d, np.ascontiguousarray(np.asarray(b, np.float64)[perm]), x)
        out = np.empty(n)
        out[perm] = x
        return out
    return solve
