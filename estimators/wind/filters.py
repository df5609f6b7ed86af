"""The EKF and UKF on the wind-augmented model (``WindEKF``, ``WindUKF``): gust states, drag in the dynamics,
the accelerometer fused through the drag model, and the drag of their estimate as the disturbance; and the same for
a population of members at once (``BatchedWindEKF``, ``BatchedWindUKF``, ``estimators.kalman_population``)."""

from __future__ import annotations

import numpy as np

from ..base import FilterParams
from ..capabilities import EstimatesDisturbance, ModelsItsSensors
from ..ekf import EKF
from ..kalman_population import BatchedEKF, BatchedUKF
from ..ukf import UKF
from .accelerometer import IMU_FIELDS, DragAccelerometer
from .model import WindModel


class _DisturbanceEstimate(ModelsItsSensors, EstimatesDisturbance):
    """What the wind filters add to the EKF and UKF: the model must be a ``WindModel``, and
    ``disturbance_accel`` is the drag acceleration of the current estimate."""

    def _check_model(self, model) -> None:
        if not hasattr(model, "drag_accel"):
            raise ValueError(f"{self.name} needs a wind-augmented process model (estimators.wind.WindModel), got "
                             f"{type(model).__name__}")

    #: the commanded thrust (N) of the last ``predict``: the rotor drag and the inflow of ``disturbance_accel``
    #: depend on it (None before the first: the hover thrust)
    _thrust_n: float | None = None

    def predict(self, u: np.ndarray) -> None:
        super().predict(u)
        if self.model.params.rotor_terms:
            self._thrust_n = float(np.asarray(u, dtype=float)[0])

    @property
    def disturbance_accel(self) -> np.ndarray:
        """World drag acceleration ``[a_x, a_z]`` (north, up; m/s^2) at the current estimate x: what the air does
        to the vehicle beyond gravity and the commanded thrust, for a controller's feed-forward (with the rotor
        terms, at the last command's thrust)."""
        if not self.model.params.rotor_terms:
            return self.model.drag_accel(self.x)
        thrust = self._thrust_n
        if thrust is None:
            thrust = self.model.params.vehicle.hover_input()[0]
        return self.model.drag_accel(self.x, thrust)

    def measurement_model_for(self, fields: tuple[str, ...], R: np.ndarray):
        """This filter's own view of a sensor whose readings have these ``fields``, or None to take the sensor's: an
        IMU (``IMU_FIELDS``) as ``DragAccelerometer``, its reading less the commanded thrust."""
        return _accelerometer(self.model, fields, R)


def _accelerometer(model: WindModel, fields: tuple[str, ...], R: np.ndarray):
    """The wind filters' model of a sensor with components ``fields`` and noise ``R``: an IMU as
    ``DragAccelerometer`` (with the drag model's noise), None for any other."""
    if tuple(fields) != IMU_FIELDS:
        return None
    drag = model.params.drag_noise_mps2**2
    return DragAccelerometer(model, np.asarray(R, dtype=float) + np.diag([drag, drag, 0.0]))


class WindEKF(_DisturbanceEstimate, EKF):
    """The EKF on the wind-augmented model (``WindModel``): gust states, drag in the dynamics."""

    name = "ekf_wind"

    def __init__(self, params: FilterParams, model: WindModel):
        self._check_model(model)
        super().__init__(params, model)


class WindUKF(_DisturbanceEstimate, UKF):
    """The UKF on the wind-augmented model (``WindModel``): gust states, drag in the dynamics."""

    name = "ukf_wind"

    def __init__(self, params: FilterParams, model: WindModel):
        self._check_model(model)
        super().__init__(params, model)


class _BatchedDisturbance(ModelsItsSensors, EstimatesDisturbance):
    """What the wind filters add to the batched EKF and UKF (``estimators.kalman_population``), member by member as
    ``_DisturbanceEstimate`` adds it to the single ones: ``disturbance_accel`` is (P, 2), each member's drag at its
    estimate (with the rotor terms, at the thrust of its last command)."""

    def __init__(self, population, model: WindModel, **options):
        if not hasattr(model, "drag_accel"):
            raise ValueError(f"{self.name} needs a wind-augmented process model (estimators.wind.WindModel), got "
                             f"{type(model).__name__}")
        super().__init__(population, model, **options)
        if not self.model.takes_batches:  # its rotor and lag Jacobians are written for one state
            raise ValueError(f"{self.name} has no population over seeds with the momentum inflow, a motor lag or "
                             "the per-rotor drag (model settings inflow_model: momentum, motor_time_constant_s > 0, "
                             "rotor_drag_model: per_rotor): run its single filter")
        self._thrust_n = np.full(self.n_candidates, np.nan)  # each member's last commanded thrust (N), NaN: none yet

    def predict(self, u: np.ndarray, members=None) -> None:
        super().predict(u, members)
        if self.model.params.rotor_terms:
            idx = slice(None) if members is None else members
            u = np.asarray(u, dtype=float)
            self._thrust_n[idx] = u[..., 0] if u.ndim == 1 else u[idx, 0]

    def snapshot(self) -> tuple:
        return super().snapshot() + (self._thrust_n.copy(),)

    def restore(self, snapshot: tuple, members) -> None:
        super().restore(snapshot, members)
        self._thrust_n[members] = snapshot[-1][members]

    def keep(self, snapshot: tuple, members) -> None:
        super().keep(snapshot, members)
        snapshot[-1][members] = self._thrust_n[members]

    @property
    def disturbance_accel(self) -> np.ndarray:
        """World drag acceleration ``[a_x, a_z]`` (north, up; m/s^2) at each member's estimate, (P, 2)."""
        if not self.model.params.rotor_terms:
            return self.model.drag_accel(self.x)
        thrust = np.where(np.isnan(self._thrust_n), self.model.params.vehicle.hover_input()[0], self._thrust_n)
        return self.model.drag_accel(self.x, thrust)

    def measurement_model_for(self, fields: tuple[str, ...], R: np.ndarray):
        """The single wind filters' own view of a sensor (``_DisturbanceEstimate.measurement_model_for``)."""
        return _accelerometer(self.model, fields, R)


class BatchedWindEKF(_BatchedDisturbance, BatchedEKF):
    """``WindEKF`` for a population of members (``estimators.kalman_population.BatchedEKF``)."""

    name = "ekf_wind"


class BatchedWindUKF(_BatchedDisturbance, BatchedUKF):
    """``WindUKF`` for a population of members (``estimators.kalman_population.BatchedUKF``)."""

    name = "ukf_wind"
