"""Bootstrap (sampling-importance-resampling) particle filter, vectorised over particles and over candidates.

Particles ``X^i`` (N of them) with normalised weights ``w^i``; per step:

* predict: ``X^i <- propagate(X^i, u) + v^i``, ``v^i ~ N(0, Q)`` (the process model as the proposal);
* update: ``log w^i <- log w^i - 1/2 (z - H X^i)^T R^-1 (z - H X^i)``, normalised by log-sum-exp so that no
  likelihood underflows; ESS = 1 / sum (w^i)^2; resample (``estimators.resampling``) when
  ESS < resample_threshold * N;
* estimate: ``x = sum w^i X^i`` and ``P = sum w^i (X^i - x)(X^i - x)^T`` from the weighted cloud before
  resampling (resampling only adds noise to these moments).

The innovation ``y = z - H x_prior`` and ``S = H P_prior H^T + R`` come from the predicted cloud, so NIS is
defined as for the Kalman filters.

One implementation, batch-first: ``ParticlePopulation`` runs P filters (candidate tunings, e.g. a GA
population) on a ``(n, P, N)`` cloud, each state one contiguous row for the batched model, and
``ParticleFilter`` is a population of one. Every reduction over particles (weighted mean, covariance, ESS,
whitened residuals) is one BLAS call per candidate on a slice of the same shape whatever P is, so a candidate's
numbers do not depend on the population it runs in (tested bit for bit).

Randomness: all of it comes from the ``numpy.random.Generator`` given at construction. The initial cloud
``N(x0, P0)`` and the process noise are drawn from it, the resampling draws from ``resampling_stream(rng)``, a
second stream derived from its state at construction. Two streams, so that the process noise does not depend
on when the filter resampled. In a population every candidate sees the same normals (one ``(n, N)`` draw per
step, scaled by each candidate's Q: common random numbers) and has its own copy of the resampling stream,
which advances only when that candidate resamples: candidate i of a population built from ``rng`` equals,
bit for bit, ``ParticleFilter(population[i], model, rng')`` with ``rng'`` in the same state as ``rng``.

When no particle has a finite log-likelihood (a non-finite measurement, or a distance so large that its
square overflows), the update keeps the prior weights instead of producing NaN and counts the event in
``n_degenerate_updates``. When every particle is more than ~37.6 sigma from the measurement (each likelihood
below the smallest normal float, so a linear-domain filter would divide 0 by 0) the log-domain update is still
well defined but the filter has lost track: ``n_underflow_updates`` counts these. Overflow and NaN in
particles that diverge are expected and handled, so they raise no numpy warnings.
"""

from __future__ import annotations

import copy
from typing import Sequence

import numpy as np

from . import resampling
from .base import FilterParams, ProcessModel, check_population, measurement_matrix, row_index, selected_rows

#: log of the smallest normal double: a likelihood below exp(_LOG_TINY) underflows in linear arithmetic
_LOG_TINY = float(np.log(np.finfo(float).tiny))

#: Largest contraction length of one BLAS product. OpenBLAS runs a (6 x N)(N x 6) product on several threads
#: once M N K > 262144 (N > 7281 here), a dot product once N > 10000; on a busy 2-core machine its spinning
#: worker threads then slowed a 20,000-particle step four-fold. Products over the particles are summed over
#: chunks below those sizes.
_CHUNK = 4096


