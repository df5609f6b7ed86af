"""A population of filter tunings run at once, the population as a batch axis (for GA tuning).

``run_population(kind, population, model, commands, measurements)`` gives the posterior estimate of every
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
  Its weights are those of filterpy's ``MerweScaledSigmaPoints``, the object the single UKF uses.
  These two agree with the single filters to rounding: the batched products round differently from filterpy's
  2-D ``dot`` at the last bit, and the filter carries such differences as it would carry a change of x0 in its
  last bit (a UKF with alpha < 1 amplifies them most: its negative centre weight amplifies rounding).
* the particle filter is batch-first already: ``estimators.particle.ParticlePopulation`` (also named ``BatchedPF``
  here), of which ``ParticleFilter`` is the population of one. Common random numbers (one process-noise draw
  per step shared by every candidate, each candidate's own copy of the resampling stream), and candidate i
  equals, bit for bit, ``ParticleFilter(population[i], model, np.random.default_rng(seed))``. Only the
  estimate x is formed, not P (the costs need positions only).

A Kalman candidate whose numbers break down (a covariance that is not positive definite for the UKF's
Cholesky factor, or non-finite values) gets NaN from that step on, where the single filter would raise or
return non-finite values; the other candidates are unaffected, and the breakdown raises no numpy warnings.
"""

from __future__ import annotations

import copy
from typing import Sequence

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints

from .base import FilterLayout, FilterParams, ProcessModel, check_population, position_measurement
from .measurement import Measurement
from .particle import ParticlePopulation
from .particle.arrays import stack

def run_population(kind: type, population: Sequence[FilterParams], model: ProcessModel, commands: np.ndarray,
                   measurements: np.ndarray, *,
                   seed: int | np.random.SeedSequence | np.random.Generator | None = None) -> np.ndarray:
    """Posterior state estimates of every candidate: ``(P, n_steps, n)``.

    kind : the population class, ``BatchedEKF``, ``BatchedUKF``, ``ParticlePopulation`` or
        ``RegularisedParticlePopulation`` (the filter registry of ``quadsim.filters`` says which filter has which).
    population : P ``FilterParams`` for the same model (same n and m).
    commands : (n_steps, 2) inputs ``[F, tau]`` (N, N m), held over each step.
    measurements : (n_steps, 2) positions ``[p_n, h]`` (m), read with each candidate's own R, or a sequence of
        n_steps ``estimators.measurement.Measurement`` (any sensor, its model's R for every candidate); step k
        is predict(commands[k]) then update(measurements[k]).
    seed : required for "pf", ignored otherwise. Anything ``np.random.default_rng`` takes; a Generator is not
        advanced (the population starts from copies of its state). Candidate i then equals, bit for bit,
        ``ParticleFilter(population[i], model, np.random.default_rng(seed))`` (for a Generator, one in the
        same state) run over the same data.
    """
    particles = isinstance(kind, type) and issubclass(kind, ParticlePopulation)
    if kind not in (BatchedEKF, BatchedUKF) and not particles:
        raise ValueError(f"kind must be BatchedEKF, BatchedUKF or ParticlePopulation (or a subclass), got {kind!r}")
    commands = np.asarray(commands, dtype=float)
    if not isinstance(measurements, np.ndarray) and len(measurements) and isinstance(measurements[0], Measurement):
        measurements = list(measurements)
        if not all(isinstance(m, Measurement) for m in measurements):
            raise TypeError("measurements must be all Measurement objects or one (n_steps, 2) array")
        shape = (len(measurements),)
    else:
        measurements = np.asarray(measurements, dtype=float)
        shape = measurements.shape
    if commands.ndim != 2 or len(shape) not in (1, 2) or len(shape) == 1 and isinstance(measurements, np.ndarray) \
            or len(commands) != len(measurements):
        raise ValueError(f"commands and measurements must be (n_steps, k) arrays of one length, got shapes "
                         f"{commands.shape} and {shape}")
    if particles:
        if seed is None:
            raise ValueError("the particle filter needs seed (common random numbers for the population)")
        f = kind(population, model, _generator_copy(seed))
    else:
        f = kind(population, model)
    out = np.empty((f.n_candidates, len(commands), f.n_x))
    for k in range(len(commands)):
        f.predict(commands[k])
        f.update(measurements[k])
        out[:, k] = f.x
    for i in np.flatnonzero(f.failed_at >= 0):
        out[i, f.failed_at[i]:] = np.nan
    return out


def _generator_copy(seed) -> np.random.Generator:
    """A Generator in the state ``np.random.default_rng(seed)`` has, never the caller's own object."""
    if isinstance(seed, np.random.Generator):
        return copy.deepcopy(seed)
    return np.random.default_rng(seed)


def _mT(A: np.ndarray) -> np.ndarray:
    return np.swapaxes(A, -1, -2)


