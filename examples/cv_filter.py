"""A filter of your own, written only against the filter interface: a linear constant-velocity Kalman filter.

It knows nothing of the quadrotor: no thrust, no torque, no pitch. Position integrates a world-frame velocity and
the velocity is a random walk (white-noise acceleration), the textbook tracker. It declares its states with the
vehicle's names where they mean the same thing: ``p_n`` and ``h`` (m) are the vehicle's, and near hover
(theta ~ 0) the body velocities are ``u = dp_n/dt`` and ``w = -dh/dt`` (w is positive down), so it estimates
``[p_n, h, u, w]`` and leaves ``theta`` and ``q`` out: it is scored on the four states it has.

Run it (from the root of the checkout)::

    python -m quadsim.run --filter examples.cv_filter:ConstantVelocityKF
    python -m quadsim.campaign --filter ekf,examples.cv_filter:ConstantVelocityKF --seeds 4 --duration 10

The interface (``estimators.base.Filter``): built as ``cls(params, model)``; ``predict(u)`` once per control step
with the commanded ``u = [F, tau]``; ``update(measurement)`` with each measurement that arrived, which carries
``z``, its covariance ``R`` and its measurement model (``h(x)`` and ``jacobian(x)`` on the vehicle state); after
them ``x``, ``P``, and the last update's innovation ``y`` and its covariance ``S``.
"""

from __future__ import annotations

import numpy as np

from estimators.model import STATE_NAMES


class ConstantVelocityKF:
    """Constant-velocity Kalman filter on [p_n, h, u, w] (world velocities, w positive down)."""

    state_names = ("p_n", "h", "u", "w")

    def __init__(self, params, model):
        dt = model.dt_s
        #: x_{k+1} = F x_k: p_n += u dt, h -= w dt (w positive down)
        self.F = np.array([[1.0, 0.0, dt, 0.0], [0.0, 1.0, 0.0, -dt], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        # the process noise of the vehicle states it shares with the scenario's default tuning
        keep = [STATE_NAMES.index(s) for s in self.state_names]
        self.Q = params.Q[np.ix_(keep, keep)]
        self.x = params.x0[keep].copy()
        self.P = params.P0[np.ix_(keep, keep)].copy()
        self._keep = keep
        self.y, self.S = np.zeros(2), np.eye(2)

    def predict(self, u) -> None:  # the command is ignored: this filter has no model of the vehicle
        self.x = self.F @ self.x
        self.P = self.F @ self.P @ self.F.T + self.Q

    def update(self, measurement) -> None:
        # The measurement model speaks of the vehicle's six states: evaluate it there, keep our four columns.
        vehicle = np.zeros(len(STATE_NAMES))
        vehicle[self._keep] = self.x
        H = measurement.model.jacobian(vehicle)[:, self._keep]
        self.y = measurement.z - measurement.model.h(vehicle)
        self.S = H @ self.P @ H.T + measurement.R
        K = np.linalg.solve(self.S, H @ self.P).T  # P H^T S^-1 (S and P symmetric)
        self.x = self.x + K @ self.y
        I_KH = np.eye(len(self.x)) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ measurement.R @ K.T  # Joseph form: stays symmetric positive definite
