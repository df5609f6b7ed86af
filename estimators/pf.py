"""Bootstrap (sampling-importance-resampling) particle filter, vectorised over particles (SPEC section 5).

Particles ``X^i`` (N of them) with normalised weights ``w^i``; per step:

* predict: ``X^i <- propagate(X^i, u) + v^i``, ``v^i ~ N(0, Q)`` (the process model as the proposal);
* update: ``log w^i <- log w^i - 1/2 (z - H X^i)^T R^-1 (z - H X^i)``, normalised by log-sum-exp so that no
  likelihood underflows; ESS = 1 / sum (w^i)^2; resample (``estimators.resampling``) when
  ESS < resample_threshold * N;
* estimate: ``x = sum w^i X^i`` and ``P = sum w^i (X^i - x)(X^i - x)^T`` from the weighted cloud before
  resampling (resampling only adds noise to these moments).

The innovation ``y = z - H x_prior`` and ``S = H P_prior H^T + R`` come from the predicted cloud, so NIS is
defined as for the Kalman filters. All randomness comes from the ``numpy.random.Generator`` given at
construction: the initial cloud ``N(x0, P0)`` and the process noise are drawn from it, the resampling draws
from ``resample_rng``, a second stream derived from its state at construction (``resampling_stream``). Two
streams, so that the process noise does not depend on when the filter resampled: filters built from equally
seeded generators see the same noise at every step whatever their tuning (common random numbers, what
``estimators.batched`` uses to score a GA population).

When no particle has a finite log-likelihood (a non-finite measurement, or a distance so large that its
square overflows), the update keeps the prior weights instead of producing NaN and counts the event in
``n_degenerate_updates``. When every particle is more than ~37.6 sigma from the measurement (each likelihood
below the smallest normal float, so a linear-domain filter would divide 0 by 0) the log-domain update is still
well defined but the filter has lost track: ``n_underflow_updates`` counts these.

Layout: particles are stored state-major, ``(n, N)`` C-contiguous (``particles`` is the ``(N, n)`` view), so
each state is a contiguous row for the batched model.
"""

from __future__ import annotations

import numpy as np

from .base import FilterParams, ProcessModel, measurement_matrix
from .resampling import RESAMPLERS

#: log of the smallest normal double: a likelihood below exp(_LOG_TINY) underflows in linear arithmetic
_LOG_TINY = float(np.log(np.finfo(float).tiny))

#: Largest contraction length of one BLAS product. OpenBLAS runs a (6 x N)(N x 6) product on several threads
#: once M N K > 262144 (N > 7281 here), a dot product once N > 10000; on a busy 2-core machine its spinning
#: worker threads then slowed a 20,000-particle step four-fold. Products over the particles are summed over
#: chunks below those sizes.
_CHUNK = 4096


def _matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for ``A`` (n, N), ``B`` (N, k), summed over chunks of the long axis N."""
    N = A.shape[1]
    if N <= _CHUNK:
        return A @ B
    out = A[:, :_CHUNK] @ B[:_CHUNK]
    for i in range(_CHUNK, N, _CHUNK):
        out += A[:, i:i + _CHUNK] @ B[i:i + _CHUNK]
    return out


def _apply(M: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``M @ X`` for a small ``M`` (k, n) and ``X`` (n, N), in column chunks of the long axis N."""
    N = X.shape[1]
    if N <= _CHUNK:
        return M @ X
    out = np.empty((M.shape[0], N))
    for i in range(0, N, _CHUNK):
        np.matmul(M, X[:, i:i + _CHUNK], out=out[:, i:i + _CHUNK])
    return out


def resampling_stream(rng: np.random.Generator) -> np.random.Generator:
    """The resampling stream of a filter built from ``rng``: ``rng``'s bit generator jumped far ahead
    (numpy's ``jumped()``: ~2.1e38 draws for PCG64, so the streams do not overlap); ``rng`` is not advanced.
    Bit generators without ``jumped`` (SFC64) spawn a child instead."""
    jumped = getattr(rng.bit_generator, "jumped", None)
    return np.random.Generator(jumped()) if jumped is not None else rng.spawn(1)[0]


def selected_rows(H: np.ndarray) -> np.ndarray | None:
    """Indices of the states that ``H`` picks when every row is a unit vector (the quadrotor's [p_n, h]), so
    that ``H @ X`` is ``X[rows]``; None for any other H."""
    picks = (H == 1.0).sum(axis=1) == 1
    return np.argmax(H, axis=1) if np.all(picks) and np.count_nonzero(H) == H.shape[0] else None


