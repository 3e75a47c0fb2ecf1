"""Kernel: linear blend skinning with four influences (``_lbs4``), serial and parallel twins.
Twin: ``systems.reference.lbs``."""
from __future__ import annotations

import math

import numpy as np
import numba

from engine.jit import njit, register_warmup


def _make(parallel: bool):
    rng = numba.prange if parallel else range

    def _lbs4(rest_v, rest_n, joints, weights, mats, out_v, out_n):
        """rest_v, rest_n (V, 3) float32; joints (V, 4) uint16; weights (V, 4) float32;
        mats (J, 3, 4) float32 → out_v, out_n (V, 3) float32 (normals renormalised)."""
        for i in rng(rest_v.shape[0]):
            m00 = m01 = m02 = m03 = np.float32(0.0)
            m10 = m11 = m12 = m13 = np.float32(0.0)
            m20 = m21 = m22 = m23 = np.float32(0.0)
            for k in range(4):
                w = weights[i, k]
                if w != 0.0:
                    m = mats[joints[i, k]]
                    m00 += w * m[0, 0]
                    m01 += w * m[0, 1]
                    m02 += w * m[0, 2]
                    m03 += w * m[0, 3]
                    m10 += w * m[1, 0]
                    m11 += w * m[1, 1]
                    m12 += w * m[1, 2]
                    m13 += w * m[1, 3]
                    m20 += w * m[2, 0]
                    m21 += w * m[2, 1]
                    m22 += w * m[2, 2]
                    m23 += w * m[2, 3]
            x, y, z = rest_v[i, 0], rest_v[i, 1], rest_v[i, 2]
            out_v[i, 0] = m00 * x + m01 * y + m02 * z + m03
            out_v[i, 1] = m10 * x + m11 * y + m12 * z + m13
            out_v[i, 2] = m20 * x + m21 * y + m22 * z + m23
            a, b, c = rest_n[i, 0], rest_n[i, 1], rest_n[i, 2]
            nx = m00 * a + m01 * b + m02 * c
            ny = m10 * a + m11 * b + m12 * c
            nz = m20 * a + m21 * b + m22 * c
            n = math.sqrt(nx * nx + ny * ny + nz * nz)
            if n > 0.0:
                nx /= n
                ny /= n
                nz /= n
            out_n[i, 0] = nx
            out_n[i, 1] = ny
            out_n[i, 2] = nz

    return njit(parallel=parallel)(_lbs4)


_lbs4 = _make(False)
_lbs4_parallel = _make(True)


def _warm() -> None:
    v = np.zeros((4, 3), np.float32)
    j = np.zeros((4, 4), np.uint16)
    w = np.zeros((4, 4), np.float32)
    w[:, 0] = 1
    m = np.zeros((1, 3, 4), np.float32)
    m[0, :, :3] = np.eye(3)
    for fn in (_lbs4, _lbs4_parallel):
        fn(v, v, j, w, m, np.empty_like(v), np.empty_like(v))


register_warmup("lbs4", _warm)
