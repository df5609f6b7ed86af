"""Plug-in filters that misbehave in a fixed way, for tune's tests (``tests.data.plugins.tune_plugins:NAME``)."""

import numpy as np

from examples.cv_filter import ConstantVelocityKF


class RaisingFilter(ConstantVelocityKF):
    """Every prediction raises: no candidate of a tuning has a finite cost."""

    def predict(self, u) -> None:
        raise FloatingPointError("this filter always breaks down")


class NotPositiveDefiniteKF(ConstantVelocityKF):
    """Estimates as the constant-velocity filter does, but reports the negative of its covariance: a finite cost
    and a run whose status is ``lost`` (a covariance that is not positive definite)."""

    @property
    def P(self):
        return -self._P

    @P.setter
    def P(self, value):
        self._P = np.asarray(value)

    def predict(self, u) -> None:
        self.x = self.F @ self.x
        self._P = self.F @ self._P @ self.F.T + self.Q

    def update(self, measurement) -> None:
        vehicle = np.zeros(6)
        vehicle[self._keep] = self.x
        H = measurement.model.jacobian(vehicle)[:, self._keep]
        self.y = measurement.z - measurement.model.h(vehicle)
        self.S = H @ self._P @ H.T + measurement.R
        K = np.linalg.solve(self.S, H @ self._P).T
        self.x = self.x + K @ self.y
        I_KH = np.eye(len(self.x)) - K @ H
        self._P = I_KH @ self._P @ I_KH.T + K @ measurement.R @ K.T
