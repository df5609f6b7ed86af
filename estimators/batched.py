"""A population of filter tunings run at once, the population as a batch axis (SPEC section 6: GA tuning).

``run_population(name, population, model, commands, measurements)`` gives the posterior estimate of every
candidate at every step, ``(P, n_steps, n)``, from one vectorised pass over fixed data: step k is
``predict(commands[k])`` then ``update(measurements[k])``, as the single filters (``EKF``, ``UKF``,
``ParticleFilter``) are run one at a time. Candidates may differ in everything a ``FilterParams`` holds (Q, R,
x0, P0, alpha/beta/kappa, the resampling threshold); the particle filters share n_particles and the scheme.

Each batched filter does the single filter's arithmetic with a leading candidate axis:

* ``BatchedEKF``: x = propagate(x, u), F = transition_matrix(x, u) (both batched over candidates),
  P = F P F^T + Q; filterpy's update: S = H P H^T + R, K = P H^T S^-1, x += K (z - H x),
  P = (I - K H) P (I - K H)^T + K R K^T (Joseph form).
* ``BatchedUKF``: filterpy's ``UnscentedKalmanFilter`` with ``MerweScaledSigmaPoints`` per candidate: weights
  from each candidate's alpha, beta, kappa; sigma points x, x + U_k, x - U_k (k = 1..n) with U the upper
  Cholesky factor of (lambda + n) P (rows U_k); all P (2n + 1) sigma points through one ``propagate``; prior by
  the unscented transform plus Q; the update re-draws sigma points from the prior, as filterpy does.
  These two agree with the single filters to rounding: the batched products round differently from filterpy's
  2-D ``dot`` at the last bit, and the filter carries such differences as it would carry a 1e-16 change of x0
  (over 3000 steps ~1e-13 of each state's range for the EKF, up to ~1e-10 for a UKF with alpha < 1, whose
  negative centre weight amplifies rounding).
* ``BatchedPF``: the bootstrap particle filter on a ``(n, P, N)`` cloud (each state one contiguous row for the
  model). Common random numbers: every candidate draws from the same streams as a ``ParticleFilter`` built
  from the same seed: the process noise (one ``(n, N)`` draw per step, shared by every candidate, scaled by
  each candidate's Q) and, per candidate, its own resampling stream (``pf.resampling_stream``), which advances
  only when that candidate resamples. Every reduction (weighted mean, ESS, whitened residuals) is the single
  filter's BLAS call on a slice of the same shape, so the estimates are bit-for-bit those of the single
  filter (tested). Only the estimate x is formed, not P (the costs need positions only).

A Kalman candidate whose numbers break down (a covariance that is not positive definite for the UKF's
Cholesky factor, or non-finite values) gets NaN from that step on, where the single filter would raise or
return non-finite values; the other candidates are unaffected.
"""

from __future__ import annotations

import copy
from typing import Sequence

import numpy as np

from .base import FilterParams, ProcessModel, measurement_matrix
from .pf import _CHUNK, _LOG_TINY, resampling_stream, selected_rows
from .resampling import RESAMPLERS

NAMES = ("ekf", "ukf", "pf")


