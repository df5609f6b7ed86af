"""The package's own filters, registered in ``quadsim.registry.FILTERS``: EKF, UKF, the particle filters, the
wind-aware and strapdown filters and the RBPF, each with what it needs from a scenario (its process model and
default parameters)."""

from __future__ import annotations

import copy

import numpy as np

from estimators import (EKF, UKF, FilterParams, ParticleFilter, ParticlePopulation, RegularisedParticleFilter,
                        RegularisedParticlePopulation, default_params)
from estimators.batched import BatchedEKF, BatchedUKF
from estimators.rbpf import RaoBlackwellisedParticleFilter, RaoBlackwellisedPopulation
from estimators.strapdown import (BatchedStrapdownEKF, BatchedStrapdownUKF, ImuNoise, StrapdownEKF, StrapdownModel,
                                  StrapdownUKF, strapdown_q_diagonal)
from estimators.wind import BatchedWindEKF, BatchedWindUKF, WindEKF, WindModel, WindParams, WindUKF
from quadsim.config import ConfigError
from quadsim.filters.entries import (BANDWIDTH, DRAG_NOISE, GUST_SCALES, NOISE, ROTOR_TERMS, SIGMA_POINTS,
                                     FilterEntry)
from quadsim.filters.scenario import default_filter_params, model_params, unmodelled_wind
from quadsim.registry import FILTERS
from quadsim.wind import gust_model, turbulence_params
from quadsim.world.rotors import disc_area, hover_inflow_slope
from quadsim.world.sensors import sensors_of

def _batched(kind: type):
    """The population form of a batched kind; a particle population draws from a copy of the trial's stream."""
    if issubclass(kind, ParticlePopulation):
        return lambda candidates, model, rng: kind(candidates, model, copy.deepcopy(rng))
    return lambda candidates, model, rng: kind(candidates, model)


def _seeds(kind: type):
    """The population form of a filter over the flights of several seeds: a member that breaks down fails where its
    single filter raises (``estimators.kalman_population``)."""
    return lambda members, model: kind(members, model, fail_nonfinite=False)


#: The sensors the particle filters fuse only on a vehicle whose pitch their model describes
#: (``FilterEntry.needs_model_pitch``): the IMU, whose gyro pins the pitch rate of every particle.
PARTICLE_GYRO = ("imu",)
#: ... and the one the bootstrap PF refuses on every vehicle (``FilterEntry.refuses``): with the pitch rate pinned,
#: the pitch angle's spread is fed only by its small process noise, and each resampling copies a few values of it
BOOTSTRAP_REFUSES = (("imu", ("with the gyro pinning every particle's pitch rate, resampling leaves the cloud a few "
                              "pitch angles that its process noise does not spread again, and it grows "
                              "over-confident in the pitch; rpf's kernel spreads them (--filter rpf), or run it "
                              "with --sensors paper")),)

FILTERS.register("ekf", FilterEntry(
    "ekf", lambda p, m, rng: EKF(p, m), _batched(BatchedEKF), _seeds(BatchedEKF), colour=(230, 159, 0),
    description="extended Kalman filter (filterpy; RK4 mean, 4th-order Taylor transition)"))
FILTERS.register("ukf", FilterEntry(
    "ukf", lambda p, m, rng: UKF(p, m), _batched(BatchedUKF), _seeds(BatchedUKF), tunable=NOISE + SIGMA_POINTS,
    colour=(86, 180, 233),
    description="unscented Kalman filter (filterpy; Merwe sigma points)"))
FILTERS.register("pf", FilterEntry(
    "pf", lambda p, m, rng: ParticleFilter(p, m, rng), _batched(ParticlePopulation), colour=(204, 121, 167),
    particles=True, refuses=BOOTSTRAP_REFUSES, needs_model_pitch=PARTICLE_GYRO,
    description="bootstrap particle filter (vectorised over particles)"))
FILTERS.register("rpf", FilterEntry(
    "rpf", lambda p, m, rng: RegularisedParticleFilter(p, m, rng), _batched(RegularisedParticlePopulation),
    tunable=NOISE + BANDWIDTH, colour=(0, 158, 115), particles=True, needs_model_pitch=PARTICLE_GYRO,
    description="regularised particle filter (Gaussian kernel jitter after each resampling)"))


