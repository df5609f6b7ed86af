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

``resample_rows(scheme, weights, rngs)`` resamples k rows of weights ``(k, N)`` at once, row j with its own
generator ``rngs[j]`` (a population of particle filters, ``estimators.particle``). Systematic and stratified are
written once, for rows: the single-row functions are the one-row case. Residual and multinomial are written
for one row and applied row by row.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

Resampler = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def _cumulative_rows(weights: np.ndarray, check: bool = True) -> np.ndarray:
    """Normalised cumulative sums of the rows of ``weights`` (k, N), each row's last entry exactly 1, so that
    every uniform in [0, 1) finds a bin."""
    w = np.asarray(weights, dtype=float)
    if w.ndim != 2 or w.shape[1] == 0:
        raise ValueError(f"weights must be a non-empty 1-D array (or rows of one), got shape {w.shape}")
    c = np.cumsum(w, axis=1)
    total = c[:, -1:].copy()
    # written so that NaN fails too: every comparison with NaN is False
    if check and not (total.min() > 0 and total.max() < np.inf and w.min() >= 0):
        raise ValueError("weights must be non-negative and finite with a positive sum")
    c /= total
    c[:, -1] = 1.0
    return c


def _cumulative(weights: np.ndarray) -> np.ndarray:
    """``_cumulative_rows`` of one row ``(N,)``."""
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"weights must be a non-empty 1-D array, got shape {w.shape}")
    return _cumulative_rows(w[None])[0]


def _counts_to_indices(counts: np.ndarray) -> np.ndarray:
    return np.repeat(np.arange(counts.size), counts)


def _rows_to_indices(counts: np.ndarray, offsets: np.ndarray | None) -> np.ndarray:
    """(k, N) indices from (k, N) counts that sum to N in every row; row j's shifted by ``offsets[j]``."""
    k, n = counts.shape
    first = np.zeros(k, dtype=np.intp) if offsets is None else np.asarray(offsets, dtype=np.intp)
    return np.repeat((first[:, None] + np.arange(n)).ravel(), counts.ravel()).reshape(k, n)


def _differences(below: np.ndarray) -> np.ndarray:
    """Counts (k, N) from the numbers of positions below each cumulative weight (k, N), whole numbers."""
    b = below.astype(np.intp)
    counts = np.empty_like(b)
    counts[:, 0] = b[:, 0]
    np.subtract(b[:, 1:], b[:, :-1], out=counts[:, 1:])
    return counts


def _systematic_counts(c: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
    """Copies of each particle (k, N) from cumulative weights ``c`` (k, N), consumed in place."""
    n = c.shape[1]
    u = np.array([rng.random() for rng in rngs])
    below = c
    below *= n  # positions (u + j)/N < C_i  <=>  j < N C_i - u: ceil(N C - u) of them
    below -= u[:, None]
    np.ceil(below, out=below)
    np.maximum(below, 0, out=below)
    np.minimum(below, n, out=below)
    return _differences(below)


def _stratified_counts(c: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
    n = c.shape[1]
    u = np.stack([rng.random(n) for rng in rngs])
    nc = c * n
    k = np.floor(nc)
    k_int = np.minimum(k.astype(np.intp), n - 1)
    below = k + (np.take_along_axis(u, k_int, axis=1) < nc - k)
    np.minimum(below, n, out=below)
    return _differences(below)


def systematic(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling: one uniform offset u, positions (u + j)/N, j = 0..N-1.

    Particle i is selected once for every position in [C_{i-1}, C_i) (C the cumulative weights). The number
    of positions below C is ceil(N C - u), so the counts come from a difference instead of a search.
    """
    return _counts_to_indices(_systematic_counts(_cumulative(weights)[None], [rng])[0])


def stratified(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Stratified resampling: one uniform u_j in each of the N strata, positions (j + u_j)/N.

    With k = floor(N C_i), the positions below C_i are those of strata 0..k-1 and, when u_k < N C_i - k,
    stratum k: counts again come from a difference instead of a search.
    """
    return _counts_to_indices(_stratified_counts(_cumulative(weights)[None], [rng])[0])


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


_ROW_COUNTS = {"systematic": _systematic_counts, "stratified": _stratified_counts}


def resample_rows(scheme: str, weights: np.ndarray, rngs: Sequence[np.random.Generator], *,
                  offsets: np.ndarray | None = None, check: bool = True) -> np.ndarray:
    """Indices ``(k, N)`` resampling each row of ``weights`` ``(k, N)``, row j with generator ``rngs[j]``.

    Row j of the result is ``RESAMPLERS[scheme](weights[j], rngs[j])`` (the same draws, the same indices),
    plus ``offsets[j]`` when ``offsets`` (k,) is given: where row j's particles start in a flat cloud, so
    that the result indexes the flattened ``(k N,)`` cloud directly. ``check=False`` skips the check of
    systematic and stratified weights (the particle filter's are normalised by construction).
    """
    W = np.asarray(weights, dtype=float)
    if W.ndim != 2 or len(rngs) != len(W):
        raise ValueError(f"weights must be (k, N) with one generator per row, got shape {W.shape} and "
                         f"{len(rngs)} generators")
    if scheme in _ROW_COUNTS:
        return _rows_to_indices(_ROW_COUNTS[scheme](_cumulative_rows(W, check), rngs), offsets)
    if scheme not in RESAMPLERS:
        raise ValueError(f"unknown resampling scheme {scheme!r}; choose one of {sorted(RESAMPLERS)}")
    rows = np.stack([RESAMPLERS[scheme](w, rng) for w, rng in zip(W, rngs)])
    if offsets is not None:
        rows += np.asarray(offsets, dtype=np.intp)[:, None]
    return rows


def effective_sample_size(weights: np.ndarray) -> float:
    """ESS = 1 / sum(w_i^2) of normalised weights (N for equal weights, 1 when one particle has them all)."""
    w = np.asarray(weights, dtype=float)
    return float(1.0 / np.dot(w, w))
