"""State estimation for the quadrotor: the paper's analytic model and the EKF, UKF and particle filter.

Stands on its own: imports neither ``quadsim`` nor MuJoCo. A filter sees the process model, the commanded
input ``u = [F, tau]`` and the measurements ``z = [p_n, h]``, never the truth.

    from estimators import FilterParams, make_filter
    from estimators.model import QuadrotorModel

    f = make_filter("pf", params, QuadrotorModel(dt_s=0.01), rng=np.random.default_rng(seed))
    for u, z in zip(commands, measurements):
        f.predict(u)
        f.update(z)
        f.x, f.P, f.y, f.S
"""

from __future__ import annotations

import numpy as np

from .base import RESAMPLING_SCHEMES, Filter, FilterParams, ProcessModel
from .defaults import default_params, default_q_diagonal
from .ekf import EKF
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


__all__ = ["EKF", "FILTERS", "Filter", "FilterParams", "ParticleFilter", "ParticlePopulation", "ProcessModel",
           "RESAMPLING_SCHEMES", "UKF", "default_params", "default_q_diagonal", "make_filter"]