def wind_model(config):
    """The wind filters' process model in scenario ``config``: the vehicle's constants, the scenario's air density,
    drag areas and mean wind, its gusts' stationary std and L / V (Gauss-Markov; no gust states in calm air), and
    the bias of its barometer, if it has one whose bias drifts or starts off zero (a state ``b_baro``, a random
    walk; a Gauss-Markov bias is taken as the walk it is over times below its time constant)."""
    w = config.wind
    gusts = {"gust_model": "none"}
    if w.model != "none":
        p = turbulence_params(w)
        sigma = gust_model(w).stationary_std()
        gusts = {"sigma_u_mps": float(sigma[0]), "sigma_w_mps": float(sigma[1]), "length_u_m": p.length_u_m,
                 "length_w_m": p.length_w_m, "airspeed_mps": p.airspeed_mps}
    baro = config.sensors.barometer
    bias = {} if baro is None else {"baro_bias_walk_m_per_rts": baro.bias_walk_m_per_rts,
                                    "baro_bias_std_m": baro.bias_std_m}
    # the rotors' drag and inflow as the truth has them (both 0, off, unless the scenario's vehicle has them);
    # the inflow linearised at hover; the rotors' geometry for the momentum inflow, the per-rotor drag and the
    # motor lag's clip, used only when a filter's settings turn them on (inflow_model: momentum, rotor_drag_model:
    # per_rotor, motor_time_constant_s)
    v = config.vehicle
    rotors = {key: value for key, value in (("rotor_drag_per_s", v.rotor_drag_per_s),
                                            ("inflow_per_mps", -hover_inflow_slope(v, w.air_density_kgpm3))) if value}
    rotors.update(rotor_disc_area_m2=disc_area(v), rotor_pitch_speed_mps=v.rotor_pitch_speed_mps,
                  rotor_arm_m=v.arm_length_m, max_rotor_thrust_n=v.max_rotor_thrust_n, rotor_height_m=v.rotor_height_m)
    return WindModel(WindParams(vehicle=model_params(config), air_density_kgpm3=w.air_density_kgpm3,
                                cda_x_m2=w.cda_x_m2, cda_z_m2=w.cda_z_m2, mean_wind_mps=w.mean_wind_mps, **gusts,
                                **bias, **rotors), dt_s=config.timing.control_step_s)


#: The wind filters' vehicle Q: the 6-state default's unmodelled acceleration scaled by this fraction. Their model
#: carries the drag, so what is left is the mismatch of the gust model (a Gauss-Markov process against the truth's
#: Von Karman spectrum), the drag's variation within a step and, for the EKF, its linearisation of |v_air| v_air
#: (over-confident where the air speed crosses zero). Each fraction is chosen, in the paper's scenario, for a
#: vehicle NEES near 6, its expected value for a consistent filter of six states.
WIND_RESIDUAL_FRACTION = {"ekf_wind": 0.5, "ukf_wind": 0.1}
#: ... and the noise (m/s^2) with which each fuses an accelerometer through its drag model (``drag_noise_mps2``):
#: the UKF sees the gusts best at 0.05 (at Category 5 and MIL severe, px4_like); the EKF, linearising the quadratic
#: drag, loses the gusts at Category 5 below about 0.3 (its gust estimate goes astray and over-confident)
WIND_DRAG_NOISE = {"ekf_wind": 0.3, "ukf_wind": 0.05}


def wind_params(config, name: str) -> FilterParams:
    """The wind filter ``name``'s default params: those of the vehicle's six states (``quadsim.filters.default_filter_params``)
    with the unmodelled acceleration cut to its ``WIND_RESIDUAL_FRACTION``, and its ``WIND_DRAG_NOISE``; the gust
    blocks come from the model."""
    base = default_filter_params(config)
    wind = unmodelled_wind(config)
    floor = 0.01  # m/s^2, as unmodelled_wind's floor in calm air
    for axis in ("accel_x_mps2", "accel_z_mps2"):
        wind[axis] = max(WIND_RESIDUAL_FRACTION[name] * wind[axis], floor)
    q = default_params(config.timing.control_step_s, **wind, measurement_var_m2=1.0).Q
    return base.replace(Q=q, model_settings={"drag_noise_mps2": WIND_DRAG_NOISE[name]})


FILTERS.register("ekf_wind", FilterEntry(
    "ekf_wind", lambda p, m, rng: WindEKF(p, m), seed_population=_seeds(BatchedWindEKF),
    tunable=NOISE + GUST_SCALES + DRAG_NOISE + ROTOR_TERMS,
    colour=(213, 94, 0),
    model_for=wind_model, params_for=lambda config: wind_params(config, "ekf_wind"),
    description="EKF with gust states (Gauss-Markov or Dryden) and the gusts' drag in its model"))
FILTERS.register("ukf_wind", FilterEntry(
    "ukf_wind", lambda p, m, rng: WindUKF(p, m), seed_population=_seeds(BatchedWindUKF),
    tunable=NOISE + SIGMA_POINTS + GUST_SCALES + DRAG_NOISE + ROTOR_TERMS,
    colour=(0, 114, 178),
    model_for=wind_model, params_for=lambda config: wind_params(config, "ukf_wind"),
    description="UKF with gust states (Gauss-Markov or Dryden) and the gusts' drag in its model"))