class _BatchedKalman(FilterLayout):
    """What the batched EKF and UKF share: stacked x (P, n), P (P, n, n), Q, R and the failures.

    ``update`` takes a bare ``z`` (m,), a reading of the position with each candidate's own R
    (``default_measurements[i]``), or a ``Measurement``, fused with its model's h, jacobian and R for every
    candidate (the single filters' state layout and measurement handling, ``base.FilterLayout``).
    """

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel):
        population = check_population(population)
        self._init_layout(model, population[0].n_x)
        self.default_measurements = [position_measurement(p.R) for p in population]
        self.model = model
        self.population = population
        self._x0, self._P0 = stack(population, "x0"), stack(population, "P0")
        self.x, self.P = self._x0.copy(), self._P0.copy()
        self.Q, self.R = stack(population, "Q"), stack(population, "R")
        self.n_candidates, self.n_x = self.x.shape
        #: step (0-based) at which each candidate's filter broke down, -1 while it has not
        self.failed_at = np.full(self.n_candidates, -1)
        self._k = 0  # predicts so far: step k (0-based) is predict k + 1
        self._updates_since_predict = 0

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

    def predict(self, u: np.ndarray) -> None:
        """``u`` (2,) for every candidate, or (P, 2): each candidate its own command (closed loop, each steers a
        vehicle of its own)."""
        self._k += 1
        with np.errstate(all="ignore"):  # a diverging candidate is failed by _check
            self._predict(np.asarray(u, dtype=float))
        self._updates_since_predict = 0

    def update(self, measurement) -> None:
        """A ``Measurement``, a bare position reading ``z`` (m,) for every candidate, or (P, m): each candidate's
        own reading of the position (closed loop), each read with the candidate's own R."""
        if not isinstance(measurement, Measurement) and np.ndim(measurement) == 2:
            z = np.asarray(measurement, dtype=float)
            m = self.default_measurements[0].R.shape[0]
            if z.shape != (self.n_candidates, m):
                raise ValueError(f"one reading per candidate must have shape ({self.n_candidates}, {m}), "
                                 f"got {z.shape}")
            sensor, bare = self.embedded(self.default_measurements[0]), True
        else:
            z, sensor, bare = self._reading(measurement, self.default_measurements[0])
        with np.errstate(all="ignore"):
            self._update(z, sensor, self.R if bare else sensor.R)
            self._check()
        self._updates_since_predict += 1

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

    @staticmethod
    def _measure(sensor, v: np.ndarray) -> np.ndarray:
        """``h(v)`` for states ``v`` (..., n): filterpy's ``Hx`` / ``hx``; a selection when H picks states."""
        return v[..., sensor.row_index] if sensor.row_index is not None else sensor.h(v)


class BatchedEKF(_BatchedKalman):
    """The EKF of ``estimators.ekf`` (filterpy's predict and update) for P candidates at once."""

    name = "ekf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel):
        super().__init__(population, model)
        self._I = np.eye(self.n_x)

    def _predict(self, u: np.ndarray) -> None:
        F = np.asarray(self.model.transition_matrix(self.x, u), dtype=float)  # at the previous posterior
        self.x = np.array(self.model.propagate(self.x, u), dtype=float)
        self.P = (F @ self.P) @ _mT(F) + self.Q

    def _update(self, z: np.ndarray, sensor, R: np.ndarray) -> None:
        P, r = self.P, sensor.row_index
        if r is not None:  # the products with a state-picking H are selections: the same numbers as filterpy's dot
            PHT = P[:, :, r]
            S = PHT[:, r] + R
        else:  # a linear sensor's H, or a nonlinear one's jacobian at each candidate's prior (P, m, n)
            H = sensor.H if sensor.H is not None else np.stack([sensor.jacobian(x) for x in self.x])
            PHT = P @ _mT(H)
            S = H @ PHT + R
        K = PHT @ self._solve_each(np.linalg.inv, S)
        y = z - self._measure(sensor, self.x)
        self.x = self.x + (K @ y[:, :, None])[:, :, 0]
        if r is not None:
            I_KH = np.repeat(self._I[None], len(P), axis=0)
            I_KH[:, :, r] -= K
        else:
            I_KH = self._I - K @ H
        self.P = (I_KH @ P) @ _mT(I_KH) + (K @ R) @ _mT(K)


class BatchedUKF(_BatchedKalman):
    """The UKF of ``estimators.ukf`` (filterpy's UnscentedKalmanFilter, Merwe sigma points) for P candidates."""

    name = "ukf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel):
        super().__init__(population, model)
        n = self.n_x
        # the single UKF's sigma-point weights, from the same filterpy object
        points = [MerweScaledSigmaPoints(n, alpha=p.alpha, beta=p.beta, kappa=p.kappa) for p in self.population]
        self.Wm = np.stack([pt.Wm for pt in points])
        self.Wc = np.stack([pt.Wc for pt in points])
        # lambda + n, formed as filterpy's sigma_points forms it: (alpha^2 (n + kappa) - n) + n
        self._scale = np.array([(pt.alpha**2 * (n + pt.kappa) - n) + n for pt in points])[:, None, None]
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

    def _predict(self, u: np.ndarray) -> None:
        sigmas = self._sigma_points(self.x, self.P)
        shape = sigmas.shape
        if u.ndim == 2:  # each candidate's own command, for each of its sigma points
            u = np.repeat(u, shape[1], axis=0)
        sigmas_f = np.asarray(self.model.propagate(sigmas.reshape(-1, self.n_x), u), dtype=float).reshape(shape)
        self.x, self.P = self._unscented_transform(sigmas_f, self.Q)
        self.sigmas_f = self._sigma_points(self.x, self.P)  # filterpy re-draws them from the prior

    def _update(self, z: np.ndarray, sensor, R: np.ndarray) -> None:
        if self._updates_since_predict:  # a later update in the step: sigma points of the last posterior
            self.sigmas_f = self._sigma_points(self.x, self.P)
        sigmas_h = self._measure(sensor, self.sigmas_f)
        zp, S = self._unscented_transform(sigmas_h, R)
        SI = self._solve_each(np.linalg.inv, S)
        Pxz = (_mT(self.sigmas_f - self.x[:, None, :]) * self.Wc[:, None, :]) @ (sigmas_h - zp[:, None, :])
        K = Pxz @ SI
        y = z - zp
        self.x = self.x + (K @ y[:, :, None])[:, :, 0]
        self.P = self.P - K @ (S @ _mT(K))


#: The particle filter's population form is the particle filter itself (``estimators.particle``).
BatchedPF = ParticlePopulation