class ParticleFilter:
    """Bootstrap particle filter (see the module docstring).

    Attributes besides the ``Filter`` interface: ``weights`` (N,), ``particles`` (N, n) view, ``ess`` of the
    last update (before resampling), ``resampled`` (whether the last update resampled), counters
    ``n_updates``, ``n_resamples``, ``n_degenerate_updates`` and ``n_underflow_updates``; ``rng`` (initial
    cloud, process noise) and ``resample_rng`` (resampling draws).
    """

    name = "pf"

    def __init__(self, params: FilterParams, model: ProcessModel, rng: np.random.Generator):
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        H = measurement_matrix(model, params)
        n, m, N = params.n_x, params.n_z, params.n_particles
        self.model = model
        self.params = params
        self.rng = rng
        self.resample_rng = resampling_stream(rng)
        self._H = H
        self._h_rows = selected_rows(H)  # H that picks states: index rows instead of multiplying
        self._resample = RESAMPLERS[params.resampling]
        self._threshold_ess = params.resample_threshold * N
        Q = params.Q
        # diagonal Q (the usual case): scale the normals row by row instead of a matrix product
        self._q_std = np.sqrt(np.diag(Q)).copy() if np.count_nonzero(Q - np.diag(np.diag(Q))) == 0 else None
        self._q_chol = np.linalg.cholesky(Q)
        # whitening of the measurement residual: e = L_R^-1 (z - H x), so that e^T e = r^T R^-1 r
        self._r_whiten = np.linalg.inv(np.linalg.cholesky(params.R))
        self._noise = np.empty((n, N))
        self._D = np.empty((n, N))
        self._Dw = np.empty((n, N))

        X = rng.standard_normal((n, N))
        X = _apply(np.linalg.cholesky(params.P0), X)
        X += params.x0[:, None]
        self._X = X
        self.weights = np.full(N, 1.0 / N)
        self._uniform = True  # weights known to be equal: skip their log in the update
        self.ess = float(N)
        self.resampled = False
        self.n_updates = 0
        self.n_resamples = 0
        self.n_degenerate_updates = 0
        self.n_underflow_updates = 0
        self.x, self.P = self._moments(X, self.weights)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.y = np.zeros(m)
        self.S = H @ self.P @ H.T + params.R

    @property
    def particles(self) -> np.ndarray:
        """Particles as an ``(N, n)`` view (state axis last), read-only."""
        v = self._X.T.view()
        v.setflags(write=False)
        return v

    def _moments(self, X: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weighted mean (n,) and covariance (n, n) of the state-major cloud ``X`` (n, N)."""
        mean = _matmul(X, w[:, None])[:, 0]
        D = np.subtract(X, mean[:, None], out=self._D)
        Dw = np.multiply(D, w, out=self._Dw)
        P = _matmul(Dw, D.T)
        P += P.T  # exact symmetry
        P *= 0.5
        return mean, P

    def predict(self, u: np.ndarray) -> None:
        X = self.model.propagate(self._X.T, np.asarray(u, dtype=float)).T
        if not (X.flags.c_contiguous and X.flags.writeable) or np.shares_memory(X, self._X):
            X = np.array(X, order="C")
        noise = self.rng.standard_normal(out=self._noise)
        if self._q_std is not None:
            noise *= self._q_std[:, None]
            X += noise
        else:
            X += _apply(self._q_chol, noise)
        self._X = X
        self.x, self.P = self._moments(X, self.weights)

    def update(self, z: np.ndarray) -> None:
        z = np.asarray(z, dtype=float)
        X, w = self._X, self.weights
        H = self._H
        self.n_updates += 1
        self.x_prior, self.P_prior = self.x, self.P  # moments of the predicted cloud (set by predict)
        self.y = z - H @ self.x_prior
        self.S = H @ self.P_prior @ H.T + self.params.R
        Z = X[self._h_rows] if self._h_rows is not None else _apply(H, X)  # predicted measurements (m, N)
        with np.errstate(over="ignore", invalid="ignore"):  # inf and NaN are handled below
            e = _apply(self._r_whiten, z[:, None] - Z)  # whitened residual of every particle (m, N)
            e *= e
            logw = e.sum(axis=0)
        logw *= -0.5  # log-likelihood up to a constant: -1/2 Mahalanobis^2
        best = logw.max()
        if np.isnan(best):
            logw[np.isnan(logw)] = -np.inf
            best = logw.max()
        if not self._uniform:
            with np.errstate(divide="ignore"):
                logw += np.log(w)
        top = logw.max()
        if not np.isfinite(top):
            # no particle can explain z (non-finite z or overflowing distances): keep the prior, never NaN
            self.n_degenerate_updates += 1
            self.x, self.P = self.x_prior.copy(), self.P_prior.copy()
            self.resampled = False
            return
        if best < _LOG_TINY:
            self.n_underflow_updates += 1
        logw -= top  # log-sum-exp: the largest weight becomes exp(0) = 1
        w = np.exp(logw, out=logw)
        w /= w.sum()
        self.weights = w
        self._uniform = False
        self.ess = float(1.0 / _matmul(w[None, :], w[:, None])[0, 0])
        self.x, self.P = self._moments(X, w)
        self.resampled = self.ess < self._threshold_ess
        if self.resampled:
            idx = self._resample(w, self.resample_rng)
            self._X = np.take(X, idx, axis=1)
            self.weights = np.full(w.size, 1.0 / w.size)
            self._uniform = True
            self.n_resamples += 1