def _scenario_imu(config, name: str):
    """The scenario's IMU sensor, or a one-line ConfigError naming the filter ``name`` and the option that would
    give one."""
    imu = next((s for s in sensors_of(config) if s.name == "imu"), None)
    if imu is None:
        raise ConfigError("--filter", name, "predicts with an IMU, which this scenario does not carry (its "
                          f"sensors: {', '.join(s.name for s in sensors_of(config))}); give it one: --sensors "
                          "px4_like, or an imu entry in its sensors: section", config.source)
    return imu


def strapdown_model(config):
    """The strapdown filters' process model: the IMU integrated over each control step."""
    return StrapdownModel(dt_s=config.timing.control_step_s, gravity_mps2=config.vehicle.gravity_mps2)


#: Floors of the strapdown filters' initial bias std when the sensor's starting bias is 0 (P0 must be positive):
#: 1 mm/s^2, 0.1 mrad/s and 1 cm of barometer bias, well inside what the fixes resolve in a few seconds.
STRAPDOWN_BIAS_STD_FLOOR = (1e-3, 1e-4, 1e-2)


def strapdown_params(config, name: str = "ekf_strapdown") -> FilterParams:
    """The strapdown filters' default params: Q from the scenario IMU's datasheet densities (white noise and bias
    random walks, ``estimators.strapdown.strapdown_q_diagonal``), P0 of the biases from its turn-on bias std (at
    least ``STRAPDOWN_BIAS_STD_FLOOR``), R, x0 and the vehicle's P0 as every filter's
    (``quadsim.filters.default_filter_params``)."""
    imu = _scenario_imu(config, name)
    baro = next((s for s in sensors_of(config) if s.name == "barometer"), None)
    base = default_filter_params(config)
    noise = ImuNoise(imu.accel_noise_mps2_per_rthz, imu.gyro_noise_rps_per_rthz, imu.accel_bias_walk_mps3_per_rthz,
                     imu.gyro_bias_walk_rps2_per_rthz)
    a0 = max(imu.accel_bias_std_mps2, STRAPDOWN_BIAS_STD_FLOOR[0])
    g0 = max(imu.gyro_bias_std_rps, STRAPDOWN_BIAS_STD_FLOOR[1])
    b0 = max(baro.bias_std_m, STRAPDOWN_BIAS_STD_FLOOR[2]) if baro is not None else 1.0
    p0 = np.concatenate([np.diag(base.P0), [a0**2, a0**2, g0**2, b0**2]])
    q = strapdown_q_diagonal(noise, config.timing.control_step_s,
                             baro_bias_walk_m_per_rts=baro.bias_walk_m_per_rts if baro is not None else 0.0)
    return base.replace(Q=np.diag(q), x0=np.concatenate([base.x0, np.zeros(4)]), P0=np.diag(p0))


FILTERS.register("ekf_strapdown", FilterEntry(
    "ekf_strapdown", lambda p, m, rng: StrapdownEKF(p, m), seed_population=_seeds(BatchedStrapdownEKF),
    colour=(190, 120, 50), model_for=strapdown_model,
    params_for=lambda config: strapdown_params(config, "ekf_strapdown"), needs_sensor="imu",
    description="EKF predicting with the IMU (strapdown, accelerometer and gyro bias states)"))
FILTERS.register("ukf_strapdown", FilterEntry(
    "ukf_strapdown", lambda p, m, rng: StrapdownUKF(p, m), seed_population=_seeds(BatchedStrapdownUKF),
    tunable=NOISE + SIGMA_POINTS, colour=(200, 190, 255),
    model_for=strapdown_model, params_for=lambda config: strapdown_params(config, "ukf_strapdown"),
    needs_sensor="imu",
    description="UKF predicting with the IMU (strapdown, accelerometer and gyro bias states)"))


# Rao-Blackwellised PF (estimators.rbpf): particles on the pitch pair, a Kalman filter per particle on the rest
#: The RBPF's default particle count: each particle carries a Kalman filter (about ten bootstrap particles' cost),
#: and a few hundred keep it consistent at Category 5.
RBPF_PARTICLES = 500


def rbpf_params(config) -> FilterParams:
    """The RBPF's default params: every filter's (``quadsim.filters.default_filter_params``) with ``RBPF_PARTICLES``."""
    return default_filter_params(config).replace(n_particles=RBPF_PARTICLES)


FILTERS.register("rbpf", FilterEntry(
    "rbpf", lambda p, m, rng: RaoBlackwellisedParticleFilter(p, m, rng), _batched(RaoBlackwellisedPopulation),
    colour=(148, 103, 189), particles=True, params_for=rbpf_params, needs_model_pitch=PARTICLE_GYRO,
    description="Rao-Blackwellised particle filter (particles on pitch, a Kalman filter per particle on the rest)"))
