"""Unscented Kalman filter on filterpy's ``UnscentedKalmanFilter``.

Sigma points: ``MerweScaledSigmaPoints(n, alpha, beta, kappa)`` (van der Merwe's scaled set, 2n + 1 points).
The process function is the model's ``propagate`` with the commanded input passed through filterpy's
``fx_args`` (``fx(x, dt, u=u)``). Each update passes its measurement's own model to filterpy's update: ``hx``
its ``h`` on the filter's state (``base.embed_measurement``) and ``R`` its noise covariance, so a sensor of
any size m is fused (filterpy re-forms the measurement sigma points at every update). Several updates in one
step are sequential: each later one draws its sigma points from the posterior of the one before.

Speed: filterpy propagates the 2n + 1 sigma points one at a time in Python and forms the cross covariance in
a Python loop. ``propagate`` is batched, so here all sigma points go through one call and the cross
covariance is one matrix product: the same arithmetic (checked against filterpy's own loops in the tests).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from .base import FilterParams, FilterpyFilter, ProcessModel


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


class UKF(FilterpyFilter):
    """Unscented Kalman filter (see the module docstring); ``kf`` is the underlying filterpy object."""

    name = "ukf"

    def __init__(self, params: FilterParams, model: ProcessModel):
        params, model = self._setup(params, model)
        points = MerweScaledSigmaPoints(params.n_x, alpha=params.alpha, beta=params.beta, kappa=params.kappa)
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
            kf.update(z, R=sensor.R, hx=sensor.h)
