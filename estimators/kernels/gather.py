"""Systematic resampling and the gather of the resampled cloud in one compiled pass: the arithmetic of
``estimators.resampling.systematic``, so the same particles are copied, in the same order."""

from __future__ import annotations

import math

import numpy as np

from .compiler import AVAILABLE, numba

if AVAILABLE:
    @numba.njit(cache=True, error_model="numpy")
    def systematic_gather(X, W, rows, u, out):
        """Systematic resampling of the candidates ``rows`` of the cloud X (n, P, N) by their weights W (P, N),
        candidate rows[j] with the uniform u[j], gathered into out[:, j] (n, k, N). ``estimators.resampling``'s
        arithmetic (cumulative weights normalised by their total, the last set to 1; ceil(N C - u) positions
        below each, clipped to [0, N]), so the same particles are copied, in the same order."""
        n, N = X.shape[0], X.shape[2]
        c = np.empty(N)
        src = np.empty(N, dtype=np.int64)
        for j in range(rows.size):
            p = rows[j]
            acc = 0.0
            for i in range(N):
                acc += W[p, i]
                c[i] = acc
            total = c[N - 1]
            prev = 0
            for i in range(N):
                ci = 1.0 if i == N - 1 else c[i] / total
                stop = int(min(max(math.ceil(ci * N - u[j]), 0.0), float(N)))
                for pos in range(prev, stop):
                    src[pos] = i
                prev = stop
            for s in range(n):  # one state row at a time: contiguous writes
                for pos in range(N):
                    out[s, j, pos] = X[s, p, src[pos]]
else:
    systematic_gather = None
