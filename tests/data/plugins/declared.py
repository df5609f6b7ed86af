"""A user's filters that declare what they do beyond the minimum (``estimators.capabilities``), outside the package,
built on the example's constant-velocity tracker (``examples/cv_filter.py``)."""

from __future__ import annotations

import numpy as np

from estimators.capabilities import EstimatesDisturbance, PredictsWithSensor
from examples.cv_filter import ConstantVelocityKF


class ConstantVelocityOnImu(PredictsWithSensor, ConstantVelocityKF):
    """The tracker with its velocity driven by the accelerometer: near level flight the body axes are the world's,
    so ``u' = f_x`` and ``w' = f_z + g`` (the IMU's specific force, z down: a hover reads ``f_z = -g``)."""

    input_sensor = "imu"

    def __init__(self, params, model):
        super().__init__(params, model)
        self._g = model.params.gravity_mps2
        self._dt = model.dt_s

    def predict(self, u) -> None:
        reading = np.asarray(u, dtype=float)
        if reading.shape != (4,):
            raise ValueError(f"predict was given {reading.shape}, not the IMU's [f_x, f_z, q, q_end]")
        super().predict(u)
        self.x[2] += reading[0] * self._dt
        self.x[3] += (reading[1] + self._g) * self._dt


class ConstantVelocityWithPush(EstimatesDisturbance, ConstantVelocityKF):
    """The tracker that claims a steady push of the air, 0.5 m/s^2 north, for a controller to feed forward."""

    @property
    def disturbance_accel(self) -> np.ndarray:
        return np.array([0.5, 0.0])