def run_population(name: str, population: Sequence[FilterParams], model: ProcessModel, commands: np.ndarray,
                   measurements: np.ndarray, *,
                   seed: int | np.random.SeedSequence | np.random.Generator | None = None) -> np.ndarray:
    """Posterior state estimates of every candidate: ``(P, n_steps, n)``.

    name : "ekf", "ukf" or "pf".
    population : P ``FilterParams`` for the same model (same n and m).
    commands : (n_steps, 2) inputs ``[F, tau]`` (N, N m), held over each step.
    measurements : (n_steps, 2) ``[p_n, h]`` (m); step k is predict(commands[k]) then update(measurements[k]).
    seed : required for "pf", ignored otherwise. Anything ``np.random.default_rng`` takes; a Generator is not
        advanced (the population starts from copies of its state). Candidate i then equals, bit for bit,
        ``ParticleFilter(population[i], model, np.random.default_rng(seed))`` (for a Generator, one in the
        same state) run over the same data.
    """
    key = name.lower()
    if key not in NAMES:
        raise ValueError(f"unknown filter {name!r}; choose one of {list(NAMES)}")
    commands = np.asarray(commands, dtype=float)
    measurements = np.asarray(measurements, dtype=float)
    if commands.ndim != 2 or measurements.ndim != 2 or len(commands) != len(measurements):
        raise ValueError(f"commands and measurements must be (n_steps, k) arrays of one length, got shapes "
                         f"{commands.shape} and {measurements.shape}")
    if key == "pf":
        if seed is None:
            raise ValueError("the particle filter needs seed (common random numbers for the population)")
        f = BatchedPF(population, model, _generator_copy(seed))
    else:
        f = (BatchedEKF if key == "ekf" else BatchedUKF)(population, model)
    out = np.empty((f.n_candidates, len(commands), f.n_x))
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging candidate must not spam the others' run
        for k in range(len(commands)):
            f.predict(commands[k])
            f.update(measurements[k])
            out[:, k] = f.x
    for i in np.flatnonzero(getattr(f, "failed_at", np.full(f.n_candidates, -1)) >= 0):
        out[i, f.failed_at[i]:] = np.nan
    return out


def _generator_copy(seed) -> np.random.Generator:
    """A Generator in the state ``np.random.default_rng(seed)`` has, never the caller's own object."""
    if isinstance(seed, np.random.Generator):
        return copy.deepcopy(seed)
    return np.random.default_rng(seed)


def _check_population(population: Sequence[FilterParams], model: ProcessModel) -> np.ndarray:
    """``model.H``, after checking that the population is non-empty and fits the model."""
    population = list(population)
    if not population:
        raise ValueError("the population is empty")
    for p in population:
        if not isinstance(p, FilterParams):
            raise TypeError(f"population members must be FilterParams, got {type(p).__name__}")
    H = measurement_matrix(model, population[0])
    for i, p in enumerate(population):
        if (p.n_x, p.n_z) != (population[0].n_x, population[0].n_z):
            raise ValueError(f"candidate {i} has n_x, n_z = {p.n_x}, {p.n_z}; candidate 0 has "
                             f"{population[0].n_x}, {population[0].n_z}")
    return H


def _stack(population, field: str) -> np.ndarray:
    return np.stack([np.asarray(getattr(p, field), dtype=float) for p in population])


def _mT(A: np.ndarray) -> np.ndarray:
    return np.swapaxes(A, -1, -2)


def _index(rows: np.ndarray | None):
    """``rows`` as a slice when they are consecutive (a view instead of a copy), else as they are."""
    if rows is not None and np.array_equal(rows, np.arange(rows[0], rows[0] + len(rows))):
        return slice(int(rows[0]), int(rows[0]) + len(rows))
    return rows


class _BatchedKalman:
    """What the batched EKF and UKF share: stacked x (P, n), P (P, n, n), Q, R and the failures."""

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel):
        population = list(population)
        self._H = _check_population(population, model)
        self._rows = _index(selected_rows(self._H))  # H @ v is v[rows] (exactly) when H picks states
        self.model = model
        self.population = population
        self._x0, self._P0 = _stack(population, "x0"), _stack(population, "P0")
        self.x, self.P = self._x0.copy(), self._P0.copy()
        self.Q, self.R = _stack(population, "Q"), _stack(population, "R")
        self.n_candidates, self.n_x = self.x.shape
        #: step (0-based) at which each candidate's filter broke down, -1 while it has not
        self.failed_at = np.full(self.n_candidates, -1)
        self._k = 0  # predicts so far: step k (0-based) is predict k + 1

    @property
    def failed(self) -> np.ndarray:
        return self.failed_at >= 0

    def _fail(self, bad: np.ndarray) -> None:
        """Mark candidates ``bad`` as failed and park them at x0, P0 so their arithmetic stays finite."""
        self.failed_at[bad & (self.failed_at < 0)] = max(self._k - 1, 0)
        self.x[bad], self.P[bad] = self._x0[bad], self._P0[bad]

    def _check(self) -> None:
        bad = ~np.isfinite(self.x).all(axis=1)  # a non-finite P makes x non-finite one step later
        if bad.any():
            self._fail(bad)

    def _solve_each(self, fn, A: np.ndarray) -> np.ndarray:
        """``fn(A)`` batched; if LAPACK refuses one matrix, candidate by candidate, failing the refused ones."""
        try:
            return fn(A)
        except np.linalg.LinAlgError:
            out = np.empty_like(A)
            bad = np.zeros(len(A), dtype=bool)
            for i in range(len(A)):
                try:
                    out[i] = fn(A[i])
                except np.linalg.LinAlgError:
                    bad[i] = True
                    out[i] = np.eye(A.shape[-1])
            self._fail(bad)
            return out

    def _measure(self, v: np.ndarray) -> np.ndarray:
        """``H v`` for states ``v`` (..., n): filterpy's ``Hx`` / ``hx``."""
        return v[..., self._rows] if self._rows is not None else v @ self._H.T


