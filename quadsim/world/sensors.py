"""Sensors of the truth world, registered in ``quadsim.registry.SENSORS``.

A sensor reads the truth state after a control step, every ``period_steps`` control steps (its own rate), and
adds its noise from its own random stream. ``measurement_model(R)`` is how a filter sees it (an
``estimators.measurement.MeasurementModel``: h, its Jacobian and the noise covariance the filter assumes, by
default the sensor's true one), so every filter fuses every registered sensor without a line of its own.

The paper's only sensor is ``position``: ``z = [p_n, h] + v``, ``v ~ N(0, std^2 I)``, at every control step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.measurement import position_measurement
from quadsim.registry import SENSORS


@dataclass(frozen=True)
class SensorRecord:
    """Every reading of one sensor in a run: ``step[i]`` is the control step after which reading ``i`` was taken,
    at ``time_s[i]``; ``z`` is ``(k, m)``."""

    name: str
    step: np.ndarray  # (k,) int
    time_s: np.ndarray  # (k,)
    z: np.ndarray  # (k, m)


@SENSORS.register("position")
@dataclass(frozen=True)
class PositionSensor:
    """Noisy ``[p_n, h]`` (m): the true position plus white Gaussian noise of ``std_m`` per axis."""

    std_m: float = 0.1
    period_steps: int = 1
    name: str = "position"
    size: int = 2

    @classmethod
    def from_config(cls, config) -> "PositionSensor":
        return cls(std_m=config.sensors.position_std_m)

    @property
    def R(self) -> np.ndarray:
        """(2, 2) the true noise covariance, m^2."""
        return self.std_m**2 * np.eye(2)

    def read(self, state: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One reading ``(2,)`` of the truth ``state`` (6,)."""
        return state[:2] + self.std_m * rng.standard_normal(2)

    def measurement_model(self, R: np.ndarray | None = None):
        """``z = [p_n, h]`` with noise covariance ``R`` (default the true one)."""
        return position_measurement(self.R if R is None else R)