def _matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` per candidate, A (P, n, N) @ B (P, N, k), summed over chunks of the long axis N."""
    N = A.shape[-1]
    if N <= _CHUNK:
        return A @ B
    out = A[..., :_CHUNK] @ B[..., :_CHUNK, :]
    for i in range(_CHUNK, N, _CHUNK):
        out += A[..., i:i + _CHUNK] @ B[..., i:i + _CHUNK, :]
    return out


def _apply(M: np.ndarray, X: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``M @ X`` for small matrices M (P, k, n) or (k, n) and X (P, n, N) or (n, N), in column chunks of N."""
    N = X.shape[-1]
    if out is None:
        out = np.empty(np.broadcast_shapes(M.shape[:-2], X.shape[:-2]) + (M.shape[-2], N))
    if N <= _CHUNK:
        return np.matmul(M, X, out=out)
    for i in range(0, N, _CHUNK):
        np.matmul(M, X[..., i:i + _CHUNK], out=out[..., i:i + _CHUNK])
    return out


def resampling_stream(rng: np.random.Generator) -> np.random.Generator:
    """The resampling stream of a filter built from ``rng``: ``rng``'s bit generator jumped far ahead
    (numpy's ``jumped()``: ~2.1e38 draws for PCG64, so the streams do not overlap); ``rng`` is not advanced.
    Bit generators without ``jumped`` (SFC64) spawn a child instead."""
    jumped = getattr(rng.bit_generator, "jumped", None)
    return np.random.Generator(jumped()) if jumped is not None else rng.spawn(1)[0]


def _diagonal_std(Q: np.ndarray) -> np.ndarray | None:
    """sqrt(diag Q) for a diagonal Q (scale the normals row by row instead of a matrix product), else None."""
    return np.sqrt(np.diag(Q)).copy() if np.count_nonzero(Q - np.diag(np.diag(Q))) == 0 else None


def _stack(population: Sequence[FilterParams], field: str) -> np.ndarray:
    return np.stack([np.asarray(getattr(p, field), dtype=float) for p in population])


class ParticlePopulation:
    """P bootstrap particle filters (candidate tunings) run at once with common random numbers.

    population : P ``FilterParams`` for one model; they may differ in Q, R, x0, P0 and resample_threshold and
        must share n_particles and the resampling scheme.
    rng : consumed as one ``ParticleFilter`` built from it would consume it (see the module docstring).
    covariance : also form the covariance ``P`` of each candidate, the predicted moments ``x_prior``,
        ``P_prior`` and the innovation ``y``, ``S`` (what a single filter reports); without it (tuning) only
        the posterior mean ``x`` is formed, after each update.

    Attributes, per candidate along the first axis: ``x`` (P, n); with ``covariance`` also ``P`` (P, n, n),
    ``x_prior``, ``P_prior``, ``y`` (P, m), ``S`` (P, m, m); ``weights`` (P, N), ``ess`` (P,) of the last
    update (before resampling), ``resampled`` (P,) bool, counters ``n_resamples``, ``n_degenerate_updates``,
    ``n_underflow_updates`` (P,) and ``n_updates``; ``resample_rngs``, each candidate's resampling stream;
    ``particles(i)``, candidate i's cloud (N, n).
    """

    name = "pf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel, rng: np.random.Generator, *,
                 covariance: bool = False):
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        population = check_population(population)
        for field in ("n_particles", "resampling"):
            values = sorted({getattr(p, field) for p in population})
            if len(values) > 1:
                raise ValueError(f"the candidates of one particle-filter population must share {field}, got {values}")
        p0 = population[0]
        H = measurement_matrix(model, p0)
        n, m, N, Pn = p0.n_x, p0.n_z, p0.n_particles, len(population)
        self.model, self.population, self.rng = model, population, rng
        self.n_candidates, self.n_x, self.n_particles = Pn, n, N
        self.covariance = bool(covariance)
        self._H = H
        self._rows = row_index(selected_rows(H))  # H that picks states: index rows instead of multiplying
        self._scheme = p0.resampling
        self._threshold_ess = np.array([p.resample_threshold * N for p in population])
        first = resampling_stream(rng)  # as every single filter of this seed derives it, before any draw
        self.resample_rngs = [first] + [copy.deepcopy(first) for _ in range(Pn - 1)]
        q_std = [_diagonal_std(p.Q) for p in population]
        self._diag = np.array([s is not None for s in q_std])
        self._q_std = np.stack([s if s is not None else np.zeros(n) for s in q_std]).T[:, :, None]  # (n, P, 1)
        self._q_chol = np.stack([np.linalg.cholesky(p.Q) for p in population])
        self._R = _stack(population, "R")
        # whitening of the measurement residual: e = L_R^-1 (z - H x), so that e^T e = r^T R^-1 r
        self._r_whiten = np.stack([np.linalg.inv(np.linalg.cholesky(p.R)) for p in population])
        # buffers kept between steps: fresh multi-megabyte temporaries cost page faults at every step
        self._noise = np.empty((n, N))
        self._scaled = np.empty((n, Pn, N)) if Pn > 1 else None
        self._D = np.empty((m, Pn, N))
        self._e = np.empty((Pn, m, N))
        self._logw = np.empty((Pn, N))
        self._logw_prior = np.empty((Pn, N))
        self._picked = np.empty(n * Pn * N)
        self._spare = None  # a cloud's memory for the next gather when every candidate resamples
        if self.covariance:
            self._Dx = np.empty((n, Pn, N))
            self._Dxw = np.empty((n, Pn, N))

        Z0 = rng.standard_normal((n, N))  # the single filter's initial draw, shared by every candidate
        X = _apply(np.stack([np.linalg.cholesky(p.P0) for p in population]), Z0)  # (P, n, N)
        X += _stack(population, "x0")[:, :, None]
        self._X = np.ascontiguousarray(X.transpose(1, 0, 2))  # (n, P, N): state rows for the model
        self.weights = np.full((Pn, N), 1.0 / N)
        self._uniform = np.ones(Pn, dtype=bool)  # weights known to be equal: skip their log in the update
        self.ess = np.full(Pn, float(N))
        self.resampled = np.zeros(Pn, dtype=bool)
        self.n_updates = 0
        self.n_resamples = np.zeros(Pn, dtype=int)
        self.n_degenerate_updates = np.zeros(Pn, dtype=int)
        self.n_underflow_updates = np.zeros(Pn, dtype=int)
        self._moments(self._X, self.weights)
        if self.covariance:
            self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
            self.y = np.zeros((Pn, m))
            self.S = self._innovation_covariance(self.P)

    def particles(self, i: int = 0) -> np.ndarray:
        """Candidate ``i``'s particles as an ``(N, n)`` read-only view (state axis last)."""
        v = self._X[:, i].T.view()
        v.setflags(write=False)
        return v

    def _moments(self, X: np.ndarray, W: np.ndarray) -> None:
        """``x`` (P, n), and with ``covariance`` ``P`` (P, n, n), of the (n, P, N) cloud ``X`` weighted by ``W``."""
        mean = _matmul(X.transpose(1, 0, 2), W[:, :, None])[:, :, 0]
        self.x = mean
        if self.covariance:
            D = np.subtract(X, mean.T[:, :, None], out=self._Dx)
            Dw = np.multiply(D, W, out=self._Dxw)
            P = _matmul(Dw.transpose(1, 0, 2), D.transpose(1, 2, 0))
            P += np.swapaxes(P, -1, -2)  # exact symmetry
            P *= 0.5
            self.P = P

    def _innovation_covariance(self, P: np.ndarray) -> np.ndarray:
        """``H P H^T + R`` per candidate (P, m, m)."""
        r = self._rows
        HPHT = P[:, r][:, :, r] if r is not None else self._H @ P @ self._H.T
        return HPHT + self._R

    def predict(self, u: np.ndarray) -> None:
        with np.errstate(over="ignore", invalid="ignore"):  # diverging particles are the update's business
            X = np.moveaxis(self.model.propagate(self._X.transpose(1, 2, 0), np.asarray(u, dtype=float)), -1, 0)
            if not (X.flags.c_contiguous and X.flags.writeable) or np.shares_memory(X, self._X):
                X = np.array(X, order="C")
            noise = self.rng.standard_normal(out=self._noise)  # the one draw each single filter makes
            if self._diag.all():
                # one candidate scales the normals in place (as the single filter always has); several share them
                scaled = noise[:, None, :] if self.n_candidates == 1 else self._scaled
                X += np.multiply(noise[:, None, :], self._q_std, out=scaled)
            else:
                d = self._diag
                if d.any():
                    X[:, d] += noise[:, None, :] * self._q_std[:, d]
                X[:, ~d] += _apply(self._q_chol[~d], noise).transpose(1, 0, 2)
            self._spare = self._X if self._spare is None else self._spare
            self._X = X
            if self.covariance:
                self._moments(X, self.weights)

    def update(self, z: np.ndarray) -> None:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # inf and NaN are handled here
            self._update(np.asarray(z, dtype=float))

    def _update(self, z: np.ndarray) -> None:
        X, W = self._X, self.weights
        self.n_updates += 1
        if self.covariance:  # moments of the predicted cloud (formed by predict)
            self.x_prior, self.P_prior = self.x, self.P
            r = self._rows
            self.y = z - (self.x_prior[:, r] if r is not None else (self._H @ self.x_prior[:, :, None])[:, :, 0])
            self.S = self._innovation_covariance(self.P_prior)
        if self._rows is not None:
            D = np.subtract(z[:, None, None], X[self._rows], out=self._D).transpose(1, 0, 2)  # residuals (P, m, N)
        else:
            D = z[:, None] - _apply(self._H, X.transpose(1, 0, 2))
        e = _apply(self._r_whiten, D, out=self._e)  # whitened residuals
        e *= e
        logw = np.sum(e, axis=1, out=self._logw)
        logw *= -0.5  # log-likelihood (P, N) up to a constant: -1/2 Mahalanobis^2
        best = logw.max(axis=1)
        for i in np.flatnonzero(np.isnan(best)):
            logw[i, np.isnan(logw[i])] = -np.inf
            best[i] = logw[i].max()
        weighted = ~self._uniform
        if weighted.any():
            if weighted.all():
                logw += np.log(W, out=self._logw_prior)
            else:
                logw[weighted] += np.log(W[weighted])
        top = logw.max(axis=1)
        ok = np.isfinite(top)
        self.n_underflow_updates += ok & (best < _LOG_TINY)
        if ok.all():
            logw -= top[:, None]  # log-sum-exp: the largest weight becomes exp(0) = 1
            Wn = np.exp(logw, out=logw)
            Wn /= Wn.sum(axis=1, keepdims=True)
        else:  # no particle explains z: that candidate keeps its prior weights (and moments)
            self.n_degenerate_updates += ~ok
            Wn = W.copy()
            lw = logw[ok] - top[ok, None]
            w = np.exp(lw, out=lw)
            w /= w.sum(axis=1, keepdims=True)
            Wn[ok] = w
        self._logw, self.weights = self.weights, Wn  # the old weights' memory holds the next log-weights
        self._uniform &= ~ok
        ess = 1.0 / _matmul(Wn[:, None, :], Wn[:, :, None])[:, 0, 0]
        self.ess = np.where(ok, ess, self.ess)
        self._moments(X, Wn)
        if self.covariance and not ok.all():
            self.x[~ok], self.P[~ok] = self.x_prior[~ok], self.P_prior[~ok]
        self.resampled = ok & (ess < self._threshold_ess)
        resample = np.flatnonzero(self.resampled)
        if resample.size:
            self._resample(X, Wn, resample)

    def _resample(self, X: np.ndarray, W: np.ndarray, rows: np.ndarray) -> None:
        """Resample the candidates ``rows`` of the cloud ``X`` (n, P, N) in place of their weights ``W``."""
        n, N, k = self.n_x, self.n_particles, rows.size
        # looked up at call time (not imported by name) so that a benchmark can time it
        src = resampling.resample_rows(self._scheme, W[rows], [self.resample_rngs[i] for i in rows],
                                       offsets=rows * N).ravel()
        if k == self.n_candidates and self._spare is not None and self._spare.shape == X.shape:
            out = self._spare  # every candidate: gather straight into the spare cloud and swap
            np.take(X.reshape(n, -1), src, axis=1, out=out.reshape(n, -1), mode="clip")  # indices are in range
            self._spare, self._X = X, out
        else:
            picked = self._picked[:n * k * N].reshape(n, k * N)
            np.take(X.reshape(n, -1), src, axis=1, out=picked, mode="clip")
            X[:, rows] = picked.reshape(n, k, N)
        W[rows] = 1.0 / N
        self._uniform[rows] = True
        self.n_resamples[rows] += 1


class ParticleFilter:
    """Bootstrap particle filter (see the module docstring): a ``ParticlePopulation`` of one.

    Attributes besides the ``Filter`` interface: ``weights`` (N,) and ``particles`` (N, n), read-only views
    valid until the next step; ``ess`` of the last update (before resampling), ``resampled`` (whether the last
    update resampled), counters ``n_updates``, ``n_resamples``, ``n_degenerate_updates`` and
    ``n_underflow_updates``; ``rng`` (initial cloud, process noise) and ``resample_rng`` (resampling draws).
    """

    name = "pf"

    def __init__(self, params: FilterParams, model: ProcessModel, rng: np.random.Generator):
        self._pop = ParticlePopulation([params], model, rng, covariance=True)
        self.model, self.params, self.rng = model, params, rng
        self.resample_rng = self._pop.resample_rngs[0]

    def predict(self, u: np.ndarray) -> None:
        self._pop.predict(u)

    def update(self, z: np.ndarray) -> None:
        self._pop.update(z)

    x = property(lambda self: self._pop.x[0], doc="State estimate (n,).")
    P = property(lambda self: self._pop.P[0], doc="State covariance (n, n) of the weighted cloud.")
    x_prior = property(lambda self: self._pop.x_prior[0], doc="Mean (n,) of the predicted cloud of the last update.")
    P_prior = property(lambda self: self._pop.P_prior[0], doc="Covariance (n, n) of that predicted cloud.")
    y = property(lambda self: self._pop.y[0], doc="Innovation z - H x_prior (m,) of the last update.")
    S = property(lambda self: self._pop.S[0], doc="Innovation covariance H P_prior H^T + R (m, m).")
    ess = property(lambda self: float(self._pop.ess[0]), doc="Effective sample size of the last update.")
    resampled = property(lambda self: bool(self._pop.resampled[0]), doc="Whether the last update resampled.")
    n_updates = property(lambda self: int(self._pop.n_updates))
    n_resamples = property(lambda self: int(self._pop.n_resamples[0]))
    n_degenerate_updates = property(lambda self: int(self._pop.n_degenerate_updates[0]))
    n_underflow_updates = property(lambda self: int(self._pop.n_underflow_updates[0]))

    @property
    def weights(self) -> np.ndarray:
        """Normalised particle weights (N,), read-only."""
        v = self._pop.weights[0].view()
        v.setflags(write=False)
        return v

    @property
    def particles(self) -> np.ndarray:
        """Particles as an ``(N, n)`` view (state axis last), read-only."""
        return self._pop.particles(0)