class BatchedEKF(_BatchedKalman):
    """The EKF of ``estimators.ekf`` (filterpy's predict and update) for P candidates at once."""

    name = "ekf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel):
        super().__init__(population, model)
        self._I = np.eye(self.n_x)

    def predict(self, u: np.ndarray) -> None:
        self._k += 1
        u = np.asarray(u, dtype=float)
        F = np.asarray(self.model.transition_matrix(self.x, u), dtype=float)  # at the previous posterior
        self.x = np.array(self.model.propagate(self.x, u), dtype=float)
        self.P = (F @ self.P) @ _mT(F) + self.Q

    def update(self, z: np.ndarray) -> None:
        z = np.asarray(z, dtype=float)
        P, R, r = self.P, self.R, self._rows
        # with a state-picking H, the products with H are selections: the same numbers as filterpy's dot
        PHT = P[:, :, r] if r is not None else P @ self._H.T
        S = (PHT[:, r] if r is not None else self._H @ PHT) + R
        K = PHT @ self._solve_each(np.linalg.inv, S)
        y = z - self._measure(self.x)
        self.x = self.x + (K @ y[:, :, None])[:, :, 0]
        if r is not None:
            I_KH = np.repeat(self._I[None], len(P), axis=0)
            I_KH[:, :, r] -= K
        else:
            I_KH = self._I - K @ self._H
        self.P = (I_KH @ P) @ _mT(I_KH) + (K @ R) @ _mT(K)
        self._check()


