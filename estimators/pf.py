"""Bootstrap (sampling-importance-resampling) and regularised particle filters, vectorised over particles and
over candidates.

Particles ``X^i`` (N of them) with normalised weights ``w^i``; per step:

* predict: ``X^i <- propagate(X^i, u) + v^i``, ``v^i ~ N(0, Q)`` (the process model as the proposal);
* update, for a measurement ``z`` of a sensor with model ``h`` and noise covariance ``R``:
  ``log w^i <- log w^i - 1/2 (z - h(X^i))^T R^-1 (z - h(X^i))`` (for a linear sensor ``h(X) = H X``, an index
  when H picks states), normalised by log-sum-exp so that no likelihood underflows; ESS = 1 / sum (w^i)^2;
  resample (``estimators.resampling``) when ESS < resample_threshold * N;
* estimate: ``x = sum w^i X^i`` and ``P = sum w^i (X^i - x)(X^i - x)^T`` from the weighted cloud before
  resampling (resampling only adds noise to these moments).

Regularised (``regularised=True``, Musso, Oudjane & Le Gland 2001): resampling copies particles, and with a
small Q some state (the pitch of a vehicle observed by its position only) loses its spread to a few copies
after a few resamplings. After each resampling every particle moves by ``h D eps``, ``eps ~ N(0, I)``: a
Gaussian kernel of covariance ``h^2 S``, with ``S = D D^T`` (Cholesky) the weighted covariance of the cloud
that was resampled and ``h = bandwidth_scale * h_opt``, ``h_opt = (4 / (N (n + 2)))^(1 / (n + 4))`` (the
bandwidth that minimises the integrated squared error of a Gaussian density's kernel estimate). That kernel
alone adds ``h^2 S`` to the covariance at every resampling: in a direction the measurements do not bound (the
pitch, whose likelihood repeats every 2 pi) the spread then grows geometrically. With ``shrink`` (the default
of ``RegularisedParticleFilter``; Liu & West 2001) each resampled particle is first pulled towards the weighted
mean ``x``, ``X^i <- x + a (X^i - x)`` with ``a = sqrt(1 - h^2)``, so that the kernel keeps the mean and the
covariance ``S`` (in expectation; for h > 1, a = 0 and the covariance grows to ``h^2 S``). Where ``S`` is
not positive definite (fewer than n + 1 particles kept weight: an update that one particle explained far
better than the rest) the kernel takes the covariance of the predicted cloud with its prior weights instead
(``n_kernel_fallbacks`` counts these), so the cloud regains full rank; where that fails too, nothing moves.

The innovation ``y`` and ``S`` come from the predicted cloud, so NIS is defined as for the Kalman filters: for a
linear sensor ``y = z - H x_prior`` and ``S = H P_prior H^T + R``; for any other, the predicted readings'
weighted mean ``z_hat = sum w^i h(X^i)``, ``y = z - z_hat`` and ``S = sum w^i (h(X^i) - z_hat)(...)^T + R``.

One implementation, batch-first: ``ParticlePopulation`` runs P filters (candidate tunings, e.g. a GA
population) on a ``(n, P, N)`` cloud, each state one contiguous row for the batched model, and
``ParticleFilter`` is a population of one. Every reduction over particles (weighted mean, covariance, ESS,
whitened residuals) is one BLAS call per candidate on a slice of the same shape whatever P is, so a candidate's
numbers do not depend on the population it runs in (tested bit for bit).

Randomness: all of it comes from the ``numpy.random.Generator`` given at construction. The initial cloud
``N(x0, P0)`` is drawn from it; the process noise from ``noise_rng = kernels.noise_stream(rng)``, an SFC64
generator seeded from four draws of ``rng`` after the initial cloud's (so that the compiled kernel can draw
the same normals, ``estimators.kernels``); the resampling draws from ``resampling_stream(rng)``, a stream
derived from its state at construction. Separate streams, so that the process noise does not depend on when
the filter resampled. In a population every candidate sees the same normals (one ``(n, N)`` draw per
step, scaled by each candidate's Q: common random numbers) and has its own copy of the resampling stream,
which advances only when that candidate resamples; the regularised filter's kernel draws likewise come from
a third stream, ``kernel_stream(rng)``, one copy per candidate, drawn ``(n, N)`` normals at each of its
resamplings: candidate i of a population built from ``rng`` equals,
bit for bit, ``ParticleFilter(population[i], model, rng')`` with ``rng'`` in the same state as ``rng``.

Speed: with numba installed (``estimators.kernels``), the quadrotor's RK4 step with the diagonal process noise,
the normals and systematic resampling with its gather run as compiled kernels that give the same particles and
weights bit for bit, and the moments of a six-state cloud as one that gives them to rounding (its sums run in
SIMD lanes); ``compiled=False`` (or ``QUADSIM_NO_NUMBA=1``) runs the plain-numpy path, the tested reference.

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

from .capabilities import ReportsParticles
from . import kernels, resampling
from .base import FilterLayout, FilterParams, ProcessModel, check_population, position_measurement
from .model import QuadrotorModel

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


def _weighted_moments(X: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``x = sum w^i X^i`` (n, 1) and covariance ``sum w^i (X^i - x)(X^i - x)^T`` (n, n) of one candidate's
    cloud ``X`` (n, N) with weights ``w`` (N,)."""
    mean = _matmul(X[None], w[None, :, None])[0]  # (n, 1)
    D = X - mean
    C = _matmul((D * w)[None], D.T[None])[0]
    C += C.T  # exact symmetry
    C *= 0.5
    return mean, C


