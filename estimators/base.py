"""What a filter is in this package: its parameters (``FilterParams``) and its interface (``Filter``).

Notation (per filter step, as in filterpy): ``x`` state estimate ``(n,)``, ``P`` its covariance ``(n, n)``,
``Q`` process-noise covariance ``(n, n)``, ``R`` measurement-noise covariance ``(m, m)``, ``H`` measurement
matrix ``(m, n)``, ``y = z - H x_prior`` the innovation ``(m,)`` and ``S = H P_prior H^T + R`` its covariance
``(m, m)``, from which NIS = y^T S^-1 y. Every vector is 1-D: ``(n,)``, never filterpy's ``(n, 1)`` column.

For the quadrotor, n = 6 (``x = [p_n, h, u, w, theta, q]``) and m = 2 (``z = [p_n, h]``), ``u = [F, tau]``.
Filters know only a process model, the commanded input and the measurements; never the truth.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

RESAMPLING_SCHEMES = ("systematic", "stratified", "residual", "multinomial")

#: Default initial state: the paper's hover at 10 m altitude (SPEC section 1), at rest and level.
DEFAULT_X0 = (0.0, 10.0, 0.0, 0.0, 0.0, 0.0)
#: Default initial covariance diagonal: positions to the measurement accuracy (0.1 m std), velocities to
#: 0.1 m/s, pitch to 0.01 rad and pitch rate to 0.01 rad/s (std). A vehicle released at hover is known this
#: well; a run that starts elsewhere should pass its own ``x0`` and ``P0``.
DEFAULT_P0_DIAG = (1e-2, 1e-2, 1e-2, 1e-2, 1e-4, 1e-4)


class ProcessModel(Protocol):
    """What the filters need from a model (``estimators.model.QuadrotorModel`` is one).

    ``propagate(x, u)`` maps states ``(..., n)`` one filter step ahead under input ``u`` (batched over the
    leading axes); ``transition_matrix(x, u)`` is its Jacobian ``(n, n)`` (EKF); ``H`` is ``(m, n)``.
    """

    dt_s: float

    @property
    def H(self) -> np.ndarray: ...

    def propagate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def transition_matrix(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Filter(Protocol):
    """The interface of every filter (EKF, UKF, PF).

    One step is ``predict(u)`` then ``update(z)``. After ``predict``, ``x``/``P`` hold the prior; after
    ``update``, the posterior, and ``x_prior``/``P_prior``, ``y`` and ``S`` describe that update.
    Before the first update ``y`` is zero and ``S = H P0 H^T + R``.
    """

    name: str

    @property
    def x(self) -> np.ndarray:
        """State estimate ``(n,)``."""

    @property
    def P(self) -> np.ndarray:
        """State covariance ``(n, n)``."""

    @property
    def x_prior(self) -> np.ndarray:
        """Predicted state ``(n,)`` used by the last update."""

    @property
    def P_prior(self) -> np.ndarray:
        """Predicted covariance ``(n, n)`` used by the last update."""

    @property
    def y(self) -> np.ndarray:
        """Innovation ``z - H x_prior`` ``(m,)`` of the last update."""

    @property
    def S(self) -> np.ndarray:
        """Innovation covariance ``H P_prior H^T + R`` ``(m, m)`` of the last update."""

    def predict(self, u: np.ndarray) -> None:
        """Advance one filter step under the commanded input ``u`` (for the quadrotor ``[F, tau]``, N, N m)."""

    def update(self, z: np.ndarray) -> None:
        """Condition on the measurement ``z`` ``(m,)`` (for the quadrotor ``[p_n, h]``, m)."""


def _as_spd(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a read-only float ``shape`` array, or ValueError if it is not symmetric positive definite."""
    M = np.array(value, dtype=float)
    if M.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be finite, got {M.tolist()}")
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * np.abs(M).max()):
        raise ValueError(f"{name} must be symmetric, got {M.tolist()}")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name} must be positive definite; eigenvalues {np.linalg.eigvalsh(M).tolist()}") from None
    M.setflags(write=False)
    return M


