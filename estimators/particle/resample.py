"""Resampling of a particle population: each candidate's resampling stream, and the resampling of the candidates
whose effective sample size fell below their threshold.

The resampling draws come from ``resampling_stream(rng)``, a stream derived from the construction generator's
state, one copy per candidate, which advances only when that candidate resamples: the process noise then does
not depend on when a filter resampled. With numba (``estimators.kernels``) systematic resampling and the gather
of the resampled cloud run as one compiled pass that copies the same particles in the same order.
"""

from __future__ import annotations

import numpy as np

from .. import kernels, resampling


def resampling_stream(rng: np.random.Generator) -> np.random.Generator:
    """The resampling stream of a filter built from ``rng``: ``rng``'s bit generator jumped far ahead
    (numpy's ``jumped()``: ~2.1e38 draws for PCG64, so the streams do not overlap); ``rng`` is not advanced.
    Bit generators without ``jumped`` (SFC64) spawn a child instead."""
    jumped = getattr(rng.bit_generator, "jumped", None)
    return np.random.Generator(jumped()) if jumped is not None else rng.spawn(1)[0]


class Resampling:
    """The resampling step of ``ParticlePopulation`` (its attributes: ``_X``, ``weights``, ``resample_rngs``,
    the spare cloud and the counters)."""

    def _resample_rows(self, X: np.ndarray, W: np.ndarray, W_prior: np.ndarray, rows: np.ndarray) -> None:
        """Resample the candidates ``rows`` of the cloud ``X`` by their posterior weights ``W`` (``W_prior``, the
        weights before the update, serves a variant that moves the resampled particles)."""
        self._resample(X, W, rows)

    def _resample(self, X: np.ndarray, W: np.ndarray, rows: np.ndarray) -> None:
        """Resample the candidates ``rows`` of the cloud ``X`` (n, P, N) in place of their weights ``W``."""
        n, N, k = X.shape[0], self.n_particles, rows.size  # every row of the cloud, whatever it holds
        every = k == self.n_candidates
        into_spare = every and self._spare is not None and self._spare.shape == X.shape
        if into_spare:
            out = self._spare  # gather straight into the spare cloud and swap
        else:
            if self._picked.size < n * k * N:
                self._picked = np.empty(n * k * N)
            out = self._picked[:n * k * N].reshape(n, k, N)
        if self._kernels and self._scheme == "systematic":
            u = np.array([self.resample_rngs[i].random() for i in rows])  # the draws resampling.systematic makes
            kernels.systematic_gather(X, W, rows, u, out)
        else:
            # looked up at call time (not imported by name) so that a benchmark can time it
            src = resampling.resample_rows(self._scheme, W if every else W[rows],
                                           self.resample_rngs if every else [self.resample_rngs[i] for i in rows],
                                           offsets=rows * N, check=False).ravel()
            np.take(X.reshape(n, -1), src, axis=1, out=out.reshape(n, -1), mode="clip")  # indices are in range
        if into_spare:
            self._spare, self._X = X, out
        else:
            X[:, rows] = out
        if every:
            W.fill(1.0 / N)
            self._uniform.fill(True)
            self.n_resamples += 1
        else:
            W[rows] = 1.0 / N
            self._uniform[rows] = True
            self.n_resamples[rows] += 1
