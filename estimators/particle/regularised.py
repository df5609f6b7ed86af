"""The regularised particle filter's population (Musso, Oudjane & Le Gland 2001): the bootstrap population with a
Gaussian kernel that moves the particles after each resampling.

Resampling copies particles, and with a small Q some state (the pitch of a vehicle observed by its position only)
loses its spread to a few copies after a few resamplings. After each resampling every particle moves by
``h D eps``, ``eps ~ N(0, I)``: a Gaussian kernel of covariance ``h^2 S``, with ``S = D D^T`` (Cholesky) the
weighted covariance of the cloud that was resampled and ``h = bandwidth_scale * h_opt``,
``h_opt = (4 / (N (n + 2)))^(1 / (n + 4))`` (the bandwidth that minimises the integrated squared error of a
Gaussian density's kernel estimate). That kernel alone adds ``h^2 S`` to the covariance at every resampling: in
a direction the measurements do not bound (the pitch, whose likelihood repeats every 2 pi) the spread then grows
geometrically. With ``shrink`` (the default; Liu & West 2001) each resampled particle is first pulled towards
the weighted mean ``x``, ``X^i <- x + a (X^i - x)`` with ``a = sqrt(1 - h^2)``, so that the kernel keeps the mean
and the covariance ``S`` (in expectation; for h > 1, a = 0 and the covariance grows to ``h^2 S``). Where ``S`` is
not positive definite (fewer than n + 1 particles kept weight: an update that one particle explained far better
than the rest) the kernel takes the covariance of the predicted cloud with its prior weights instead
(``n_kernel_fallbacks`` counts these), so the cloud regains full rank; where that fails too, nothing moves.

The kernel draws come from a stream of their own, ``kernel_stream(rng)``, one copy per candidate, drawn
``(n, N)`` normals at each of its resamplings, so that candidate i of a population equals the single filter
built from a generator in the same state.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from ..base import FilterParams, ProcessModel
from .arrays import apply, weighted_moments
from .population import ParticlePopulation


def kernel_stream(rng: np.random.Generator) -> np.random.Generator:
    """The kernel stream of a regularised filter built from ``rng``: ``rng``'s bit generator jumped twice as
    far as the resampling stream (no overlap with it or with ``rng``); ``rng`` is not advanced. Bit generators
    without ``jumped`` spawn a child (after the resampling stream's)."""
    jumped = getattr(rng.bit_generator, "jumped", None)
    return np.random.Generator(jumped(2)) if jumped is not None else rng.spawn(1)[0]


def optimal_bandwidth(n_particles: int, n_x: int) -> float:
    """``h_opt = (4 / (N (n + 2)))^(1 / (n + 4))``: the Gaussian kernel's bandwidth that minimises the mean
    integrated squared error of the kernel estimate of a Gaussian density from N equally weighted samples
    in n dimensions (Silverman 1986; the regularised PF of Musso, Oudjane & Le Gland 2001)."""
    return (4.0 / (n_particles * (n_x + 2))) ** (1.0 / (n_x + 4))


def _kernel_factor(C: np.ndarray) -> np.ndarray | None:
    """Cholesky factor of a finite positive-definite ``C``, else None."""
    if not np.all(np.isfinite(C)):
        return None
    try:
        return np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        return None


class RegularisedParticlePopulation(ParticlePopulation):
    """P regularised particle filters (candidate tunings) at once: ``ParticlePopulation`` with the kernel of the
    module docstring after each resampling, each candidate with its own ``bandwidth_scale``.

    shrink : pull the resampled particles towards the mean so that the kernel keeps the covariance; without it
        the plain kernel, which adds ``h^2 S``.

    Attributes besides ``ParticlePopulation``'s: ``kernel_rngs``, each candidate's kernel stream, ``bandwidth``
    (P,) each candidate's h, and ``n_kernel_fallbacks`` (P,).
    """

    name = "rpf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel, rng: np.random.Generator, *,
                 covariance: bool = False, shrink: bool = True, compiled: bool | None = None):
        self.shrink = bool(shrink)
        super().__init__(population, model, rng, covariance=covariance, compiled=compiled)

    def _init_kernel(self, rng: np.random.Generator) -> None:
        """The kernel on every row of the cloud: its streams, bandwidths and shrinkage."""
        Pn, N = self.n_candidates, self.n_particles
        self._kernel_rows = n_kernel = self.n_x
        kernel = kernel_stream(rng)
        self.kernel_rngs = [kernel] + [copy.deepcopy(kernel) for _ in range(Pn - 1)]
        self.bandwidth = np.array([p.bandwidth_scale for p in self.population]) * optimal_bandwidth(N, n_kernel)
        self._shrinkage = np.sqrt(np.maximum(0.0, 1.0 - self.bandwidth ** 2))
        self.n_kernel_fallbacks = np.zeros(Pn, dtype=int)

    def _resample_rows(self, X: np.ndarray, W: np.ndarray, W_prior: np.ndarray, rows: np.ndarray) -> None:
        """Resampling, then the kernel (its factors from the cloud before it is resampled)."""
        factors = self._kernel_factors(X, W, W_prior, rows)
        super()._resample_rows(X, W, W_prior, rows)
        self._jitter(rows, factors)

    def _kernel_factors(self, X: np.ndarray, W: np.ndarray, W_prior: np.ndarray, rows: np.ndarray) -> list:
        """Per candidate in ``rows``: (weighted mean x (n, 1), ``h D`` (n, n)), D the Cholesky factor of the
        weighted covariance of its cloud ``X[:, i]`` (n, N) under the posterior weights ``W[i]``, or under
        ``W_prior[i]`` when that one is not positive definite; None when neither is (or h = 0). One candidate at
        a time, on slices of one shape, so that its numbers do not depend on the population."""
        factors = []
        for i in rows:
            h = self.bandwidth[i]
            if h == 0.0:
                factors.append(None)
                continue
            Xi = X[:self._kernel_rows, i]
            mean, C = weighted_moments(Xi, W[i])
            D = _kernel_factor(C)
            if D is None:
                self.n_kernel_fallbacks[i] += 1
                D = _kernel_factor(weighted_moments(Xi, W_prior[i])[1])
            factors.append(None if D is None or not np.all(np.isfinite(mean)) else (mean, h * D))
        return factors

    def _jitter(self, rows: np.ndarray, factors: list) -> None:
        """Candidate i's resampled particles shrunk towards its mean (with ``shrink``) and moved by ``hD eps``,
        eps (n, N) from its own kernel stream."""
        n, N = self._kernel_rows, self.n_particles
        for i, factor in zip(rows, factors):
            if factor is None:
                continue
            mean, hD = factor
            eps = self.kernel_rngs[i].standard_normal((n, N))
            Xi = self._X[:n, i]
            if self.shrink:
                a = self._shrinkage[i]
                Xi *= a
                Xi += (1.0 - a) * mean
            Xi += apply(hD, eps)