class BatchedUKF(_BatchedKalman):
    """The UKF of ``estimators.ukf`` (filterpy's UnscentedKalmanFilter, Merwe sigma points) for P candidates."""

    name = "ukf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel):
        super().__init__(population, model)
        n = self.n_x
        alpha, beta, kappa = (np.array([getattr(p, k) for p in self.population]) for k in ("alpha", "beta", "kappa"))
        lam = alpha**2 * (n + kappa) - n  # MerweScaledSigmaPoints._compute_weights
        c = 0.5 / (n + lam)
        self.Wm = np.repeat(c[:, None], 2 * n + 1, axis=1)
        self.Wc = self.Wm.copy()
        self.Wc[:, 0] = lam / (n + lam) + (1 - alpha**2 + beta)
        self.Wm[:, 0] = lam / (n + lam)
        self._scale = (lam + n)[:, None, None]
        self.sigmas_f = self._sigma_points(self.x, self.P)

    def _sigma_points(self, x: np.ndarray, P: np.ndarray) -> np.ndarray:
        """(P, 2n + 1, n): x, then x + U_k, then x - U_k, U upper Cholesky of (lambda + n) P."""
        n = self.n_x
        # filterpy: scipy's upper factor U (U^T U = A, from A's upper triangle) = the lower factor of A^T, transposed
        U = _mT(self._solve_each(np.linalg.cholesky, _mT(self._scale * P)))
        sigmas = np.empty((len(x), 2 * n + 1, n))
        sigmas[:, 0] = x
        np.add(x[:, None, :], U, out=sigmas[:, 1:n + 1])
        np.subtract(x[:, None, :], U, out=sigmas[:, n + 1:])
        return sigmas

    def _unscented_transform(self, sigmas: np.ndarray, noise_cov: np.ndarray):
        """filterpy's unscented_transform: x = Wm . sigmas, P = Y^T diag(Wc) Y + noise."""
        x = (self.Wm[:, None, :] @ sigmas)[:, 0]
        Y = sigmas - x[:, None, :]
        return x, _mT(Y) @ (self.Wc[:, :, None] * Y) + noise_cov

    def predict(self, u: np.ndarray) -> None:
        self._k += 1
        u = np.asarray(u, dtype=float)
        sigmas = self._sigma_points(self.x, self.P)
        shape = sigmas.shape
        sigmas_f = np.asarray(self.model.propagate(sigmas.reshape(-1, self.n_x), u), dtype=float).reshape(shape)
        self.x, self.P = self._unscented_transform(sigmas_f, self.Q)
        self.sigmas_f = self._sigma_points(self.x, self.P)  # filterpy re-draws them from the prior

    def update(self, z: np.ndarray) -> None:
        z = np.asarray(z, dtype=float)
        sigmas_h = self._measure(self.sigmas_f)
        zp, S = self._unscented_transform(sigmas_h, self.R)
        SI = self._solve_each(np.linalg.inv, S)
        Pxz = (_mT(self.sigmas_f - self.x[:, None, :]) * self.Wc[:, None, :]) @ (sigmas_h - zp[:, None, :])
        K = Pxz @ SI
        y = z - zp
        self.x = self.x + (K @ y[:, :, None])[:, :, 0]
        self.P = self.P - K @ (S @ _mT(K))
        self._check()


def _stacked_matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``pf._matmul`` per candidate: A (P, n, N) @ B (P, N, k), summed over the same chunks of N."""
    N = A.shape[-1]
    if N <= _CHUNK:
        return A @ B
    out = A[..., :_CHUNK] @ B[..., :_CHUNK, :]
    for i in range(_CHUNK, N, _CHUNK):
        out += A[..., i:i + _CHUNK] @ B[..., i:i + _CHUNK, :]
    return out


def _stacked_apply(M: np.ndarray, X: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``pf._apply`` per candidate: M (P, k, n) @ X (P, n, N) or (n, N), in the same column chunks of N."""
    N = X.shape[-1]
    if out is None:
        out = np.empty(np.broadcast_shapes(M.shape[:-2], X.shape[:-2]) + (M.shape[-2], N))
    if N <= _CHUNK:
        return np.matmul(M, X, out=out)
    for i in range(0, N, _CHUNK):
        np.matmul(M, X[..., i:i + _CHUNK], out=out[..., i:i + _CHUNK])
    return out


def _diagonal_q_std(Q: np.ndarray) -> np.ndarray | None:
    """``ParticleFilter._q_std``: sqrt(diag Q) for a diagonal Q, else None."""
    return np.sqrt(np.diag(Q)).copy() if np.count_nonzero(Q - np.diag(np.diag(Q))) == 0 else None


