"""The filter registry's entries: how to build a filter, a population of it, what can be tuned, how it looks.

A filter is any class with the interface of ``estimators.base.Filter`` built as ``cls(params, model)`` or
``cls(params, model, rng)``; ``FilterEntry.of`` wraps such a class, so a user's filter needs no quadsim code::

    python -m quadsim.run --filter examples.cv_filter:ConstantVelocityKF

The package's own filters are registered at the bottom of this module. An installed package registers its own
under the entry-point group ``quadsim.filters`` (the entry point names a class or a ``FilterEntry``).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from estimators import (EKF, UKF, FilterParams, Measurement, ParticleFilter, ParticlePopulation,
                        RegularisedParticleFilter, RegularisedParticlePopulation, position_measurement)
from estimators.batched import BatchedEKF, BatchedUKF, run_population
from estimators.rbpf import RaoBlackwellisedParticleFilter, RaoBlackwellisedPopulation
from estimators.strapdown import StrapdownEKF, StrapdownUKF
from estimators.wind import WindEKF, WindParams, WindUKF
from quadsim import interrupts
from quadsim.registry import FILTERS


@dataclass(frozen=True)
class Tunable:
    """One block of a filter's search space: ``size`` numbers, each searched within ``bounds`` (a ``--tuning``
    file overrides the bounds under ``name``); ``get(params) -> (size,)`` reads them, ``put(params, values)``
    returns new params with them; ``file_key`` is where a params file holds it."""

    name: str
    bounds: tuple[float, float]
    size: Callable[[FilterParams], int]
    get: Callable[[FilterParams], np.ndarray]
    put: Callable[[FilterParams, np.ndarray], FilterParams]
    file_key: str | None = None  # its --params file key (default: the name without log10_); "model.X": model_settings


def _diagonal(attribute: str) -> Tunable:
    return Tunable(f"log10_{attribute.lower()}", (-20.0, 1.0) if attribute == "Q" else (-4.0, 1.0),
                   size=lambda p: getattr(p, attribute).shape[0],
                   get=lambda p: np.log10(np.diag(getattr(p, attribute))),
                   put=lambda p, v: p.replace(**{attribute: np.diag(10.0 ** np.asarray(v, dtype=float))}))


def _model_setting(name: str, bounds: tuple[float, float], size: int, default: float = 1.0) -> Tunable:
    """A block of ``size`` numbers in ``FilterParams.model_settings[name]`` (``default`` each when absent), written
    under ``model:`` in a params file."""
    def get(p):
        return np.broadcast_to(np.asarray(p.model_settings.get(name, default), dtype=float), (size,)).copy()

    def put(p, v):
        value = float(v[0]) if size == 1 else [float(x) for x in v]
        return p.replace(model_settings={**p.model_settings, name: value})

    return Tunable(name, bounds, size=lambda p: size, get=get, put=put, file_key=f"model.{name}")


def _scalar(name: str, bounds: tuple[float, float]) -> Tunable:
    return Tunable(name, bounds, size=lambda p: 1, get=lambda p: np.array([getattr(p, name)]),
                   put=lambda p, v: p.replace(**{name: float(v[0])}))


#: log10 of the diagonals of Q and R: what every FilterParams-driven filter can tune (the paper's q1..q6, r1, r2)
NOISE = (_diagonal("Q"), _diagonal("R"))
#: the UKF's sigma-point scaling (van der Merwe)
SIGMA_POINTS = (_scalar("alpha", (0.01, 1.0)), _scalar("beta", (0.0, 4.0)), _scalar("kappa", (-3.0, 3.0)))
#: the regularised PF's kernel bandwidth, a multiple of the optimal one (0: the bootstrap filter)
BANDWIDTH = (_scalar("bandwidth_scale", (0.0, 2.0)),)
#: the wind filters' gust model: scales [u, w] of the scenario's gust std sigma and correlation time L / V
GUST_SCALES = (_model_setting("gust_sigma_scale", (0.2, 5.0), 2), _model_setting("gust_tau_scale", (0.2, 5.0), 2))
#: ... and the noise (m/s^2) with which they fuse an accelerometer through their drag model
DRAG_NOISE = (_model_setting("drag_noise_mps2", (0.01, 3.0), 1, default=WindParams.drag_noise_mps2),)


@dataclass(frozen=True)
class FilterEntry:
    """What the commands need to know about one filter.

    build(params, model, rng) -> a filter; ``rng`` is the filter's own random stream (ignored by deterministic
        filters).
    population(candidates, model, commands, measurements, rng) -> (P, n_steps, n) posterior estimates of a whole
        GA population on fixed data in one pass, or None (tuning then runs the candidates one at a time).
    tunable : the search space of ``quadsim.tune``.
    colour : RGB of its traces in the recording (None: one is derived from the name). The package's filters use
        Okabe-Ito colours (orange, sky blue, reddish purple, bluish green), told apart on a dark background and
        with the common colour-vision deficiencies.
    particles : whether it uses ``n_particles``, ``resampling`` and ``resample_threshold`` of its params
        (tuning then keeps the particle count fixed and writes them to the params file).
    estimator : False for an entry that does not estimate (the oracle, which is given the true state): it is left
        out of ``estimator_names``, what "all filters" means.
    model_for(config) -> the process model the filter runs on in scenario ``config`` (None: the 6-state analytic
        model, ``quadsim.experiment.trial.filter_model``).
    params_for(config) -> its default ``FilterParams`` in ``config`` (None: ``trial.default_filter_params``).
    A filter whose model needs scenario constants (the wind filters: rho, CdA, the gusts' sigma and L / V) or
    whose state is not the vehicle's six gives both.
    needs_sensor : a sensor the scenario must carry for this filter (the strapdown filters' ``imu``); "all
        filters" of a scenario without it leave the filter out.
    """

    name: str
    build: Callable[[FilterParams, Any, np.random.Generator], Any]
    population: Callable[..., np.ndarray] | None = None
    tunable: tuple[Tunable, ...] = NOISE
    colour: tuple[int, int, int] | None = None
    particles: bool = False
    description: str = ""
    estimator: bool = True
    model_for: Callable[[Any], Any] | None = None
    params_for: Callable[[Any], FilterParams] | None = None
    needs_sensor: str | None = None

    @classmethod
    def of(cls, name: str, obj: Any) -> "FilterEntry":
        """``obj`` as an entry: an entry as it is, or a filter class built as ``cls(params, model[, rng])``."""
        if isinstance(obj, FilterEntry):
            return obj
        if not callable(obj):
            raise TypeError(f"{name} is neither a FilterEntry nor a filter class")
        try:
            takes_rng = len(inspect.signature(obj).parameters) >= 3
        except (TypeError, ValueError):
            takes_rng = False
        build = (lambda p, m, rng: obj(p, m, rng)) if takes_rng else (lambda p, m, rng: obj(p, m))
        doc = (inspect.getdoc(obj) or "").split("\n")[0]
        return cls(name=name, build=build, description=doc)

    def run_population(self, candidates: Sequence[FilterParams], model: Any, commands: np.ndarray,
                       measurements: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(P, n_steps, n) posterior estimates of every candidate: the batched pass when the entry has one,
        otherwise each candidate built and run in turn, from a copy of ``rng`` (common random numbers); a
        candidate that breaks down is NaN from there on."""
        if self.population is not None:
            return self.population(candidates, model, commands, measurements, rng)
        rows = []
        for params in candidates:
            f = self.build(params, model, _copy(rng))
            position = position_measurement(params.R)  # the candidate's own R, as the batched forms read a bare z
            est = np.full((len(commands), np.asarray(f.x).size), np.nan)
            with np.errstate(all="ignore"):
                for k, (u, z) in enumerate(zip(commands, measurements)):
                    try:
                        f.predict(u)
                        f.update(Measurement((k + 1) * model.dt_s, z, position))
                        est[k] = f.x
                    except BaseException as err:  # a breakdown ends that candidate (NaN from there), as in a trial
                        if interrupts.by_user(err):
                            raise
                        break
            rows.append(est)
        return np.stack(rows)


#: What every filter must have, whatever it is built from (``estimators.base.Filter``; docs/reference.md section 4):
#: methods, and attributes read after every step. ``state_names`` is optional (default: the vehicle's six).
REQUIRED_METHODS = ("predict", "update")
REQUIRED_ATTRIBUTES = ("x", "P", "y", "S")


def layout_problem(x: Any, P: Any, n: int) -> str | None:
    """What is wrong with a filter's ``x`` and ``P`` for a layout of ``n`` states (``state_names``), or None: ``x``
    must have shape (n,) and ``P`` (n, n), both finite numbers. Cheap enough for every step of a trial."""
    if np.shape(x) != (n,):
        shape = np.shape(x)
        what = f"{shape[0]} entries" if len(shape) == 1 else f"shape {shape}"
        return f"x has {what}, state_names names {n}"
    if np.shape(P) != (n, n):
        return f"P has shape {np.shape(P)}, not ({n}, {n}) for the {n} states of state_names"
    return None


def check_built(name: str, f: Any) -> tuple[str, ...]:
    """Check a newly built filter ``f`` of ``name``: not None, the members every filter has, a ``state_names`` of
    distinct strings, ``x`` (n,) and ``P`` (n, n) of finite numbers for its n states. Returns its state names
    (``estimators.model.STATE_NAMES`` when it names none); ValueError saying what is wrong otherwise."""
    from estimators.model import STATE_NAMES

    if f is None:
        raise ValueError("its constructor returned None, not a filter (give a class, or a function returning a "
                         "filter object)")
    missing = [m for m in REQUIRED_METHODS if not callable(getattr(f, m, None))]
    missing += [a for a in REQUIRED_ATTRIBUTES if not hasattr(f, a)]
    if missing:
        raise ValueError(f"the {type(f).__name__} it built has no {', '.join(missing)} (a filter needs "
                         f"{', '.join(REQUIRED_METHODS + REQUIRED_ATTRIBUTES)}; see README 'Your own filter')")
    given = getattr(f, "state_names", STATE_NAMES)
    try:
        names = () if isinstance(given, str) else tuple(given)
    except TypeError:
        names = ()
    if not names or not all(isinstance(s, str) for s in names):
        raise ValueError(f"state_names must be a non-empty sequence of state names, got {given!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"state_names {names} names a state twice")
    problem = layout_problem(f.x, f.P, len(names))
    if problem is not None:
        raise ValueError(problem)
    for attribute in ("x", "P"):
        value = getattr(f, attribute)
        try:
            finite = bool(np.all(np.isfinite(np.asarray(value, dtype=float))))
        except (TypeError, ValueError):
            raise ValueError(f"{attribute} is not an array of numbers ({type(value).__name__})") from None
        if not finite:
            raise ValueError(f"its initial {attribute} is not finite")
    return names


def _copy(rng: np.random.Generator) -> np.random.Generator:
    g = np.random.Generator(type(rng.bit_generator)())
    g.bit_generator.state = rng.bit_generator.state
    return g


def _batched(kind: type):
    def population(candidates, model, commands, measurements, rng):
        return run_population(kind, candidates, model, commands, measurements, seed=rng)
    return population


def resolve(name: str) -> FilterEntry:
    """The entry for a registered name (a class an installed package registered becomes one) or a
    ``module:attribute``; ``registry.UnknownName`` otherwise."""
    return FilterEntry.of(name, FILTERS.resolve(name))


def estimator_names(config=None) -> tuple[str, ...]:
    """The registered filters that estimate, in registration order: every one but the oracle; given a scenario
    ``config``, those it can run (a filter that needs a sensor the scenario does not carry is left out)."""
    carried = None if config is None else set(config.sensors.names)
    return tuple(name for name in FILTERS.names() if resolve(name).estimator
                 and (carried is None or resolve(name).needs_sensor in (None, *carried)))


def filter_option(value: str) -> str:
    """argparse type of a filter option: a registered name or a loadable ``module:attribute``, else one line."""
    import argparse

    try:
        resolve(value)
    except (ValueError, TypeError) as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return value


FILTERS.register("ekf", FilterEntry(
    "ekf", lambda p, m, rng: EKF(p, m), _batched(BatchedEKF), colour=(230, 159, 0),
    description="extended Kalman filter (filterpy; RK4 mean, 4th-order Taylor transition)"))
FILTERS.register("ukf", FilterEntry(
    "ukf", lambda p, m, rng: UKF(p, m), _batched(BatchedUKF), tunable=NOISE + SIGMA_POINTS, colour=(86, 180, 233),
    description="unscented Kalman filter (filterpy; Merwe sigma points)"))
FILTERS.register("pf", FilterEntry(
    "pf", lambda p, m, rng: ParticleFilter(p, m, rng), _batched(ParticlePopulation), colour=(204, 121, 167),
    particles=True,
    description="bootstrap particle filter (vectorised over particles)"))
FILTERS.register("rpf", FilterEntry(
    "rpf", lambda p, m, rng: RegularisedParticleFilter(p, m, rng), _batched(RegularisedParticlePopulation),
    tunable=NOISE + BANDWIDTH, colour=(0, 158, 115), particles=True,
    description="regularised particle filter (Gaussian kernel jitter after each resampling)"))


def wind_model(config):
    """The wind filters' process model in scenario ``config``: the vehicle's constants, the scenario's air density,
    drag areas and mean wind, its gusts' stationary std and L / V (Gauss-Markov; no gust states in calm air), and
    the bias of its barometer, if it has one whose bias drifts or starts off zero (a state ``b_baro``, a random
    walk; a Gauss-Markov bias is taken as the walk it is over times below its time constant)."""
    from estimators.wind import WindModel, WindParams
    from quadsim.experiment.trial import model_params
    from quadsim.wind import gust_model, turbulence_params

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
    return WindModel(WindParams(vehicle=model_params(config), air_density_kgpm3=w.air_density_kgpm3,
                                cda_x_m2=w.cda_x_m2, cda_z_m2=w.cda_z_m2, mean_wind_mps=w.mean_wind_mps, **gusts,
                                **bias), dt_s=config.timing.control_step_s)


#: The wind filters' vehicle Q: the 6-state default's unmodelled acceleration scaled by this fraction. Their model
#: carries the drag, so what is left is the mismatch of the gust model (a Gauss-Markov process against the truth's
#: Von Karman spectrum), the drag's variation within a step and, for the EKF, its linearisation of |v_air| v_air
#: (over-confident where the air speed crosses zero). Chosen on seeds 0-3 of the paper's scenario (20 s) for a
#: vehicle NEES near 6: the UKF's 0.1 gives 5.2 (0.3: 4.2), the EKF's 0.5 gives 7.8 (0.3: 15, 0.1: 46).
WIND_RESIDUAL_FRACTION = {"ekf_wind": 0.5, "ukf_wind": 0.1}
#: ... and the noise (m/s^2) with which each fuses an accelerometer through its drag model (``drag_noise_mps2``):
#: the UKF sees the gusts best at 0.05 (at Category 5 and MIL severe, px4_like); the EKF, linearising the quadratic
#: drag, loses the gusts at Category 5 below about 0.3 (at 0.05, u_g RMSE 0.51 of sigma and a median NEES of 62)
WIND_DRAG_NOISE = {"ekf_wind": 0.3, "ukf_wind": 0.05}


def wind_params(config, name: str) -> FilterParams:
    """The wind filter ``name``'s default params: those of the vehicle's six states (``trial.default_filter_params``)
    with the unmodelled acceleration cut to its ``WIND_RESIDUAL_FRACTION``, and its ``WIND_DRAG_NOISE``; the gust
    blocks come from the model."""
    from estimators import default_params
    from quadsim.experiment.trial import default_filter_params, unmodelled_wind

    base = default_filter_params(config)
    wind = unmodelled_wind(config)
    floor = 0.01  # m/s^2, as unmodelled_wind's floor in calm air
    for axis in ("accel_x_mps2", "accel_z_mps2"):
        wind[axis] = max(WIND_RESIDUAL_FRACTION[name] * wind[axis], floor)
    q = default_params(config.timing.control_step_s, **wind, measurement_var_m2=1.0).Q
    return base.replace(Q=q, model_settings={"drag_noise_mps2": WIND_DRAG_NOISE[name]})


FILTERS.register("ekf_wind", FilterEntry(
    "ekf_wind", lambda p, m, rng: WindEKF(p, m), tunable=NOISE + GUST_SCALES + DRAG_NOISE, colour=(213, 94, 0),
    model_for=wind_model, params_for=lambda config: wind_params(config, "ekf_wind"),
    description="EKF with gust states (Gauss-Markov or Dryden) and the gusts' drag in its model"))
FILTERS.register("ukf_wind", FilterEntry(
    "ukf_wind", lambda p, m, rng: WindUKF(p, m), tunable=NOISE + SIGMA_POINTS + GUST_SCALES + DRAG_NOISE,
    colour=(0, 114, 178),
    model_for=wind_model, params_for=lambda config: wind_params(config, "ukf_wind"),
    description="UKF with gust states (Gauss-Markov or Dryden) and the gusts' drag in its model"))


def _scenario_imu(config, name: str):
    """The scenario's IMU sensor, or a one-line ConfigError naming the filter ``name`` and the option that would
    give one."""
    from quadsim.config import ConfigError
    from quadsim.experiment.trial import sensors_of

    imu = next((s for s in sensors_of(config) if s.name == "imu"), None)
    if imu is None:
        raise ConfigError("--filter", name, "predicts with an IMU, which this scenario does not carry (its "
                          f"sensors: {', '.join(s.name for s in sensors_of(config))}); give it one: --sensors "
                          "px4_like, or an imu entry in its sensors: section", config.source)
    return imu


def strapdown_model(config):
    """The strapdown filters' process model: the IMU integrated over each control step."""
    from estimators.strapdown import StrapdownModel

    return StrapdownModel(dt_s=config.timing.control_step_s, gravity_mps2=config.vehicle.gravity_mps2)


#: Floors of the strapdown filters' initial bias std when the sensor's starting bias is 0 (P0 must be positive):
#: 1 mm/s^2, 0.1 mrad/s and 1 cm of barometer bias, well inside what the fixes resolve in a few seconds.
STRAPDOWN_BIAS_STD_FLOOR = (1e-3, 1e-4, 1e-2)


def strapdown_params(config, name: str = "ekf_strapdown") -> FilterParams:
    """The strapdown filters' default params: Q from the scenario IMU's datasheet densities (white noise and bias
    random walks, ``estimators.strapdown.strapdown_q_diagonal``), P0 of the biases from its turn-on bias std (at
    least ``STRAPDOWN_BIAS_STD_FLOOR``), R, x0 and the vehicle's P0 as every filter's
    (``trial.default_filter_params``)."""
    from estimators.strapdown import ImuNoise, strapdown_q_diagonal
    from quadsim.experiment.trial import default_filter_params

    from quadsim.experiment.trial import sensors_of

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
    "ekf_strapdown", lambda p, m, rng: StrapdownEKF(p, m), colour=(190, 120, 50), model_for=strapdown_model,
    params_for=lambda config: strapdown_params(config, "ekf_strapdown"), needs_sensor="imu",
    description="EKF predicting with the IMU (strapdown, accelerometer and gyro bias states)"))
FILTERS.register("ukf_strapdown", FilterEntry(
    "ukf_strapdown", lambda p, m, rng: StrapdownUKF(p, m), tunable=NOISE + SIGMA_POINTS, colour=(200, 190, 255),
    model_for=strapdown_model, params_for=lambda config: strapdown_params(config, "ukf_strapdown"),
    needs_sensor="imu",
    description="UKF predicting with the IMU (strapdown, accelerometer and gyro bias states)"))


# Rao-Blackwellised PF (estimators.rbpf): particles on the pitch pair, a Kalman filter per particle on the rest
#: The RBPF's default particle count: each particle carries a Kalman filter (about ten bootstrap particles' cost),
#: and a few hundred keep it consistent (measured at 200 and 1000: median mean NEES 3.2 at Category 5).
RBPF_PARTICLES = 500


def rbpf_params(config) -> FilterParams:
    """The RBPF's default params: every filter's (``trial.default_filter_params``) with ``RBPF_PARTICLES``."""
    from quadsim.experiment.trial import default_filter_params

    return default_filter_params(config).replace(n_particles=RBPF_PARTICLES)


FILTERS.register("rbpf", FilterEntry(
    "rbpf", lambda p, m, rng: RaoBlackwellisedParticleFilter(p, m, rng), _batched(RaoBlackwellisedPopulation),
    colour=(148, 103, 189), particles=True, params_for=rbpf_params,
    description="Rao-Blackwellised particle filter (particles on pitch, a Kalman filter per particle on the rest)"))
