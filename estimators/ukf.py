"""Unscented Kalman filter on filterpy's ``UnscentedKalmanFilter``.

Sigma points: ``MerweScaledSigmaPoints(n, alpha, beta, kappa)`` (van der Merwe's scaled set, 2n + 1 points).
The process function is the model's ``propagate`` with the commanded input passed through filterpy's
``fx_args`` (``fx(x, dt, u=u)``). Each update passes its measurement's own model to filterpy's update: ``hx``
its ``h`` on the filter's state (``base.embed_measurement``) and ``R`` its noise covariance, so a sensor of
any size m is fused (filterpy re-forms the measurement sigma points at every update). Several updates in one
step are sequential: each later one draws its sigma points from the posterior of the one before.

Speed: filterpy propagates the 2n + 1 sigma points one at a time in Python, reads them one at a time through the
measurement function and forms the cross covariance in a Python loop. ``propagate`` and the measurement models are
batched, so here all sigma points go through one call of each and the cross covariance is one matrix product: the
same arithmetic (checked against filterpy's own loops in the tests); the sigma points are formed in two array
operations with scipy's LAPACK Cholesky called directly (``SigmaPoints``), and the unscented transform weighs the
residuals without forming a diagonal matrix (``unscented_transform``), bit for bit filterpy's numbers.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from filterpy.kalman import unscented_transform as filterpy_unscented_transform
from scipy.linalg.lapack import dpotrf as _potrf

from .base import FilterParams, FilterpyFilter, ProcessModel


def upper_cholesky(A: np.ndarray) -> np.ndarray:
    """``scipy.linalg.cholesky(A)`` (upper, as filterpy's sigma points use it): the same LAPACK ``potrf`` call with
    the same checks and errors, without the wrapper's per-call overhead (a third of the UKF's step)."""
    a = np.asarray_chkfinite(A)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"Input array is expected to be square but has the shape: {a.shape}.")
    c, info = _potrf(a, lower=False, overwrite_a=False, clean=True)
    if info > 0:
        raise np.linalg.LinAlgError(f"{info}-th leading minor of the array is not positive definite")
    if info < 0:
        raise ValueError(f'LAPACK reported an illegal value in {-info}-th argument on entry to "POTRF".')
    return c


class SigmaPoints(MerweScaledSigmaPoints):
    """filterpy's ``MerweScaledSigmaPoints`` with the points formed in two array operations instead of a Python
    loop over the states: ``x - (-U_k)`` is ``x + U_k`` exactly, so the points are filterpy's bit for bit (with the
    default ``subtract``); the factor is ``upper_cholesky``."""

    def __init__(self, n: int, alpha: float, beta: float, kappa: float):
        super().__init__(n, alpha=alpha, beta=beta, kappa=kappa, sqrt_method=upper_cholesky)

    def sigma_points(self, x, P):
        n = self.n
        if np.size(x) != n:
            raise ValueError(f"expected size(x) {n}, but size is {np.size(x)}")
        lambda_ = self.alpha**2 * (n + self.kappa) - n
        U = self.sqrt((lambda_ + n) * np.atleast_2d(P))
        sigmas = np.empty((2 * n + 1, n))
        sigmas[0] = x
        np.add(x, U, out=sigmas[1:n + 1])
        np.subtract(x, U, out=sigmas[n + 1:])
        return sigmas


class BatchedUKF(UnscentedKalmanFilter):
    """filterpy's UKF with ``fx`` applied to all sigma points at once.

    ``fx(sigmas, dt, **fx_args)`` must accept a ``(2n + 1, n)`` batch. Valid with the default residual and
    mean functions (plain subtraction and weighted sums), which is what this package uses.
    """

    def compute_process_sigmas(self, dt, fx=None, **fx_args):
        if fx is None:
            fx = self.fx
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_f[:] = fx(sigmas, dt, **fx_args)

    def cross_variance(self, x, z, sigmas_f, sigmas_h):
        # sum_i Wc_i (X_i - x)(Z_i - z)^T as one product
        return ((sigmas_f - x).T * self.Wc) @ (sigmas_h - z)

    def predict(self, dt=None, UT=None, fx=None, **fx_args):
        super().predict(dt=dt, UT=UT or unscented_transform, fx=fx, **fx_args)

    def update(self, z, R=None, UT=None, hx=None, **hx_args):
        """filterpy's update, its operations in its order, with the measurement function applied to all sigma points
        at once (``hx`` must take a batch ``(2n + 1, n)``, as every measurement model here does)."""
        if z is None:  # (filterpy's: no measurement)
            return super().update(z, R=R, UT=UT, hx=hx, **hx_args)
        hx = self.hx if hx is None else hx
        UT = unscented_transform if UT is None else UT
        R = self.R if R is None else np.eye(self._dim_z) * R if np.isscalar(R) else R
        self.sigmas_h = np.atleast_2d(hx(self.sigmas_f, **hx_args))
        zp, self.S = UT(self.sigmas_h, self.Wm, self.Wc, R, self.z_mean, self.residual_z)
        self.SI = self.inv(self.S)
        Pxz = self.cross_variance(self.x, zp, self.sigmas_f, self.sigmas_h)
        self.K = np.dot(Pxz, self.SI)
        self.y = self.residual_z(z, zp)
        self.x = self.state_add(self.x, np.dot(self.K, self.y))
        self.P = self.P - np.dot(self.K, np.dot(self.S, self.K.T))
        self.z = np.array(z, copy=True)
        self.x_post = self.x.copy()
        self.P_post = self.P.copy()
        self._log_likelihood = self._likelihood = self._mahalanobis = None


def unscented_transform(sigmas, Wm, Wc, noise_cov=None, mean_fn=None, residual_fn=None):
    """filterpy's ``unscented_transform`` for the default mean and residual (plain weighted sums and differences),
    with ``dot(diag(Wc), y)`` formed as ``Wc[:, None] * y``: the same numbers for finite sigma points (a product with
    a diagonal matrix adds only exact zeros), without the (2n + 1)^2 matrix."""
    if mean_fn is not None or residual_fn not in (None, np.subtract):
        return filterpy_unscented_transform(sigmas, Wm, Wc, noise_cov, mean_fn, residual_fn)
    x = np.dot(Wm, sigmas)
    y = sigmas - x[np.newaxis, :]
    P = np.dot(y.T, Wc[:, None] * y)
    if noise_cov is not None:
        P += noise_cov
    return x, P


class UKF(FilterpyFilter):
    """Unscented Kalman filter (see the module docstring); ``kf`` is the underlying filterpy object."""

    name = "ukf"

    def __init__(self, params: FilterParams, model: ProcessModel):
        params, model = self._setup(params, model)
        points = SigmaPoints(params.n_x, alpha=params.alpha, beta=params.beta, kappa=params.kappa)
        kf = BatchedUKF(dim_x=params.n_x, dim_z=params.n_z, dt=model.dt_s,
                        hx=self.embedded(self.default_measurement).h,
                        fx=lambda x, dt, u: model.propagate(x, u), points=points)
        self._start(kf)

    def update(self, measurement) -> None:
        """Condition on a ``Measurement`` (or a bare position ``z``, read by ``default_measurement``)."""
        z, sensor, _ = self._reading(measurement, self.default_measurement)
        kf = self.kf
        if self._updates_since_predict:
            # filterpy's update reads the sigma points drawn from the prior in predict; a later update in the same
            # step draws them from the last posterior, its prior
            kf.sigmas_f = kf.points_fn.sigma_points(kf.x, kf.P)
        self._next_update()
        with np.errstate(all="ignore"):  # a diverged filter reports inf/NaN, silently
            kf.update(z, R=sensor.R_at(kf.x), hx=sensor.h)
