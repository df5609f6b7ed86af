"""Products over the particles and the small array helpers every particle population uses.

Every reduction over the particles (weighted mean, covariance, ESS, whitened residuals) is one BLAS call per
candidate on a slice of the same shape whatever the population's size, so that a candidate's numbers do not
depend on the population it runs in.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..base import FilterParams

#: Largest contraction length of one BLAS product. OpenBLAS runs a (6 x N)(N x 6) product on several threads
#: once M N K > 262144 (N > 7281 here), a dot product once N > 10000; on a machine whose cores are busy its
#: spinning worker threads then slow a step down. Products over the particles are summed over chunks below
#: those sizes.
CHUNK = 4096


def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` per candidate, A (P, n, N) @ B (P, N, k), summed over chunks of the long axis N."""
    N = A.shape[-1]
    if N <= CHUNK:
        return A @ B
    out = A[..., :CHUNK] @ B[..., :CHUNK, :]
    for i in range(CHUNK, N, CHUNK):
        out += A[..., i:i + CHUNK] @ B[..., i:i + CHUNK, :]
    return out


def apply(M: np.ndarray, X: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``M @ X`` for small matrices M (P, k, n) or (k, n) and X (P, n, N) or (n, N), in column chunks of N."""
    N = X.shape[-1]
    if out is None:
        out = np.empty(np.broadcast_shapes(M.shape[:-2], X.shape[:-2]) + (M.shape[-2], N))
    if N <= CHUNK:
        return np.matmul(M, X, out=out)
    for i in range(0, N, CHUNK):
        np.matmul(M, X[..., i:i + CHUNK], out=out[..., i:i + CHUNK])
    return out


def weighted_moments(X: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``x = sum w^i X^i`` (n, 1) and covariance ``sum w^i (X^i - x)(X^i - x)^T`` (n, n) of one candidate's
    cloud ``X`` (n, N) with weights ``w`` (N,)."""
    mean = matmul(X[None], w[None, :, None])[0]  # (n, 1)
    D = X - mean
    C = matmul((D * w)[None], D.T[None])[0]
    C += C.T  # exact symmetry
    C *= 0.5
    return mean, C


def diagonal_std(Q: np.ndarray) -> np.ndarray | None:
    """sqrt(diag Q) for a diagonal Q (scale the normals row by row instead of a matrix product), else None."""
    return np.sqrt(np.diag(Q)).copy() if np.count_nonzero(Q - np.diag(np.diag(Q))) == 0 else None


def stack(population: Sequence[FilterParams], field: str) -> np.ndarray:
    """One field of every candidate's params, stacked along a first axis (P, ...)."""
    return np.stack([np.asarray(getattr(p, field), dtype=float) for p in population])