class BatchedPF:
    """``ParticleFilter`` for P candidates at once with common random numbers (see the module docstring).

    ``rng`` is consumed as a single filter would consume it (initial cloud, process noise); each candidate's
    resampling stream is ``resampling_stream`` of ``rng`` as given. Attributes: ``x`` (P, n) of the last update,
    ``weights`` (P, N), ``ess`` (P,), counters ``n_resamples``, ``n_degenerate_updates``, ``n_underflow_updates``
    (P,), and ``particles(i)``, candidate i's cloud (N, n).
    """

    name = "pf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel, rng: np.random.Generator):
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        population = list(population)
        H = _check_population(population, model)
        for field in ("n_particles", "resampling"):
            values = sorted({getattr(p, field) for p in population})
            if len(values) > 1:
                raise ValueError(f"the candidates of one batched particle filter must share {field}, got {values}")
        p0 = population[0]
        n, N, Pn = p0.n_x, p0.n_particles, len(population)
        self.model, self.population, self.rng = model, population, rng
        self.n_candidates, self.n_x, self.n_particles = Pn, n, N
        self._H = H
        self._rows = _index(selected_rows(H))
        self._scheme = p0.resampling
        self._threshold_ess = np.array([p.resample_threshold * N for p in population])
        first = resampling_stream(rng)  # as every single filter of this seed derives it, before any draw
        self.resample_rngs = [copy.deepcopy(first) for _ in range(Pn)]
        q_std = [_diagonal_q_std(p.Q) for p in population]
        self._diag = np.array([s is not None for s in q_std])
        self._q_std = np.stack([s if s is not None else np.zeros(n) for s in q_std]).T[:, :, None]  # (n, P, 1)
        self._q_chol = np.stack([np.linalg.cholesky(p.Q) for p in population])
        self._r_whiten = np.stack([np.linalg.inv(np.linalg.cholesky(p.R)) for p in population])
        # buffers kept between steps: fresh multi-megabyte temporaries cost page faults at every step
        self._noise = np.empty((n, N))
        self._scaled = np.empty((n, Pn, N))
        self._D = np.empty((p0.n_z, Pn, N))
        self._e = np.empty((Pn, p0.n_z, N))
        self._logw = np.empty((Pn, N))
        self._logw_prior = np.empty((Pn, N))
        self._picked = np.empty(n * Pn * N)

        Z0 = rng.standard_normal((n, N))  # the single filter's initial draw, shared by every candidate
        X = _stacked_apply(np.stack([np.linalg.cholesky(p.P0) for p in population]), Z0)  # (P, n, N)
        X += _stack(population, "x0")[:, :, None]
        self._X = np.ascontiguousarray(X.transpose(1, 0, 2))  # (n, P, N): state rows for the model
        self.weights = np.full((Pn, N), 1.0 / N)
        self._uniform = np.ones(Pn, dtype=bool)  # weights known to be equal: the single filter skips their log
        self.ess = np.full(Pn, float(N))
        self.x = self._mean(self._X, self.weights)
        self.n_resamples = np.zeros(Pn, dtype=int)
        self.n_degenerate_updates = np.zeros(Pn, dtype=int)
        self.n_underflow_updates = np.zeros(Pn, dtype=int)

    def particles(self, i: int) -> np.ndarray:
        """Candidate ``i``'s particles (N, n) (a copy)."""
        return self._X[:, i].T.copy()

    @staticmethod
    def _mean(X: np.ndarray, W: np.ndarray) -> np.ndarray:
        """(P, n) weighted means of the (n, P, N) cloud: ``ParticleFilter._moments``' mean per candidate."""
        return _stacked_matmul(X.transpose(1, 0, 2), W[:, :, None])[:, :, 0]

    def predict(self, u: np.ndarray) -> None:
        X = np.moveaxis(self.model.propagate(self._X.transpose(1, 2, 0), np.asarray(u, dtype=float)), -1, 0)
        if not (X.flags.c_contiguous and X.flags.writeable) or np.shares_memory(X, self._X):
            X = np.array(X, order="C")
        noise = self.rng.standard_normal(out=self._noise)  # the one draw each single filter makes
        if self._diag.all():
            X += np.multiply(noise[:, None, :], self._q_std, out=self._scaled)
        else:
            d = self._diag
            if d.any():
                X[:, d] += noise[:, None, :] * self._q_std[:, d]
            X[:, ~d] += _stacked_apply(self._q_chol[~d], noise).transpose(1, 0, 2)
        self._X = X

    def update(self, z: np.ndarray) -> None:
        z = np.asarray(z, dtype=float)
        X, W = self._X, self.weights
        if self._rows is not None:
            D = np.subtract(z[:, None, None], X[self._rows], out=self._D).transpose(1, 0, 2)  # residuals (P, m, N)
        else:
            D = z[:, None] - _stacked_apply(self._H, X.transpose(1, 0, 2))
        e = _stacked_apply(self._r_whiten, D, out=self._e)  # whitened residuals
        e *= e
        logw = np.sum(e, axis=1, out=self._logw)
        logw *= -0.5  # log-likelihood (P, N) up to a constant
        best = logw.max(axis=1)
        for i in np.flatnonzero(np.isnan(best)):
            logw[i, np.isnan(logw[i])] = -np.inf
            best[i] = logw[i].max()
        weighted = ~self._uniform
        if weighted.any():
            with np.errstate(divide="ignore"):
                if weighted.all():
                    logw += np.log(W, out=self._logw_prior)
                else:
                    logw[weighted] += np.log(W[weighted])
        top = logw.max(axis=1)
        ok = np.isfinite(top)
        self.n_underflow_updates += ok & (best < _LOG_TINY)
        if ok.all():
            logw -= top[:, None]
            Wn = np.exp(logw, out=logw)
            Wn /= Wn.sum(axis=1, keepdims=True)
        else:  # no particle explains z: that candidate keeps its prior weights (and x = the prior mean)
            self.n_degenerate_updates += ~ok
            Wn = W.copy()
            lw = logw[ok] - top[ok, None]
            w = np.exp(lw, out=lw)
            w /= w.sum(axis=1, keepdims=True)
            Wn[ok] = w
        self._logw, self.weights = self.weights, Wn  # the old weights' memory holds the next log-weights
        self._uniform &= ~ok
        ess = 1.0 / _stacked_matmul(Wn[:, None, :], Wn[:, :, None])[:, 0, 0]
        self.ess = np.where(ok, ess, self.ess)
        self.x = self._mean(X, Wn)
        resample = np.flatnonzero(ok & (ess < self._threshold_ess))
        if resample.size:
            N, k = self.n_particles, resample.size
            src = _resample_rows(self._scheme, Wn[resample], [self.resample_rngs[i] for i in resample], resample * N)
            picked = self._picked[:self.n_x * k * N].reshape(self.n_x, k * N)
            np.take(X.reshape(self.n_x, -1), src, axis=1, out=picked, mode="clip")  # indices are in range
            X[:, resample] = picked.reshape(self.n_x, k, N)
            Wn[resample] = 1.0 / N
            self._uniform[resample] = True
            self.n_resamples[resample] += 1


