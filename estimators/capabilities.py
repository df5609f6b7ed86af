"""What a filter may do beyond the minimum, each capability declared by inheriting its class.

Every filter has the members of ``estimators.base.Filter``: ``predict(u)``, ``update(measurement)``, ``x`` (n,),
``P`` (n, n), ``y`` and ``S`` of its last update, and optionally ``state_names`` (default: the vehicle's six,
``estimators.model.STATE_NAMES``). A filter that does more says so by inheriting one or more of the classes below;
whatever runs the filter asks ``isinstance(f, Capability)`` and never looks for attribute names::

    class MyStrapdownFilter(PredictsWithSensor):
        input_sensor = "imu"
        ...

``ReadsTruth``           given the true state before each step (the oracle, the ceiling of closed-loop flight)
``PredictsWithSensor``   predicts with a sensor's readings instead of the command (``input_sensor``: the IMU)
``ModelsItsSensors``     brings its own measurement model of some sensors (``measurement_model_for``)
``EstimatesDisturbance`` estimates the air's push (``disturbance_accel``), which a controller can feed forward
``ReportsParticles``     a particle filter's diagnostics (``ess``, ``n_degenerate_updates``, ``n_underflow_updates``)
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class ReadsTruth(ABC):
    """Before each step's predict and update, whatever runs the filter sets ``truth`` to the true vehicle state
    ``[p_n, h, u, w, theta, q]`` at the end of that step. Only a reference (the oracle) may read it: an estimator
    that does is no estimator."""

    truth: np.ndarray


class PredictsWithSensor(ABC):
    """``predict`` takes the readings of the sensor named ``input_sensor`` instead of the commanded ``[F, tau]``:
    their mean over the step, ``(m,)``, and for a sensor whose readings are carried to the step's end (the IMU) one
    more entry, the mean pitch rate carried there (the IMU: ``[f_x, f_z, q, q_end]``, as
    ``estimators.strapdown.StrapdownModel`` reads it). That sensor is not also fused by ``update``."""

    #: the name of the sensor whose readings drive the prediction (a scenario must carry it)
    input_sensor: str


class ModelsItsSensors(ABC):
    """The filter has its own model of some sensors (the wind filters' accelerometer through their drag model)."""

    @abstractmethod
    def measurement_model_for(self, fields: tuple[str, ...], R: np.ndarray):
        """Its ``estimators.measurement.MeasurementModel`` of a sensor with components ``fields`` and true noise
        ``R`` (m, m), or None to fuse the sensor through the sensor's own model."""


class EstimatesDisturbance(ABC):
    """The filter estimates the drag of the air on the vehicle."""

    @property
    @abstractmethod
    def disturbance_accel(self) -> np.ndarray:
        """The estimated drag acceleration ``[north, up]`` (m/s^2) of the current estimate."""


class ReportsParticles(ABC):
    """A particle filter's diagnostics after each update."""

    @property
    @abstractmethod
    def ess(self) -> float:
        """The effective sample size of the last update."""

    @property
    @abstractmethod
    def n_degenerate_updates(self) -> int:
        """Updates whose likelihoods were all zero or not finite (the prior was kept)."""

    @property
    @abstractmethod
    def n_underflow_updates(self) -> int:
        """Updates in which every particle was too far from the reading for its likelihood to be resolved."""


CAPABILITIES = (ReadsTruth, PredictsWithSensor, ModelsItsSensors, EstimatesDisturbance, ReportsParticles)
