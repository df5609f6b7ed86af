"""The weighted mean and covariance of a six-state cloud, compiled: one pass each per candidate.

Its sums over the particles are reassociated so that they run in SIMD lanes, so they equal the numpy path's to
rounding, not bit for bit; they are outputs only, no particle or weight depends on them.
"""

from __future__ import annotations

import numpy as np

from .compiler import AVAILABLE, numba

if AVAILABLE:
    # reassociation lets the sums over particles run in SIMD lanes: the moments equal the numpy path's to
    # rounding, not bit for bit (they are outputs: no particle or weight depends on them)
    @numba.njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})
    def weighted_moments(X, W, mean, cov):
        """Per candidate p of a six-state cloud X (6, P, N) with weights W (P, N): the mean
        mean[p] = sum_i W[p, i] X[:, p, i] (P, 6) and, when cov has candidates ((P, 6, 6); else (0, 6, 6)), the
        weighted covariance sum_i W[p, i] (X[:, p, i] - mean[p]) (...)^T, exactly symmetric. One pass for the
        mean, one for the 21 products (six rows written out: one loop with 21 accumulators, which vectorises)."""
        N = X.shape[2]
        for p in range(X.shape[1]):
            w = W[p]
            r0, r1, r2, r3, r4, r5 = X[0, p], X[1, p], X[2, p], X[3, p], X[4, p], X[5, p]
            m0 = m1 = m2 = m3 = m4 = m5 = 0.0
            for i in range(N):
                wi = w[i]
                m0 += wi * r0[i]
                m1 += wi * r1[i]
                m2 += wi * r2[i]
                m3 += wi * r3[i]
                m4 += wi * r4[i]
                m5 += wi * r5[i]
            mean[p, 0], mean[p, 1], mean[p, 2], mean[p, 3], mean[p, 4], mean[p, 5] = m0, m1, m2, m3, m4, m5
            if cov.shape[0] == 0:
                continue
            c00 = c10 = c11 = c20 = c21 = c22 = c30 = c31 = c32 = c33 = 0.0
            c40 = c41 = c42 = c43 = c44 = c50 = c51 = c52 = c53 = c54 = c55 = 0.0
            for i in range(N):
                wi = w[i]
                d0, d1, d2, d3, d4, d5 = r0[i] - m0, r1[i] - m1, r2[i] - m2, r3[i] - m3, r4[i] - m4, r5[i] - m5
                e0, e1, e2, e3, e4, e5 = wi * d0, wi * d1, wi * d2, wi * d3, wi * d4, wi * d5
                c00 += e0 * d0
                c10 += e1 * d0
                c11 += e1 * d1
                c20 += e2 * d0
                c21 += e2 * d1
                c22 += e2 * d2
                c30 += e3 * d0
                c31 += e3 * d1
                c32 += e3 * d2
                c33 += e3 * d3
                c40 += e4 * d0
                c41 += e4 * d1
                c42 += e4 * d2
                c43 += e4 * d3
                c44 += e4 * d4
                c50 += e5 * d0
                c51 += e5 * d1
                c52 += e5 * d2
                c53 += e5 * d3
                c54 += e5 * d4
                c55 += e5 * d5
            lower = np.array((c00, c10, c11, c20, c21, c22, c30, c31, c32, c33, c40, c41, c42, c43, c44,
                              c50, c51, c52, c53, c54, c55))  # row by row
            C = cov[p]
            at = 0
            for j in range(6):
                for k in range(j + 1):
                    C[j, k] = C[k, j] = lower[at]
                    at += 1
else:
    weighted_moments = None
