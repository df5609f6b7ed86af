"""Particle resampling schemes, vectorised and driven by a ``numpy.random.Generator``.

Each scheme is ``f(weights, rng) -> indices``: ``weights`` ``(N,)`` non-negative and summing to 1 (they are
normalised again here), ``indices`` ``(N,)`` int, sorted ascending (cache-friendly gathers), so that ``particles[indices]`` is the
resampled set. For every scheme the expected number of copies of particle i is ``N w_i`` (unbiased); they
differ in the variance of that count: multinomial > residual, stratified > systematic (Douc, Cappe and
Moulines 2005; Hol, Schon and Gustafsson 2006). filterpy's versions (``filterpy.monte_carlo``) draw from the
global ``np.random`` and loop in Python; these count copies in O(N) instead (except for the multinomial
draws, a binary search) and give the same particles for the same uniforms.

Each function makes a fixed, documented set of draws from ``rng`` (the same state gives the same indices):
systematic one ``rng.random()``; stratified and multinomial one ``rng.random(N)``; residual one
``rng.random(R)`` with R = N - sum(floor(N w)).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

Resampler = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def _cumulative(weights: np.ndarray) -> np.ndarray:
    """Normalised cumulative sum with the last entry exactly 1, so that every uniform in [0, 1) finds a bin."""
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"weights must be a non-empty 1-D array, got shape {w.shape}")
    c = np.cumsum(w)
    total = c[-1]
    if not (np.isfinite(total) and total > 0) or w.min() < 0:
        raise ValueError("weights must be non-negative and finite with a positive sum")
    c /= total
    c[-1] = 1.0
    return c


def _counts_to_indices(counts: np.ndarray) -> np.ndarray:
    return np.repeat(np.arange(counts.size), counts)


def systematic(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling: one uniform offset u, positions (u + j)/N, j = 0..N-1.

    Particle i is selected once for every position in [C_{i-1}, C_i) (C the cumulative weights). The number
    of positions below C is ceil(N C - u), so the counts come from a difference instead of a search.
    """
    c = _cumulative(weights)
    n = c.size
    below = np.ceil(c * n - rng.random())  # positions (u + j)/N < C_i  <=>  j < N C_i - u
    np.clip(below, 0, n, out=below)
    counts = np.diff(below, prepend=0.0).astype(np.intp)
    return _counts_to_indices(counts)


def stratified(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Stratified resampling: one uniform u_j in each of the N strata, positions (j + u_j)/N.

    With k = floor(N C_i), the positions below C_i are those of strata 0..k-1 and, when u_k < N C_i - k,
    stratum k: counts again come from a difference instead of a search.
    """
    c = _cumulative(weights)
    n = c.size
    u = rng.random(n)
    nc = c * n
    k = np.floor(nc)
    k_int = np.minimum(k.astype(np.intp), n - 1)
    below = k + (u[k_int] < nc - k)
    np.minimum(below, n, out=below)
    counts = np.diff(below, prepend=0.0).astype(np.intp)
    return _counts_to_indices(counts)


def multinomial(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Multinomial resampling: N independent draws from the weights."""
    c = _cumulative(weights)
    n = c.size
    drawn = np.minimum(np.searchsorted(c, rng.random(n), side="right"), n - 1)
    return _counts_to_indices(np.bincount(drawn, minlength=n))


def residual(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Residual resampling: floor(N w_i) copies of each particle, the rest drawn multinomially from the
    residuals N w_i - floor(N w_i)."""
    c = _cumulative(weights)  # validates and normalises
    n = c.size
    scaled = np.diff(c, prepend=0.0) * n
    # N w that should be an integer can come out as k - 1e-13 from the normalisation: round those up
    counts = np.floor(scaled + 1e-9)
    rest = np.maximum(scaled - counts, 0.0)
    counts = counts.astype(np.intp)
    n_rest = n - int(counts.sum())
    if n_rest > 0:
        if rest.sum() <= 0:  # only if rounding ate the residuals; fall back to the weights themselves
            rest = scaled
        cr = np.cumsum(rest)
        cr /= cr[-1]
        cr[-1] = 1.0
        u = rng.random(n_rest)
        drawn = np.minimum(np.searchsorted(cr, u, side="right"), n - 1)
        counts += np.bincount(drawn, minlength=n)
    return _counts_to_indices(counts)


RESAMPLERS: dict[str, Resampler] = {
    "systematic": systematic,
    "stratified": stratified,
    "residual": residual,
    "multinomial": multinomial,
}


def effective_sample_size(weights: np.ndarray) -> float:
    """ESS = 1 / sum(w_i^2) of normalised weights (N for equal weights, 1 when one particle has them all)."""
    w = np.asarray(weights, dtype=float)
    return float(1.0 / np.dot(w, w))
