"""What a filter needs from a scenario: the analytic model's constants and the process model the filter runs on,
the scenario's sensors, and each filter's default parameters (Q sized to the scenario's wind, R to its sensor)."""

from __future__ import annotations

import numpy as np

from estimators import FilterParams, default_params
from estimators.base import DEFAULT_P0_DIAG
from estimators.model import QuadrotorModel, QuadrotorParams
from quadsim.config import ScenarioConfig
from quadsim.filters.entries import FilterEntry, resolve
from quadsim.wind import gust_model, turbulence_params


def model_params(config: ScenarioConfig) -> QuadrotorParams:
    """The analytic model's constants for the configured vehicle."""
    v = config.vehicle
    return QuadrotorParams(mass_kg=v.mass_kg, gravity_mps2=v.gravity_mps2, pitch_inertia_kgm2=v.pitch_inertia_kgm2)


def unmodelled_wind(config: ScenarioConfig) -> dict[str, float]:
    """What the default Q is sized to (``estimators.defaults``): the drag acceleration of a one-sigma gust on
    the hovering vehicle (m/s^2, along x and z) and the gusts' correlation times L / V (s). In calm air a floor of
    0.01 m/s^2 over one control step keeps Q positive definite."""
    w, m, dt = config.wind, config.vehicle.mass_kg, config.timing.control_step_s
    if w.model == "none":
        sigma, tau = np.zeros(2), (dt, dt)
    else:
        p = turbulence_params(w)
        sigma, tau = gust_model(w).stationary_std(), (p.length_u_m / p.airspeed_mps, p.length_w_m / p.airspeed_mps)
    half_rho = 0.5 * w.air_density_kgpm3
    speed_x2 = sigma[0] ** 2 + w.mean_wind_mps**2
    return {"accel_x_mps2": max(half_rho * w.cda_x_m2 * speed_x2 / m, 0.01),
            "accel_z_mps2": max(half_rho * w.cda_z_m2 * sigma[1] ** 2 / m, 0.01),
            "tau_x_s": tau[0], "tau_z_s": tau[1]}


def default_filter_params(config: ScenarioConfig) -> FilterParams:
    """R = the true measurement covariance; Q sized to the scenario's wind; x0 = the scenario's nominal start,
    P0 with the position to the sensor's accuracy."""
    std = config.sensors.position_std_m
    # P0: estimators' default (positions to a 0.1 m sensor's accuracy) with the positions scaled to this sensor
    p0 = np.array(DEFAULT_P0_DIAG)
    p0[:2] *= (std / 0.1) ** 2
    return default_params(config.timing.control_step_s, **unmodelled_wind(config), measurement_var_m2=std**2,
                          x0=config.initial_state.as_array(), p0_diag=p0)


def filter_model(config: ScenarioConfig) -> QuadrotorModel:
    """The analytic model the filters use: one RK4 step per filter step."""
    return QuadrotorModel(params=model_params(config), dt_s=config.timing.control_step_s)


def model_of(entry: FilterEntry, config: ScenarioConfig):
    """The process model filter ``entry`` runs on in ``config``: its own (``FilterEntry.model_for``) or the
    analytic 6-state model."""
    return entry.model_for(config) if entry.model_for is not None else filter_model(config)


def default_params_for(name: str, config: ScenarioConfig) -> FilterParams:
    """The default params of filter ``name`` in ``config``: its entry's (``FilterEntry.params_for``) or
    ``default_filter_params``."""
    entry = resolve(name)
    return entry.params_for(config) if entry.params_for is not None else default_filter_params(config)