def _resample_rows(scheme: str, W: np.ndarray, rngs: list, first: np.ndarray) -> np.ndarray:
    """``estimators.resampling`` scheme applied to each row of ``W`` (k, N) with its own generator: the
    concatenated indices (k N,), row j's shifted by ``first[j]`` (where its particles start in a flat cloud).
    Systematic and stratified are vectorised over the rows with the single functions' operations (the same
    numbers, tested); the others call them row by row."""
    k, n = W.shape
    if scheme in ("systematic", "stratified"):
        c = np.cumsum(W, axis=1)  # resampling._cumulative, row by row
        c /= c[:, -1:].copy()
        c[:, -1] = 1.0
        if scheme == "systematic":
            u = np.array([rng.random() for rng in rngs])
            below = c
            below *= n  # ceil(c n - u), in place
            below -= u[:, None]
            np.ceil(below, out=below)
            np.clip(below, 0, n, out=below)
        else:
            u = np.stack([rng.random(n) for rng in rngs])
            nc = c * n
            fl = np.floor(nc)
            fl_int = np.minimum(fl.astype(np.intp), n - 1)
            below = fl + (np.take_along_axis(u, fl_int, axis=1) < nc - fl)
            np.minimum(below, n, out=below)
        counts = np.diff(below, axis=1, prepend=0.0).astype(np.intp)
        return np.repeat((first[:, None] + np.arange(n)).ravel(), counts.ravel())
    resampler = RESAMPLERS[scheme]
    return np.concatenate([resampler(W[j], rngs[j]) + first[j] for j in range(k)])