def _kernel_factor(C: np.ndarray) -> np.ndarray | None:
    """Cholesky factor of a finite positive-definite ``C``, else None."""
    if not np.all(np.isfinite(C)):
        return None
    try:
        return np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        return None


def _diagonal_std(Q: np.ndarray) -> np.ndarray | None:
    """sqrt(diag Q) for a diagonal Q (scale the normals row by row instead of a matrix product), else None."""
    return np.sqrt(np.diag(Q)).copy() if np.count_nonzero(Q - np.diag(np.diag(Q))) == 0 else None


def _stack(population: Sequence[FilterParams], field: str) -> np.ndarray:
    return np.stack([np.asarray(getattr(p, field), dtype=float) for p in population])


class ParticlePopulation(FilterLayout):
    """P bootstrap (or regularised) particle filters (candidate tunings) run at once with common random numbers.

    population : P ``FilterParams`` for one model; they may differ in Q, R, x0, P0, resample_threshold and
        bandwidth_scale and must share n_particles and the resampling scheme.
    rng : consumed as one ``ParticleFilter`` built from it would consume it (see the module docstring).
    regularised : jitter the particles after each resampling (the regularised PF; see the module docstring),
        each candidate with its own ``bandwidth_scale``; without it the bootstrap filter (bandwidth_scale
        unused).
    shrink : with ``regularised``, pull the resampled particles towards the mean so that the kernel keeps the
        covariance (see the module docstring); without it the plain kernel, which adds ``h^2 S``.
    compiled : run the predict as one compiled kernel (``estimators.kernels``; the same particles): None (default)
        when numba is there, the model is the quadrotor's with one RK4 step per filter step and every Q is
        diagonal; True insists (ValueError if it cannot), False runs the plain-numpy path everywhere (normals,
        resampling and moments too).
    covariance : also form the covariance ``P`` of each candidate, the predicted moments ``x_prior``,
        ``P_prior`` and the innovation ``y``, ``S`` (what a single filter reports); without it (tuning) only
        the posterior mean ``x`` is formed, after each update.

    ``update`` takes a bare ``z`` (m,), a reading of the position with each candidate's own R
    (``default_measurements[i]``, what tuning varies), or a ``Measurement``, fused with its model's h and R for
    every candidate.

    Attributes, per candidate along the first axis: ``x`` (P, n); with ``covariance`` also ``P`` (P, n, n),
    ``x_prior``, ``P_prior``, ``y`` (P, m), ``S`` (P, m, m); ``weights`` (P, N), ``ess`` (P,) of the last
    update (before resampling), ``resampled`` (P,) bool, counters ``n_resamples``, ``n_degenerate_updates``,
    ``n_underflow_updates`` (P,) and ``n_updates``; ``resample_rngs``, each candidate's resampling stream;
    ``particles(i)``, candidate i's cloud (N, n). Regularised also: ``kernel_rngs``, each candidate's kernel
    stream, ``bandwidth`` (P,) each candidate's h, and ``n_kernel_fallbacks`` (P,).
    """

    name = "pf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel, rng: np.random.Generator, *,
                 covariance: bool = False, regularised: bool = False, shrink: bool = True,
                 compiled: bool | None = None):
        population = self._init_population(population, model, rng, covariance, compiled)
        Pn, n, N, m = self.n_candidates, self.n_x, self.n_particles, population[0].n_z
        if regularised:
            self.name = "rpf"
            self._init_kernel(rng, n, shrink)
        q_std = [_diagonal_std(p.Q) for p in population]
        self._diag = np.array([s is not None for s in q_std])
        self._all_diag = bool(self._diag.all())
        self._q_std = np.stack([s if s is not None else np.zeros(n) for s in q_std]).T[:, :, None]  # (n, P, 1)
        self._q_chol = np.stack([np.linalg.cholesky(p.Q) for p in population])
        # whitening of the measurement residual: e = L_R^-1 (z - H x), so that e^T e = r^T R^-1 r
        self._r_whiten = np.stack([np.linalg.inv(np.linalg.cholesky(p.R)) for p in population])
        self._sensor_whiten: dict[int, tuple] = {}  # per sensor model seen: (model, L_R^-1)
        # buffers kept between steps: fresh multi-megabyte temporaries cost page faults at every step
        self._noise = np.empty((n, N))
        self._scaled = np.empty((n, Pn, N)) if Pn > 1 else None
        self._residuals: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # per measurement size m
        self._logw = np.empty((Pn, N))
        self._picked = np.empty(n * Pn * N)
        if self.covariance:
            self._Dx = np.empty((n, Pn, N))
            self._Dxw = np.empty((n, Pn, N))

        Z0 = rng.standard_normal((n, N))  # the single filter's initial draw, shared by every candidate
        self.noise_rng = kernels.noise_stream(rng)
        # the compiled ziggurat draws the same normals (None: numpy draws them)
        self._noise_words = kernels.live_state(self.noise_rng) if compiled is not False else None
        self._compiled = self._use_compiled(compiled)
        if self._compiled:
            self._t1, self._te = np.empty((Pn, N)), np.empty((Pn, N))
        X = _apply(np.stack([np.linalg.cholesky(p.P0) for p in population]), Z0)  # (P, n, N)
        X += _stack(population, "x0")[:, :, None]
        self._X = np.ascontiguousarray(X.transpose(1, 0, 2))  # (n, P, N): state rows for the model
        self._start_estimate(m)

    def _start_estimate(self, m: int) -> None:
        """The estimate of the initial cloud ``self._X``; with covariances, also the prior of the first update and,
        before it, y = 0 and S of the default measurement."""
        self._moments(self._X, self.weights)
        if self.covariance:
            self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
            self.y = np.zeros((self.n_candidates, m))
            self.S = self._linear_innovation_covariance(self.embedded(self.default_measurements[0]), self.P,
                                                        self._R)

    def _init_population(self, population: Sequence[FilterParams], model: ProcessModel, rng: np.random.Generator,
                         covariance: bool, compiled: bool | None = None) -> list[FilterParams]:
        """What every particle population shares (this one and ``estimators.rbpf``'s): the checks, the state
        layout, the resampling streams and thresholds, the default measurements and the counters."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        population = check_population(population)
        for field in ("n_particles", "resampling"):
            values = sorted({getattr(p, field) for p in population})
            if len(values) > 1:
                raise ValueError(f"the candidates of one particle-filter population must share {field}, got {values}")
        p0 = population[0]
        n, N, Pn = p0.n_x, p0.n_particles, len(population)
        self._init_layout(model, n)
        self.model, self.population, self.rng = model, population, rng
        self.n_candidates, self.n_x, self.n_particles = Pn, n, N
        self.covariance = bool(covariance)
        #: what a bare z is a reading of, per candidate: the position with that candidate's R
        self.default_measurements = [position_measurement(p.R) for p in population]
        self._scheme = p0.resampling
        self._threshold_ess = np.array([p.resample_threshold * N for p in population])
        first = resampling_stream(rng)  # as every single filter of this seed derives it, before any draw
        self.resample_rngs = [first] + [copy.deepcopy(first) for _ in range(Pn - 1)]
        self.regularised = False
        # kernels that need no particular model: systematic resampling in one pass, the moments of six states
        self._kernels = kernels.AVAILABLE and compiled is not False
        self._R = _stack(population, "R")
        self._logw_prior = np.empty((Pn, N))
        self._spare = None  # a cloud's memory for the next gather when every candidate resamples
        self.weights = np.full((Pn, N), 1.0 / N)
        self._uniform = np.ones(Pn, dtype=bool)  # weights known to be equal: skip their log in the update
        self.ess = np.full(Pn, float(N))
        self.resampled = np.zeros(Pn, dtype=bool)
        self.n_updates = 0
        self.n_resamples = np.zeros(Pn, dtype=int)
        self.n_degenerate_updates = np.zeros(Pn, dtype=int)
        self.n_underflow_updates = np.zeros(Pn, dtype=int)
        return population

    def _use_compiled(self, compiled: bool | None) -> bool:
        """Whether predict runs the compiled kernel: asked for (True), or by default (None) when numba is there,
        the model is the quadrotor's (one RK4 step per filter step) and every Q is diagonal."""
        fits = (kernels.AVAILABLE and type(self.model) is QuadrotorModel and self.model.substeps == 1
                and self._all_diag and self.n_x == 6)
        if compiled and not fits:
            raise ValueError("the compiled predict needs numba, the quadrotor model with substeps = 1 and a "
                             "diagonal Q")
        return fits if compiled is None else bool(compiled)

    def _init_kernel(self, rng: np.random.Generator, n_kernel: int, shrink: bool) -> None:
        """The regularised filter's kernel on the first ``n_kernel`` rows of the cloud (every state here; the
        sampled states of ``estimators.rbpf``): its streams, bandwidths and shrinkage."""
        Pn, N = self.n_candidates, self.n_particles
        self.regularised = True
        self._kernel_rows = n_kernel
        kernel = kernel_stream(rng)
        self.kernel_rngs = [kernel] + [copy.deepcopy(kernel) for _ in range(Pn - 1)]
        self.bandwidth = np.array([p.bandwidth_scale for p in self.population]) * optimal_bandwidth(N, n_kernel)
        self.shrink = bool(shrink)
        self._shrinkage = np.sqrt(np.maximum(0.0, 1.0 - self.bandwidth ** 2))
        self.n_kernel_fallbacks = np.zeros(Pn, dtype=int)

    # A copy (copy.deepcopy: a trial's fusion of delayed readings copies its filters every step) has a generator of
    # its own; the compiled draw's view of the state words must point into that one, not into the original's memory
    # (else the copy falls back to numpy's draw: the same numbers, ~2/3 slower a predict at 5000 particles).
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_noise_words"] = self._noise_words is not None  # whether the compiled draw was in use
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._noise_words = kernels.live_state(self.noise_rng) if state["_noise_words"] else None

    def particles(self, i: int = 0) -> np.ndarray:
        """Candidate ``i``'s particles as an ``(N, n)`` read-only view (state axis last)."""
        v = self._X[:, i].T.view()
        v.setflags(write=False)
        return v

    def _moments(self, X: np.ndarray, W: np.ndarray) -> None:
        """``x`` (P, n), and with ``covariance`` ``P`` (P, n, n), of the (n, P, N) cloud ``X`` weighted by ``W``
        (for six states, one compiled pass per candidate when the kernels are on: the same to rounding)."""
        if self._kernels and X.shape[0] == 6:
            self.x = np.empty((self.n_candidates, 6))
            P = np.empty((self.n_candidates if self.covariance else 0, 6, 6))
            kernels.weighted_moments(X, W, self.x, P)
            if self.covariance:
                self.P = P
            return
        mean = _matmul(X.transpose(1, 0, 2), W[:, :, None])[:, :, 0]
        self.x = mean
        if self.covariance:
            D = np.subtract(X, mean.T[:, :, None], out=self._Dx)
            Dw = np.multiply(D, W, out=self._Dxw)
            P = _matmul(Dw.transpose(1, 0, 2), D.transpose(1, 2, 0))
            P += P.transpose(0, 2, 1)  # exact symmetry
            P *= 0.5
            self.P = P

    @staticmethod
    def _linear_innovation_covariance(sensor, P: np.ndarray, R: np.ndarray) -> np.ndarray:
        """``H P H^T + R`` per candidate (P, m, m) for a linear sensor."""
        r = sensor.row_index
        if isinstance(r, slice):
            HPHT = P[:, r, r]
        else:
            HPHT = P[:, r][:, :, r] if r is not None else sensor.H @ P @ sensor.H.T
        return HPHT + R

    def _buffers(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """(residuals (m, P, N), whitened (P, m, N)) buffers for readings of size m."""
        hit = self._residuals.get(m)
        if hit is None:
            hit = self._residuals[m] = (np.empty((m, self.n_candidates, self.n_particles)),
                                        np.empty((self.n_candidates, m, self.n_particles)))
        return hit

    def _whitening(self, sensor) -> np.ndarray:
        """``L_R^-1`` (m, m) of a sensor's R, so that e = L_R^-1 r has e^T e = r^T R^-1 r."""
        hit = self._sensor_whiten.get(id(sensor.model))
        if hit is None or hit[0] is not sensor.model:
            if len(self._sensor_whiten) >= self._CACHE:
                self._sensor_whiten.clear()
            hit = self._sensor_whiten[id(sensor.model)] = (sensor.model,
                                                          np.linalg.inv(np.linalg.cholesky(sensor.R)))
        return hit[1]

    def predict(self, u: np.ndarray) -> None:
        u = np.asarray(u, dtype=float)
        with np.errstate(all="ignore"):  # diverging particles are the update's business
            noise = kernels.normals(self.noise_rng, self._noise, self._noise_words)  # the one draw each single filter makes
            if self._compiled and u.shape == (2,):
                X = self._compiled_step(u, noise)
            else:
                X = self.model.propagate(self._X.transpose(1, 2, 0), u).transpose(2, 0, 1)
                if not (X.flags.c_contiguous and X.flags.writeable) or np.shares_memory(X, self._X):
                    X = np.array(X, order="C")
                if self._all_diag:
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

    def _compiled_step(self, u: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """The quadrotor's RK4 step plus the diagonal process noise in one compiled pass
        (``estimators.kernels.quadrotor_step``; the numpy path's numbers bit for bit) into the spare cloud; the
        cloud it replaces becomes the spare."""
        X, params, h = self._X, self.model.params, self.model.dt_s
        out = self._spare if self._spare is not None and self._spare.shape == X.shape else np.empty_like(X)
        thrust, torque = float(u[0]), float(u[1])
        a = torque / params.pitch_inertia_kgm2
        c = 0.25 * h * h * a
        kernels.half_angle_tangents(X[4], X[5], torque, h, params.pitch_inertia_kgm2, self._t1, self._te)
        kernels.quadrotor_step(X, self._t1, self._te, noise, self._q_std[:, :, 0], out, thrust, torque, h,
                               params.gravity_mps2, params.mass_kg, params.pitch_inertia_kgm2,
                               float(np.sin(c)), float(np.cos(c)))
        self._spare = X
        return out

    def update(self, measurement) -> None:
        """Condition on a ``Measurement`` (every candidate), or a bare position ``z`` (each its own R)."""
        z, sensor, bare = self._reading(measurement, self.default_measurements[0])
        R, whiten = (self._R, self._r_whiten) if bare else (sensor.R, self._whitening(sensor))
        with np.errstate(all="ignore"):  # inf and NaN are handled here
            self._update(z, sensor, R, whiten)

    def _update(self, z: np.ndarray, sensor, R: np.ndarray, whiten: np.ndarray) -> None:
        X, W = self._X, self.weights
        self.n_updates += 1
        D_out, e_out = self._buffers(z.size)
        r = sensor.row_index
        Z = None
        if r is not None:  # residuals (P, m, N)
            D = np.subtract(z[:, None, None], X[r], out=D_out).transpose(1, 0, 2)
        elif sensor.H is not None:
            D = z[:, None] - _apply(sensor.H, X.transpose(1, 0, 2))
        else:
            Z = np.moveaxis(sensor.h(np.moveaxis(X, 0, -1)), -1, 1)  # predicted readings (P, m, N)
            D = z[:, None] - Z
        if self.covariance:  # moments of the predicted cloud (formed by predict)
            self.x_prior, self.P_prior = self.x, self.P
            self._innovation(z, sensor, R, Z, W)
        e = _apply(whiten, D, out=e_out)  # whitened residuals
        e *= e
        logw = np.sum(e, axis=1, out=self._logw)
        logw *= -0.5  # log-likelihood (P, N) up to a constant: -1/2 Mahalanobis^2
        self._finish(X, logw, W)

    def _finish(self, X: np.ndarray, logw: np.ndarray, W: np.ndarray) -> None:
        """The end of every update (this filter's and ``estimators.rbpf``'s): the log-likelihoods ``logw``
        (P, N) (up to a constant per candidate, -inf or NaN where a particle cannot explain z; overwritten)
        times the prior weights ``W``, normalised by log-sum-exp, the ESS, the moments of the cloud ``X``
        and the resampling (with the kernel of the regularised filter)."""
        self._conclude(X, W, *self._reweight(logw, W))

    def _conclude(self, X: np.ndarray, W: np.ndarray, Wn: np.ndarray, ok: np.ndarray, all_ok: bool) -> None:
        """Moments of the cloud ``X`` under the new weights ``Wn`` (candidates not ``ok`` keep their prior
        moments), then the resampling of those whose ESS fell below the threshold (the regularised filter's
        kernels from the cloud before it is resampled)."""
        self._moments(X, Wn)
        if self.covariance and not all_ok:
            self.x[~ok], self.P[~ok] = self.x_prior[~ok], self.P_prior[~ok]
        self.resampled = ok & (self.ess < self._threshold_ess)
        if np.count_nonzero(self.resampled):
            rows = self.resampled.nonzero()[0]
            factors = self._kernel_factors(X, Wn, W, rows) if self.regularised else None
            self._resample(X, Wn, rows)
            if factors is not None:
                self._jitter(rows, factors)

    def _reweight(self, logw: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Posterior weights (P, N) from log-likelihoods ``logw`` (P, N) and prior weights ``W``; also which
        candidates had a particle that explains z (``ok``, the others keep ``W``) and whether all did. Sets
        ``weights``, ``ess`` and the counters."""
        Pn = self.n_candidates
        best = logw.max(axis=1)
        nan = np.isnan(best)
        if np.count_nonzero(nan):
            for i in nan.nonzero()[0]:
                logw[i, np.isnan(logw[i])] = -np.inf
                best[i] = logw[i].max()
        weighted = ~self._uniform
        n_weighted = np.count_nonzero(weighted)
        if n_weighted == Pn:
            logw += np.log(W, out=self._logw_prior)
        elif n_weighted:
            logw[weighted] += np.log(W[weighted])
        top = logw.max(axis=1)
        ok = np.isfinite(top)
        self.n_underflow_updates += ok & (best < _LOG_TINY)
        all_ok = np.count_nonzero(ok) == Pn
        if all_ok:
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
        self.ess = ess if all_ok else np.where(ok, ess, self.ess)
        return Wn, ok, all_ok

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
            mean, C = _weighted_moments(Xi, W[i])
            D = _kernel_factor(C)
            if D is None:
                self.n_kernel_fallbacks[i] += 1
                D = _kernel_factor(_weighted_moments(Xi, W_prior[i])[1])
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
            Xi += _apply(hD, eps)

    def _innovation(self, z: np.ndarray, sensor, R: np.ndarray, Z: np.ndarray | None, W: np.ndarray) -> None:
        """``y`` (P, m) and ``S`` (P, m, m) of this update from the predicted cloud (see the module docstring);
        ``Z`` holds the predicted readings (P, m, N) of a nonlinear sensor."""
        r = sensor.row_index
        if Z is None:
            if r is not None:
                self.y = z - self.x_prior[:, r]
            else:
                self.y = z - (sensor.H @ self.x_prior[:, :, None])[:, :, 0]
            self.S = self._linear_innovation_covariance(sensor, self.P_prior, R)
            return
        z_hat = _matmul(Z, W[:, :, None])[:, :, 0]
        Dz = Z - z_hat[:, :, None]
        S = _matmul(Dz * W[:, None, :], np.swapaxes(Dz, -1, -2))
        S += np.swapaxes(S, -1, -2)  # exact symmetry
        S *= 0.5
        self.y, self.S = z - z_hat, S + R

    def _resample(self, X: np.ndarray, W: np.ndarray, rows: np.ndarray) -> None:
        """Resample the candidates ``rows`` of the cloud ``X`` (n, P, N) in place of their weights ``W``."""
        n, N, k = X.shape[0], self.n_particles, rows.size  # every row of the cloud, whatever it holds
        # looked up at call time (not imported by name) so that a benchmark can time it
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


class ParticleFilter(ReportsParticles):
    """Bootstrap particle filter (see the module docstring): a ``ParticlePopulation`` of one; with
    ``regularised``, the regularised particle filter (kernel jitter after each resampling).

    Attributes besides the ``Filter`` interface: ``weights`` (N,) and ``particles`` (N, n), read-only views
    valid until the next step; ``ess`` of the last update (before resampling), ``resampled`` (whether the last
    update resampled), counters ``n_updates``, ``n_resamples``, ``n_degenerate_updates`` and
    ``n_underflow_updates``; ``rng`` (initial cloud), ``noise_rng`` (process noise) and ``resample_rng``
    (resampling draws);
    regularised also ``kernel_rng`` (kernel draws), ``bandwidth`` (h) and ``n_kernel_fallbacks``.
    """

    name = "pf"

    def __init__(self, params: FilterParams, model: ProcessModel, rng: np.random.Generator, *,
                 regularised: bool = False, shrink: bool = True, compiled: bool | None = None):
        self._adopt(ParticlePopulation([params], model, rng, covariance=True, regularised=regularised,
                                       shrink=shrink, compiled=compiled), params, model, rng)

    def _adopt(self, population: ParticlePopulation, params: FilterParams, model: ProcessModel,
               rng: np.random.Generator) -> None:
        """Wrap a population of one (this class's, or a subclass's own kind)."""
        self._pop = population
        self.model, self.params, self.rng = model, params, rng
        self.name = self._pop.name
        self.resample_rng, self.noise_rng = self._pop.resample_rngs[0], self._pop.noise_rng
        if self._pop.regularised:
            self.kernel_rng = self._pop.kernel_rngs[0]
            self.bandwidth = float(self._pop.bandwidth[0])
        self.state_names, self.vehicle_index = self._pop.state_names, self._pop.vehicle_index
        self.default_measurement = self._pop.default_measurements[0]

    def predict(self, u: np.ndarray) -> None:
        self._pop.predict(u)

    def update(self, measurement) -> None:
        """Condition on a ``Measurement`` (or a bare position ``z``, read by ``default_measurement``)."""
        self._pop.update(measurement)

    x = property(lambda self: self._pop.x[0], doc="State estimate (n,).")
    P = property(lambda self: self._pop.P[0], doc="State covariance (n, n) of the weighted cloud.")
    x_prior = property(lambda self: self._pop.x_prior[0], doc="Mean (n,) of the predicted cloud of the last update.")
    P_prior = property(lambda self: self._pop.P_prior[0], doc="Covariance (n, n) of that predicted cloud.")
    y = property(lambda self: self._pop.y[0], doc="Innovation (m,) of the last update.")
    S = property(lambda self: self._pop.S[0], doc="Innovation covariance (m, m) of the last update.")
    ess = property(lambda self: float(self._pop.ess[0]), doc="Effective sample size of the last update.")
    resampled = property(lambda self: bool(self._pop.resampled[0]), doc="Whether the last update resampled.")
    n_updates = property(lambda self: int(self._pop.n_updates))
    n_resamples = property(lambda self: int(self._pop.n_resamples[0]))
    n_degenerate_updates = property(lambda self: int(self._pop.n_degenerate_updates[0]))
    n_underflow_updates = property(lambda self: int(self._pop.n_underflow_updates[0]))
    n_kernel_fallbacks = property(lambda self: int(self._pop.n_kernel_fallbacks[0]),
                                  doc="Resamplings whose kernel took the prior cloud's covariance (regularised).")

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


class RegularisedParticlePopulation(ParticlePopulation):
    """``ParticlePopulation`` with ``regularised=True``: the regularised PF's population (for
    ``estimators.batched.run_population``)."""

    name = "rpf"

    def __init__(self, population: Sequence[FilterParams], model: ProcessModel, rng: np.random.Generator, *,
                 covariance: bool = False, shrink: bool = True, compiled: bool | None = None):
        super().__init__(population, model, rng, covariance=covariance, regularised=True, shrink=shrink,
                         compiled=compiled)


class RegularisedParticleFilter(ParticleFilter):
    """``ParticleFilter`` with ``regularised=True``: the regularised PF (see the module docstring); ``shrink``
    False gives the plain kernel, which adds ``h^2 S`` to the covariance at every resampling."""

    name = "rpf"

    def __init__(self, params: FilterParams, model: ProcessModel, rng: np.random.Generator, *, shrink: bool = True,
                 compiled: bool | None = None):
        super().__init__(params, model, rng, regularised=True, shrink=shrink, compiled=compiled)
