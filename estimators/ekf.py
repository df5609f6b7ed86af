"""Extended Kalman filter on filterpy's ``ExtendedKalmanFilter`` (SPEC section 5; paper Sec. III-C).

filterpy's ``predict`` is linear (``x = F x + B u``). Here the prediction is the model's nonlinear step and F
its discrete Jacobian at the previous posterior::

    F = transition_matrix(x_{k-1|k-1}, u)       (Phi ~ expm(A dt), the paper's F_k discretised)
    x_{k|k-1} = propagate(x_{k-1|k-1}, u)       (RK4 of the analytic model)
    P_{k|k-1} = F P F^T + Q

and the update is filterpy's, with the linear measurement ``z = H x`` (Joseph form for P).
x is ``(n,)`` throughout (filterpy's EKF starts with an ``(n, 1)`` column; it is replaced here).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from .base import FilterParams, ProcessModel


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
        raise NotImplementedError("use predict(u) and update(z)")


class EKF:
    """Extended Kalman filter (see the module docstring); ``kf`` is the underlying filterpy object."""

    name = "ekf"

    def __init__(self, params: FilterParams, model: ProcessModel):
        H = np.asarray(model.H, dtype=float)
        n, m = params.n_x, params.n_z
        if H.shape != (m, n):
            raise ValueError(f"model.H has shape {H.shape}, but Q and R imply ({m}, {n})")
        kf = _NonlinearPredictEKF(model, n, m)
        kf.x = params.x0.copy()
        kf.P = params.P0.copy()
        kf.Q = params.Q.copy()
        kf.R = params.R.copy()
        kf.x_prior, kf.P_prior = kf.x.copy(), kf.P.copy()
        kf.x_post, kf.P_post = kf.x.copy(), kf.P.copy()
        kf.y = np.zeros(m)
        kf.S = H @ kf.P @ H.T + kf.R
        self.kf = kf
        self.model = model
        self.params = params
        self._H = H
        self._hjacobian = lambda x: H
        self._hx = lambda x: H @ x

    def predict(self, u: np.ndarray) -> None:
        self.kf.predict(u=np.asarray(u, dtype=float))

    def update(self, z: np.ndarray) -> None:
        self.kf.update(np.asarray(z, dtype=float), HJacobian=self._hjacobian, Hx=self._hx)

    x = property(lambda self: self.kf.x, doc="State estimate (n,).")
    P = property(lambda self: self.kf.P, doc="State covariance (n, n).")
    x_prior = property(lambda self: self.kf.x_prior, doc="Predicted state (n,) of the last step.")
    P_prior = property(lambda self: self.kf.P_prior, doc="Predicted covariance (n, n) of the last step.")
    y = property(lambda self: self.kf.y, doc="Innovation z - H x_prior (m,).")
    S = property(lambda self: self.kf.S, doc="Innovation covariance H P_prior H^T + R (m, m).")
    K = property(lambda self: self.kf.K, doc="Kalman gain (n, m) of the last update.")