@dataclass(frozen=True, eq=False)
class FilterParams:
    """Tuning of one filter, per filter step (the time step is the process model's ``dt_s``).

    Q : (n, n) process-noise covariance, added once per step (for the quadrotor n = 6, units of x squared).
    R : (m, m) measurement-noise covariance (m^2 for the quadrotor's [p_n, h]).
    x0 : (n,) initial state; default ``DEFAULT_X0`` (hover at 10 m) when n = 6.
    P0 : (n, n) initial covariance; default ``diag(DEFAULT_P0_DIAG)`` when n = 6.
    alpha, beta, kappa : UKF scaled sigma points (van der Merwe). The default alpha = 1, beta = 2, kappa = 0
        puts the sigma points at +-sqrt(n) sigma with non-negative covariance weights (W_c0 = 2), which keeps
        P positive semi-definite by construction; the often-quoted alpha = 1e-3 gives weights of order 1e6
        that amplify rounding. The paper's GA found alpha = 0.4, beta = 2, kappa = 0 (see its preset).
    n_particles : PF particle count (paper: 5000).
    resampling : PF scheme, one of ``RESAMPLING_SCHEMES``.
    resample_threshold : the PF resamples when ESS < resample_threshold * n_particles; 1.0 resamples at
        every step (the classic bootstrap filter), 0.0 never. Default 0.5.

    Arrays are stored as read-only copies. Every check raises ValueError naming the offending field.
    """

    Q: np.ndarray
    R: np.ndarray
    x0: np.ndarray | None = None
    P0: np.ndarray | None = None
    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0
    n_particles: int = 5000
    resampling: str = "systematic"
    resample_threshold: float = 0.5

    def __post_init__(self) -> None:
        Q = np.asarray(self.Q, dtype=float)
        R = np.asarray(self.R, dtype=float)
        if Q.ndim != 2 or Q.shape[0] != Q.shape[1] or R.ndim != 2 or R.shape[0] != R.shape[1]:
            raise ValueError(f"Q and R must be square matrices, got shapes {Q.shape} and {R.shape}")
        n, m = Q.shape[0], R.shape[0]
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen dataclass)
        set_("Q", _as_spd("Q", Q, (n, n)))
        set_("R", _as_spd("R", R, (m, m)))
        if self.x0 is None and n != len(DEFAULT_X0) or self.P0 is None and n != len(DEFAULT_P0_DIAG):
            raise ValueError(f"x0 and P0 have defaults for the 6-state quadrotor only; give them for n = {n}")
        x0 = np.array(DEFAULT_X0 if self.x0 is None else self.x0, dtype=float)
        if x0.shape != (n,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite vector of length {n}, got {x0.tolist()}")
        x0.setflags(write=False)
        set_("x0", x0)
        set_("P0", _as_spd("P0", np.diag(DEFAULT_P0_DIAG) if self.P0 is None else self.P0, (n, n)))
        if not (np.isfinite(self.alpha) and self.alpha > 0):
            raise ValueError(f"alpha must be > 0, got {self.alpha}")
        if not np.isfinite(self.beta):
            raise ValueError(f"beta must be finite, got {self.beta}")
        if not (np.isfinite(self.kappa) and n + self.kappa > 0):
            raise ValueError(f"kappa must be > -n = {-n} (the sigma-point spread alpha^2 (n + kappa) must be "
                             f"positive), got {self.kappa}")
        if int(self.n_particles) != self.n_particles or self.n_particles < 1:
            raise ValueError(f"n_particles must be a positive integer, got {self.n_particles}")
        set_("n_particles", int(self.n_particles))
        if self.resampling not in RESAMPLING_SCHEMES:
            raise ValueError(f"resampling must be one of {RESAMPLING_SCHEMES}, got {self.resampling!r}")
        if not 0.0 <= self.resample_threshold <= 1.0:
            raise ValueError(f"resample_threshold must be in [0, 1], got {self.resample_threshold}")
        for k in ("alpha", "beta", "kappa", "resample_threshold"):
            set_(k, float(getattr(self, k)))

    @property
    def n_x(self) -> int:
        return self.Q.shape[0]

    @property
    def n_z(self) -> int:
        return self.R.shape[0]

    @classmethod
    def from_diagonals(cls, q, r, *, x0=None, p0_diag=None, **options) -> "FilterParams":
        """Parameters from the diagonals of Q and R (the form of the paper's tuned values and the presets).

        q : (n,) variances of Q; r : (m,) variances of R; p0_diag : (n,) variances of P0 (default
        ``DEFAULT_P0_DIAG``); ``options`` are the other fields (alpha, beta, kappa, n_particles, resampling,
        resample_threshold).
        """
        q = _diagonal("q (the diagonal of Q)", q)
        r = _diagonal("r (the diagonal of R)", r)
        P0 = None if p0_diag is None else np.diag(_diagonal("p0_diag (the diagonal of P0)", p0_diag))
        return cls(Q=np.diag(q), R=np.diag(r), x0=x0, P0=P0, **options)

    def replace(self, **changes) -> "FilterParams":
        """A copy with some fields changed (and checked again)."""
        return dataclasses.replace(self, **changes)


def _diagonal(name: str, values) -> np.ndarray:
    v = np.array(values, dtype=float)
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"{name} must be a non-empty list of variances, got {values!r}")
    if not np.all(np.isfinite(v) & (v > 0)):
        raise ValueError(f"{name} must hold positive finite variances (a covariance diagonal), got {v.tolist()}")
    return v


