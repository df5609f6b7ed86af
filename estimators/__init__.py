"""State estimation for the quadrotor: the paper's analytic model and the EKF, UKF and particle filter.

Stands on its own: imports neither ``quadsim`` nor MuJoCo. A filter sees the process model, the commanded
input ``u = [F, tau]`` and the measurements (``estimators.measurement``), never the truth.

    import numpy as np
    from estimators import Measurement, default_params, make_filter, position_measurement
    from estimators.model import QuadrotorModel

    params = default_params(0.01)
    f = make_filter("pf", params, QuadrotorModel(dt_s=0.01), rng=np.random.default_rng(seed))
    gps = position_measurement(params.R)  # build a sensor's model once, reuse it for its readings
    for t, u, z in zip(times, commands, positions):
        f.predict(u)
        f.update(Measurement(t, z, gps))  # f.update(z) is the same: a bare z is read by f.default_measurement
        f.x, f.P, f.y, f.S

Every filter fuses any ``MeasurementModel`` (h, jacobian and R on the vehicle state): several updates per
step, one per sensor reading, each with its own innovation ``y`` and ``S``. ``f.state_names`` is the filter's
state layout and ``f.vehicle_index`` where the vehicle's ``[p_n, h, u, w, theta, q]`` sit in it.
"""

from __future__ import annotations

import numpy as np

from .base import RESAMPLING_SCHEMES, Filter, FilterParams, ProcessModel
from .defaults import default_params, default_q_diagonal
from .ekf import EKF
from .measurement import LinearMeasurement, Measurement, MeasurementModel, position_measurement
from .pf import ParticleFilter, ParticlePopulation
from .ukf import UKF

#: Filter name -> class. Every class takes ``(params, model)``; the particle filter also ``rng``.
FILTERS = {"ekf": EKF, "ukf": UKF, "pf": ParticleFilter}


def make_filter(name: str, params: FilterParams, model: ProcessModel, *,
                rng: np.random.Generator | None = None) -> Filter:
    """A filter by name (``"ekf"``, ``"ukf"`` or ``"pf"``), initialised at ``params.x0``, ``params.P0``.

    ``rng`` is required for ``"pf"`` (its only source of randomness) and ignored by the Kalman filters.
    """
    key = name.lower()
    if key not in FILTERS:
        raise ValueError(f"unknown filter {name!r}; choose one of {sorted(FILTERS)}")
    if key == "pf":
        if rng is None:
            raise ValueError("the particle filter needs rng (a numpy.random.Generator)")
        return ParticleFilter(params, model, rng)
    return FILTERS[key](params, model)


__all__ = ["EKF", "FILTERS", "Filter", "FilterParams", "LinearMeasurement", "Measurement", "MeasurementModel",
           "ParticleFilter", "ParticlePopulation", "ProcessModel", "RESAMPLING_SCHEMES", "UKF", "default_params",
           "default_q_diagonal", "make_filter", "position_measurement"]
