"""Extended Kalman filter on filterpy's ``ExtendedKalmanFilter`` (paper Sec. III-C).

filterpy's ``predict`` is linear (``x = F x + B u``). Here the prediction is the model's nonlinear step and F
its discrete Jacobian at the previous posterior::

    F = transition_matrix(x_{k-1|k-1}, u)       (Phi ~ expm(A dt), the paper's F_k discretised)
    x_{k|k-1} = propagate(x_{k-1|k-1}, u)       (RK4 of the analytic model)
    P_{k|k-1} = F P F^T + Q

and the update is filterpy's (Joseph form for P) with each measurement's own model: ``Hx`` its ``h`` and
``HJacobian`` its jacobian on the filter's state (``base.embed_measurement``), ``R`` its noise covariance.
x is ``(n,)`` throughout (filterpy's EKF starts with an ``(n, 1)`` column; it is replaced here).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from .base import FilterParams, FilterpyFilter, ProcessModel


class _NonlinearPredictEKF(ExtendedKalmanFilter):
    """filterpy's EKF whose ``predict_x`` runs the process model and sets ``F`` to its Jacobian."""

    def __init__(self, model: ProcessModel, dim_x: int, dim_z: int):
        super().__init__(dim_x, dim_z)
        self.model = model

    def predict_x(self, u=0):
        # F at the prior point, before x moves: filterpy's predict() then forms F P F^T + Q with it
        self.F = self.model.transition_matrix(self.x, u)
        self.x = np.asarray(self.model.propagate(self.x, u), dtype=float)

    def predict_update(self, *args, **kwargs):  # filterpy's version predicts with F x + B u: never right here
        raise NotImplementedError("use predict(u) and update(measurement)")


class EKF(FilterpyFilter):
    """Extended Kalman filter (see the module docstring); ``kf`` is the underlying filterpy object."""

    name = "ekf"

    def __init__(self, params: FilterParams, model: ProcessModel):
        params, model = self._setup(params, model)
        self._start(_NonlinearPredictEKF(model, params.n_x, params.n_z))

    def update(self, measurement) -> None:
        """Condition on a ``Measurement`` (or a bare position ``z``, read by ``default_measurement``)."""
        z, sensor, _ = self._reading(measurement, self.default_measurement)
        self._next_update()
        with np.errstate(all="ignore"):  # a diverged filter reports inf/NaN, silently
            self.kf.update(z, HJacobian=sensor.jacobian, Hx=sensor.h, R=sensor.R_at(self.kf.x))