def measurement_matrix(model: ProcessModel, params: FilterParams) -> np.ndarray:
    """``model.H`` as a float array, checked against the sizes of Q and R."""
    H = np.asarray(model.H, dtype=float)
    if H.shape != (params.n_z, params.n_x):
        raise ValueError(f"model.H has shape {H.shape}, but Q and R imply ({params.n_z}, {params.n_x})")
    return H


def check_population(population: Sequence[FilterParams]) -> list[FilterParams]:
    """``population`` as a list, after checking that it is non-empty FilterParams of one size (n, m)."""
    population = list(population)
    if not population:
        raise ValueError("the population is empty")
    for p in population:
        if not isinstance(p, FilterParams):
            raise TypeError(f"population members must be FilterParams, got {type(p).__name__}")
    for i, p in enumerate(population):
        if (p.n_x, p.n_z) != (population[0].n_x, population[0].n_z):
            raise ValueError(f"candidate {i} has n_x, n_z = {p.n_x}, {p.n_z}; candidate 0 has "
                             f"{population[0].n_x}, {population[0].n_z}")
    return population


def selected_rows(H: np.ndarray) -> np.ndarray | None:
    """Indices of the states that ``H`` picks when every row is a unit vector (the quadrotor's [p_n, h]), so
    that ``H @ X`` is ``X[rows]``; None for any other H."""
    picks = (H == 1.0).sum(axis=1) == 1
    return np.argmax(H, axis=1) if np.all(picks) and np.count_nonzero(H) == H.shape[0] else None


def row_index(rows: np.ndarray | None):
    """``rows`` as a slice when they are consecutive (indexing gives a view instead of a copy), else as they are."""
    if rows is not None and np.array_equal(rows, np.arange(rows[0], rows[0] + len(rows))):
        return slice(int(rows[0]), int(rows[0]) + len(rows))
    return rows


class FilterpyFilter:
    """What the EKF and UKF share: a filterpy filter in ``kf`` behind the ``Filter`` interface."""

    name = "filterpy"

    def _start(self, kf, params: FilterParams, model: ProcessModel, H: np.ndarray) -> None:
        """Load x0, P0, Q, R into ``kf``; before the first update y = 0 and S = H P0 H^T + R."""
        kf.x = params.x0.copy()
        kf.P = params.P0.copy()
        kf.Q = params.Q.copy()
        kf.R = params.R.copy()
        kf.x_prior, kf.P_prior = kf.x.copy(), kf.P.copy()
        kf.x_post, kf.P_post = kf.x.copy(), kf.P.copy()
        kf.y = np.zeros(params.n_z)
        kf.S = H @ kf.P @ H.T + kf.R
        self.kf, self.model, self.params = kf, model, params

    def predict(self, u: np.ndarray) -> None:
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged filter reports inf/NaN, silently
            self.kf.predict(u=np.asarray(u, dtype=float))

    x = property(lambda self: self.kf.x, doc="State estimate (n,).")
    P = property(lambda self: self.kf.P, doc="State covariance (n, n).")
    x_prior = property(lambda self: self.kf.x_prior, doc="Predicted state (n,) of the last step.")
    P_prior = property(lambda self: self.kf.P_prior, doc="Predicted covariance (n, n) of the last step.")
    y = property(lambda self: self.kf.y, doc="Innovation z - H x_prior (m,).")
    S = property(lambda self: self.kf.S, doc="Innovation covariance H P_prior H^T + R (m, m).")
    K = property(lambda self: self.kf.K, doc="Kalman gain (n, m) of the last update.")
