"""State estimation for the quadrotor: the paper's analytic model and the EKF, UKF and particle filters
(bootstrap and regularised).

Stands on its own: imports neither ``quadsim`` nor MuJoCo. A filter sees the process model, the commanded
input ``u = [F, tau]`` and the measurements (``estimators.measurement``), never the truth.

    import numpy as np
    from estimators import Measurement, ParticleFilter, default_params, position_measurement
    from estimators.model import QuadrotorModel

    params = default_params(0.01, accel_x_mps2=3.5, accel_z_mps2=1.9, tau_x_s=0.96, tau_z_s=0.14,
                            measurement_var_m2=0.01)  # Q sized to the unmodelled wind's drag, R to the sensor
    f = ParticleFilter(params, QuadrotorModel(dt_s=0.01), np.random.default_rng(seed))
    gps = position_measurement(params.R)  # build a sensor's model once, reuse it for its readings
    for t, u, z in zip(times, commands, positions):
        f.predict(u)
        f.update(Measurement(t, z, gps))  # f.update(z) is the same: a bare z is read by f.default_measurement
        f.x, f.P, f.y, f.S

The wind-augmented filters (``estimators.wind``: ``WindEKF``, ``WindUKF`` on a ``WindModel``) carry the gusts
``[u_g, w_g]`` as states of a shaping filter (Gauss-Markov or Dryden) and their quadratic drag in the dynamics; they
take params of the vehicle's six states (the gust blocks come from the model) and give ``disturbance_accel``, the
drag acceleration of their estimate.

Every filter fuses any ``MeasurementModel`` (h, jacobian and R on the vehicle state): several updates per
step, one per sensor reading, each with its own innovation ``y`` and ``S``. ``f.state_names`` is the filter's
state layout and ``f.vehicle_index`` where the vehicle's ``[p_n, h, u, w, theta, q]`` sit in it.
"""

from __future__ import annotations

from .base import RESAMPLING_SCHEMES, Filter, FilterParams, ProcessModel
from .defaults import default_params, default_q_diagonal
from .ekf import EKF
from .measurement import LinearMeasurement, Measurement, MeasurementModel, position_measurement
from .particle import ParticleFilter, ParticlePopulation, RegularisedParticleFilter, RegularisedParticlePopulation
from .ukf import UKF
from .wind import WindEKF, WindModel, WindParams, WindUKF

__all__ = ["EKF", "Filter", "FilterParams", "LinearMeasurement", "Measurement", "MeasurementModel",
           "ParticleFilter", "ParticlePopulation", "ProcessModel", "RESAMPLING_SCHEMES",
           "RegularisedParticleFilter", "RegularisedParticlePopulation", "UKF", "WindEKF", "WindModel",
           "WindParams", "WindUKF", "default_params", "default_q_diagonal", "position_measurement"]
