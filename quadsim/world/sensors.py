"""Sensors of the truth world, registered in ``quadsim.registry.SENSORS``.

Every sensor samples the truth at its own times, on the physics-step grid: sample ``i = 1, 2, ...`` at physics
step ``round(i / (rate_hz * physics_step_s))`` (``sample_steps``; a rate that does not divide the physics rate is
rounded to the nearest physics step), the first one period after the start, as the paper's position fix (its first
reading is at the end of the first control step). A reading describes the vehicle at its sample time ``t`` and is
delivered to the estimator ``latency_s`` later: at the first control step whose end is at or after
``t + latency_s`` (``quadsim.experiment.loop.fly``). A dropped reading (``dropped``) is never delivered.

A reading is ``clean(sample) + noise``, clipped where the sensor has a range: ``clean`` is the true value of what
it measures at one ``Sample`` of the truth, and the noise comes from its own random stream through
``noise_source(rng)``, drawn in order, sample after sample (white noise and, for the IMU and the barometer, a
drifting bias). ``R`` is the covariance of the white part of one reading; ``measurement_model(R)`` is how a filter
sees the sensor (an ``estimators.measurement.MeasurementModel`` of the vehicle state, by default with the true
``R``), so that every filter fuses every sensor that has one.

Sensors here:

- ``position`` (the paper's): ``z = [p_n, h] + v``, ``v ~ N(0, diag(std_p_n^2, std_h^2))``, by default every control
  step with 0.1 m on each axis and no latency;
- ``gnss``: the same fix as a GNSS receiver gives it: 10 Hz, 0.5 m horizontal and 1 m vertical, 0.1 s latency;
- ``barometer``: ``z = [h + b + k |v_air|^2] + v``, a bias ``b`` drifting as a random walk (or Gauss-Markov) and an
  optional error from the air's dynamic pressure;
- ``imu``: ``z = [f_x, f_z, q]`` from MuJoCo's accelerometer and gyro at the centre of mass, each axis with white
  noise and a drifting bias, clipped to the device's range.

Bias processes, per axis, between samples ``dt`` apart, with ``sigma_b`` the bias random walk density and ``xi``
standard normal: a random walk ``b += sigma_b sqrt(dt) xi``; with a correlation time ``tau``, first-order
Gauss-Markov ``b = exp(-dt/tau) b + sigma_b sqrt(tau/2 (1 - exp(-2 dt/tau))) xi``, which behaves as the random walk
for lags much shorter than ``tau`` and settles at the standard deviation ``sigma_b sqrt(tau/2)``. A white noise
density ``N`` (per root hertz) becomes the standard deviation ``N sqrt(rate_hz)`` of one sample.
"""

from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.signal import lfilter

from estimators.measurement import LinearMeasurement, position_measurement
from quadsim.config import ConfigError
from quadsim.registry import SENSORS

#: Draws of noise taken from a sensor's stream at a time during a flight (the order of the draws does not depend on
#: it: a stream is read sample after sample, each sample's numbers in a row).
NOISE_CHUNK = 4096


@dataclass(frozen=True)
class SensorRecord:
    """Every reading of one sensor that reached the estimator in a run: ``step[i]`` is the control step after which
    reading ``i`` was delivered, ``time_s[i]`` the time it describes (its sample time); ``z`` is ``(k, m)``.
    A dropped reading is absent."""

    name: str
    step: np.ndarray  # (k,) int
    time_s: np.ndarray  # (k,)
    z: np.ndarray  # (k, m)


class Sample(NamedTuple):
    """What a sensor can see of the truth at one physics step: ``state`` ``[p_n, h, u, w, theta, q]``,
    ``air_velocity`` the world-frame ``[x, z]`` velocity of the vehicle through the air (m/s, vehicle minus wind),
    and ``imu`` ``[f_x, f_z, q]`` (``TruthWorld.imu``; None unless a sensor that ``needs_imu`` samples there)."""

    time_s: float
    state: np.ndarray
    air_velocity: tuple[float, float]
    imu: np.ndarray | None


def sample_steps(rate_hz: float, n_physics: int, physics_step_s: float) -> np.ndarray:
    """Physics steps ``j`` (time ``j * physics_step_s``) at which a sensor of ``rate_hz`` samples within
    ``n_physics`` physics steps: one period after the start, then every period, each rounded to the nearest physics
    step."""
    period = 1.0 / (rate_hz * physics_step_s)  # in physics steps
    count = int(math.floor(n_physics / period + 1e-9))
    steps = np.rint(np.arange(1, count + 1) * period).astype(np.int64)
    return steps[(steps >= 1) & (steps <= n_physics)]


@functools.lru_cache(maxsize=64)
def _end_weights(spans: tuple, starts: tuple, averaging: bool) -> tuple[np.ndarray, np.ndarray]:
    """For readings whose pitch rate is the mean over the physics steps ``spans`` ``((first, stop), ...)`` and
    control steps starting at ``starts`` (the oldest also before), all in physics steps relative to the last step's
    end: ``(thrust, torque)`` (k, steps) weights, each reading's mean commanded thrust being ``thrust @ F`` and its
    rate's change to the end ``torque @ tau * h / I`` (``ImuSensor.at_step_end``). The thrust of a time is that of
    the physics step starting there (averaged: ``imu_mean`` reads each step's own forces) or ending there (a point
    sample, the left limit)."""
    bounds = np.array(starts[1:] + (0,), dtype=float)
    first = np.array(starts, dtype=float)
    first[0] = -np.inf
    thrust, torque = np.zeros((len(spans), len(starts))), np.zeros((len(spans), len(starts)))
    for r, (a, b) in enumerate(spans):
        t = np.arange(a, b, dtype=float)[:, None]  # (L, 1)
        torque[r] = np.clip(bounds - np.maximum(t, first), 0.0, None).mean(axis=0)  # mean overlap with [t, end]
        within = t[:, 0] + (0.5 if averaging else -0.5)
        held = np.minimum(np.searchsorted(bounds, within, side="right"), len(starts) - 1)
        thrust[r] = np.bincount(held, minlength=len(starts)) / len(within)
    thrust.setflags(write=False)
    torque.setflags(write=False)
    return thrust, torque


def _bias_factors(dt_s: float, walk: np.ndarray, tau_s: float | None) -> tuple[float, np.ndarray]:
    """(phi, std of the increment) of one step of the bias process (module docstring)."""
    if tau_s is None:
        return 1.0, walk * math.sqrt(dt_s)
    phi = math.exp(-dt_s / tau_s)
    return phi, walk * math.sqrt(0.5 * tau_s * -math.expm1(-2.0 * dt_s / tau_s))


class NoiseSource:
    """The noise of one sensor over a flight, drawn sample after sample from ``rng``: white noise of standard
    deviation ``white_std`` (m,) plus, where ``bias_walk`` (m,) is given, a bias process started at
    ``N(0, bias_std^2)`` (module docstring). ``take(count)`` gives the next ``count`` samples' noise (count, m)."""

    def __init__(self, rng: np.random.Generator, white_std: np.ndarray, *, dt_s: float = 1.0,
                 bias_walk: np.ndarray | None = None, bias_std: np.ndarray | None = None,
                 bias_tau_s: float | None = None):
        self.rng = rng
        self.white_std = np.asarray(white_std, dtype=float)
        self.m = len(self.white_std)
        self.has_bias = bias_walk is not None
        if self.has_bias:
            self.phi, self.step_std = _bias_factors(dt_s, np.asarray(bias_walk, dtype=float), bias_tau_s)
            initial = np.zeros(self.m) if bias_std is None else np.asarray(bias_std, dtype=float)
            self.bias = initial * rng.standard_normal(self.m)

    def take(self, count: int) -> np.ndarray:
        if not self.has_bias:
            return self.white_std * self.rng.standard_normal((count, self.m))
        draws = self.rng.standard_normal((count, 2 * self.m))  # each sample: its white noise, then its bias step
        white = self.white_std * draws[:, : self.m]
        # the bias of each sample, b[0] the one carried in, b[i + 1] = phi b[i] + step xi[i]
        terms = np.concatenate([self.bias[None, :], self.step_std * draws[:, self.m:]])
        if self.phi == 1.0:
            walk = np.cumsum(terms, axis=0)
        else:
            walk = lfilter([1.0], [1.0, -self.phi], terms, axis=0)
        self.bias = walk[-1]
        return white + walk[:-1]


class Sensor:
    """The contract of a sensor, what the loop reads of every one (a plug-in sensor subclasses it; the registry's
    ``from_config(config)`` builds it). Subclasses give

    * ``name`` (str), ``size`` (m, the length of a reading), ``rate_hz``, ``latency_s`` (s), ``dropout_probability``
      (each reading lost independently with this probability, from the stream ``sensor/<name>/dropout``, so that
      the noise draws do not depend on it) and ``outages_s`` (``((start, end), ...)``: every reading sampled in
      ``[start, end)`` is lost);
    * ``R`` (m, m), the covariance of the white part of one reading;
    * ``clean(sample) -> (m,)``, the true value at a ``Sample``, and ``noise_source(rng) -> NoiseSource``, its noise;
    * ``measurement_model(R=None)``, how a filter sees it (an ``estimators.measurement.MeasurementModel``).

    and may declare, by the class attributes below, that it reads MuJoCo's accelerometer and gyro (``needs_imu``),
    the air-relative velocity (``needs_air``), a mean over its sample interval (``averaging``), and that its
    measurement model describes only some components of a reading (``model_rows``). A sensor whose readings can be
    carried to the end of the control step they were taken in is a ``CarriedToStepEnd``."""

    fields: tuple[str, ...] = ()  # what each component of a reading is (recording: /sensor/<name>/<field>)
    needs_imu = False  # it reads MuJoCo's accelerometer and gyro (a forward pass at each of its samples)
    needs_air = False  # it reads the air-relative velocity (the wind at its samples)
    averaging = False  # with needs_imu: each reading the mean over its sample interval, not the instant's value
    model_rows: tuple[int, ...] | None = None  # the components of z its measurement model describes (None: all)
    range: np.ndarray | None = None  # (m,) readings are clipped to [-range, range] per axis

    def sample_steps(self, n_physics: int, physics_step_s: float) -> np.ndarray:
        return sample_steps(self.rate_hz, n_physics, physics_step_s)

    def dropped(self, time_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(k,) bool: which of the readings sampled at ``time_s`` are lost."""
        time_s = np.asarray(time_s, dtype=float)
        lost = np.zeros(len(time_s), dtype=bool)
        if self.dropout_probability > 0:
            lost |= rng.random(len(time_s)) < self.dropout_probability
        for start, end in self.outages_s:
            lost |= (time_s >= start) & (time_s < end)
        return lost

    def undelivered(self, duration_s: float, physics_step_s: float) -> str | None:
        """Why no reading of this sensor can reach the filters within a flight of ``duration_s``, or None when
        one can: every reading dropped, none sampled, the outages covering them all, or the latency longer than
        what is left of the flight after each (a reading is due at ``t + latency_s`` and the flight ends at
        ``duration_s``)."""
        if self.dropout_probability >= 1.0:
            return "dropout_probability = 1: every reading is lost"
        n_physics = int(round(duration_s / physics_step_s))
        t = self.sample_steps(n_physics, physics_step_s) * physics_step_s
        if not len(t):
            return f"at {self.rate_hz:g} Hz it samples nothing within the {duration_s:g} s flight"
        kept = ~self.dropped(t, np.random.default_rng(0)) if self.outages_s else np.ones(len(t), dtype=bool)
        if not kept.any():
            return f"its outages_s cover every reading of the {duration_s:g} s flight"
        if not (t[kept] + self.latency_s <= duration_s * (1 + 1e-9)).any():
            return f"latency_s = {self.latency_s:g}: no reading arrives within the {duration_s:g} s flight"
        return None

    def read(self, sample: Sample, noise: np.ndarray) -> np.ndarray:
        """One reading ``(m,)``: the true value at ``sample`` plus ``noise``, clipped to the range."""
        z = self.clean(sample) + noise
        return z if self.range is None else np.clip(z, -self.range, self.range)


class CarriedToStepEnd:
    """A sensor capability: readings taken inside a control step can be carried to the step's end, where the filter
    stands (``at_step_end``), and say how old the air they saw is there (``seen_age_s``); ``rate_steps`` gives the
    physics steps a reading describes, ``mean_age_s`` how old its physics steps are on average at the step's end.
    The loop carries such readings before fusing them (``EstimatorRun``)."""

    def rate_steps(self, sample_step: int, physics_step_s: float) -> tuple[int, int]:
        raise NotImplementedError

    def seen_age_s(self, sample_s: float, end_s: float) -> float:
        raise NotImplementedError

    def mean_age_s(self, sample_s: float, end_s: float, physics_step_s: float) -> float:
        raise NotImplementedError

    def at_step_end(self, z: np.ndarray, sample_s: np.ndarray, end_s: float, commands: list, params,
                    physics_step_s: float) -> np.ndarray:
        raise NotImplementedError


def _config_value(value, default):
    return default if value is None else value


@SENSORS.register("position")
@dataclass(frozen=True)
class PositionSensor(Sensor):
    """Noisy ``[p_n, h]`` (m): the true position plus white Gaussian noise of ``std_p_n_m`` and ``std_h_m``, at
    ``rate_hz`` (the paper's: every control step, 0.1 m on both axes, no latency). ``std_m`` sets both axes."""

    std_m: float = 0.1
    rate_hz: float = 100.0
    std_h_m: float | None = None  # default std_m
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    outages_s: tuple[tuple[float, float], ...] = ()
    name: str = "position"
    size: int = 2
    fields = ("p_n", "h")

    @classmethod
    def from_config(cls, config) -> "PositionSensor":
        """From the scenario's ``sensors.<name>`` section (``quadsim.config.PositionConfig``; absent: its
        defaults): a standard deviation left out is ``sensors.position_std_m``, a rate left out the control
        rate."""
        s = config.sensors
        section = s.section(cls.name)
        std = _config_value(section.std_p_n_m, s.position_std_m)
        return cls(std_m=std, std_h_m=_config_value(section.std_h_m, std),
                   rate_hz=_config_value(section.rate_hz, 1.0 / config.timing.control_step_s),
                   latency_s=section.latency_s, dropout_probability=section.dropout_probability,
                   outages_s=section.outages_s)

    @property
    def std(self) -> np.ndarray:
        """(2,) standard deviation of ``[p_n, h]``, m."""
        return np.array([self.std_m, _config_value(self.std_h_m, self.std_m)])

    @property
    def R(self) -> np.ndarray:
        """(2, 2) the true noise covariance, m^2."""
        if self.std_h_m is None or self.std_h_m == self.std_m:
            return self.std_m**2 * np.eye(2)
        return np.diag(self.std**2)

    def clean(self, sample: Sample) -> np.ndarray:
        return sample.state[:2]

    def noise_source(self, rng: np.random.Generator) -> NoiseSource:
        # white noise only, ``std * N(0, 1)`` per axis in the order ``[p_n, h]``, one pair per reading: the paper's fix
        return NoiseSource(rng, self.std)

    def measurement_model(self, R: np.ndarray | None = None):
        """``z = [p_n, h]`` with noise covariance ``R`` (default the true one)."""
        return position_measurement(self.R if R is None else R)


@SENSORS.register("gnss")
@dataclass(frozen=True)
class GnssSensor(PositionSensor):
    """A GNSS receiver's position fix, ``[p_n, h]`` (m), as ``position`` with a receiver's rate, noise and delay:
    by default 10 Hz, 0.5 m horizontal and 1 m vertical (standard deviations of the fast, white part of the error
    of a consumer u-blox M8/M9 receiver, whose datasheets give 2.5 m and 1.5 m CEP for the whole, mostly slowly
    varying, error), delivered 0.1 s after the instant it describes."""

    std_m: float = 0.5
    rate_hz: float = 10.0
    std_h_m: float | None = 1.0
    latency_s: float = 0.1
    name: str = "gnss"


@SENSORS.register("barometer")
@dataclass(frozen=True)
class BarometerSensor(Sensor):
    """Barometric altitude ``[h]`` (m): the true altitude plus a drifting bias, white noise, and an optional error
    from the dynamic pressure of the air flowing past the static port, ``dynamic_pressure_m_per_mps2 |v_air|^2``
    (``v_air`` the vehicle's velocity through the air: the gusts' part of it is what the filters do not know)."""

    rate_hz: float = 50.0
    std_m: float = 0.1
    bias_walk_m_per_rts: float = 0.02  # m/sqrt(s): the bias wanders about 0.5 m over 10 minutes
    bias_std_m: float = 0.0  # of the bias at the start
    bias_time_constant_s: float | None = None  # None: a random walk; else first-order Gauss-Markov
    dynamic_pressure_m_per_mps2: float = 0.0
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    outages_s: tuple[tuple[float, float], ...] = ()
    name: str = "barometer"
    size: int = 1
    fields = ("h",)

    @property
    def needs_air(self) -> bool:
        return self.dynamic_pressure_m_per_mps2 != 0.0

    @classmethod
    def from_config(cls, config) -> "BarometerSensor":
        c = config.sensors.section("barometer")
        return cls(rate_hz=c.rate_hz, std_m=c.std_m, bias_walk_m_per_rts=c.bias_walk_m_per_rts,
                   bias_std_m=c.bias_std_m, bias_time_constant_s=c.bias_time_constant_s,
                   dynamic_pressure_m_per_mps2=c.dynamic_pressure_m_per_mps2, latency_s=c.latency_s,
                   dropout_probability=c.dropout_probability, outages_s=c.outages_s)

    @property
    def R(self) -> np.ndarray:
        """(1, 1) the white noise's variance, m^2 (the bias is not in it)."""
        return np.array([[self.std_m**2]])

    def clean(self, sample: Sample) -> np.ndarray:
        h = sample.state[1]
        if self.dynamic_pressure_m_per_mps2:
            vx, vz = sample.air_velocity
            h = h + self.dynamic_pressure_m_per_mps2 * (vx * vx + vz * vz)
        return np.array([h])

    def noise_source(self, rng: np.random.Generator) -> NoiseSource:
        return NoiseSource(rng, [self.std_m], dt_s=1.0 / self.rate_hz, bias_walk=[self.bias_walk_m_per_rts],
                           bias_std=[self.bias_std_m], bias_tau_s=self.bias_time_constant_s)

    def measurement_model(self, R: np.ndarray | None = None):
        """``z = [h + b_baro]`` with noise covariance ``R`` (default the white part's): a filter that carries a
        state ``b_baro`` (the strapdown and the wind filters) estimates the drifting bias; the others see ``h``
        alone. The dynamic-pressure error is a mismatch no filter models."""
        return LinearMeasurement("barometer", [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]], self.R if R is None else R,
                                 bias_state="b_baro")


@SENSORS.register("imu")
@dataclass(frozen=True)
class ImuSensor(Sensor, CarriedToStepEnd):
    """The planar IMU: ``[f_x, f_z, q]``, the specific force along body x and body z (m/s^2, the paper's body frame,
    z **down**: level hover reads ``f_z = -g``) from MuJoCo's accelerometer, and the pitch rate (rad/s, nose-up
    positive) from its gyro, both at the centre of mass (``TruthWorld.imu``). The accelerometer feels the thrust
    and the wind's drag, as a real one does, never gravity.

    Each axis has white noise of a density, a bias random walk (or Gauss-Markov, with ``bias_time_constant_s``)
    and clipping to the device's range. Defaults: TDK InvenSense ICM-42688-P datasheet (DS-000347), low-noise
    mode: accelerometer noise 70 ug/sqrt(Hz) (6.87e-4 m/s^2/sqrt(Hz)), gyro noise 2.8 mdps/sqrt(Hz)
    (4.89e-5 rad/s/sqrt(Hz)), ranges +-16 g and +-2000 dps. The datasheet gives no bias random walk; the defaults
    (1e-4 m/s^3/sqrt(Hz), 1e-5 rad/s^2/sqrt(Hz): about 0.8 mm/s^2 and 0.004 deg/s of drift over a minute) are of
    the order that consumer MEMS IMUs show in an Allan deviation.

    ``measurement_model`` is the gyro's only (``z[2] = q``, rows ``model_rows``): the specific force depends on the
    thrust and the drag, not on the 6-state vehicle alone, so no measurement model of the state describes it; a
    filter that uses it takes it as the input of its prediction (strapdown) or models the forces itself.
    """

    rate_hz: float = 250.0
    accel_noise_mps2_per_rthz: float = 6.87e-4
    gyro_noise_rps_per_rthz: float = 4.89e-5
    accel_bias_walk_mps3_per_rthz: float = 1e-4
    gyro_bias_walk_rps2_per_rthz: float = 1e-5
    accel_bias_std_mps2: float = 0.0  # of the bias at the start
    gyro_bias_std_rps: float = 0.0
    bias_time_constant_s: float | None = None  # None: random walks; else first-order Gauss-Markov
    #: each reading the mean over its sample interval (an IMU's anti-aliasing filter and delta-velocity
    #: integration), else the instantaneous value at the sample (a point sample, which aliases the gusts' drag)
    averaging: bool = True
    accel_range_mps2: float | None = 156.9  # +-16 g; None: no clipping
    gyro_range_rps: float | None = 34.9  # +-2000 deg/s
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    outages_s: tuple[tuple[float, float], ...] = ()
    name: str = "imu"
    size: int = 3
    fields = ("f_x", "f_z", "q")
    needs_imu = True
    #: the rows of z that ``measurement_model`` describes (the gyro's q)
    model_rows = (2,)

    @classmethod
    def from_config(cls, config) -> "ImuSensor":
        c = config.sensors.section("imu")
        return cls(**{f: getattr(c, f) for f in ("rate_hz", "accel_noise_mps2_per_rthz", "gyro_noise_rps_per_rthz",
                                                 "accel_bias_walk_mps3_per_rthz", "gyro_bias_walk_rps2_per_rthz",
                                                 "accel_bias_std_mps2", "gyro_bias_std_rps", "bias_time_constant_s",
                                                 "accel_range_mps2", "gyro_range_rps", "latency_s", "averaging",
                                                 "dropout_probability", "outages_s")})

    @property
    def white_std(self) -> np.ndarray:
        """(3,) standard deviation of one sample's white noise: density times sqrt(rate)."""
        root = math.sqrt(self.rate_hz)
        a, g = self.accel_noise_mps2_per_rthz * root, self.gyro_noise_rps_per_rthz * root
        return np.array([a, a, g])

    @property
    def R(self) -> np.ndarray:
        """(3, 3) the white noise's covariance of ``[f_x, f_z, q]`` ((m/s^2)^2, (rad/s)^2; the biases are not in
        it)."""
        return np.diag(self.white_std**2)

    @property
    def range(self) -> np.ndarray | None:
        if self.accel_range_mps2 is None and self.gyro_range_rps is None:
            return None
        a = math.inf if self.accel_range_mps2 is None else self.accel_range_mps2
        g = math.inf if self.gyro_range_rps is None else self.gyro_range_rps
        return np.array([a, a, g])

    def clean(self, sample: Sample) -> np.ndarray:
        return sample.imu

    def noise_source(self, rng: np.random.Generator) -> NoiseSource:
        a, g = self.accel_bias_walk_mps3_per_rthz, self.gyro_bias_walk_rps2_per_rthz
        return NoiseSource(rng, self.white_std, dt_s=1.0 / self.rate_hz, bias_walk=[a, a, g],
                           bias_std=[self.accel_bias_std_mps2, self.accel_bias_std_mps2, self.gyro_bias_std_rps],
                           bias_tau_s=self.bias_time_constant_s)

    def rate_steps(self, sample_step: int, physics_step_s: float) -> tuple[int, int]:
        """``(first, stop)``: the physics steps ``first .. stop - 1`` whose true pitch rate (at each step's start)
        went into the reading sampled at physics step ``sample_step``: those since the previous sample, whose mean an
        averaging reading is (``TruthWorld.imu_mean``); for a point sample ``(sample_step, sample_step + 1)``, the
        sample's own instant."""
        if not self.averaging:
            return sample_step, sample_step + 1
        period = 1.0 / (self.rate_hz * physics_step_s)  # in physics steps, as ``sample_steps``
        i = int(round(sample_step / period))
        first = int(np.rint((i - 1) * period)) if i > 1 else 0
        return first, max(sample_step, first + 1)

    def seen_age_s(self, sample_s: float, end_s: float) -> float:
        """How long before ``end_s`` the reading sampled at ``sample_s`` saw the air, in effect: ``end_s -
        sample_s``, plus a third of the sample interval for an averaging reading (a mean over an interval misses
        the value at the interval's end as a sample a third of the interval earlier does, for a change that grows
        like a random walk's)."""
        return (end_s - sample_s) + (1.0 / (3.0 * self.rate_hz) if self.averaging else 0.0)

    def mean_age_s(self, sample_s: float, end_s: float, physics_step_s: float) -> float:
        """How long before ``end_s`` the physics steps that went into the reading sampled at ``sample_s``
        (``rate_steps``) were, on average: the age at which a reading sees what changes smoothly over its interval
        (a lag's gap, a steady moment), where ``seen_age_s`` is that of a random walk's change."""
        first, stop = self.rate_steps(round(sample_s / physics_step_s), physics_step_s)
        return end_s - 0.5 * (first + stop - 1) * physics_step_s

    def at_step_end(self, z: np.ndarray, sample_s: np.ndarray, end_s: float, commands: list, params,
                    physics_step_s: float) -> np.ndarray:
        """The readings ``z`` (k, 3) sampled at ``sample_s`` (k,) as a filter standing at ``end_s``, the end of the
        control step they were taken in, sees them: ``[f_x, f_z + F / m, q(end)]``. The pitch rate is carried from
        the times each describes (``rate_steps``) to ``end_s`` under the commanded torques, ``q(end) = q(t) +
        int_t^end tau / I_yy`` (the model's pitch equation: the drag acts at the centre of mass); the specific force
        loses the commanded thrust's part (the thrust along body -z, averaged as the reading averaged it), which
        leaves the drag's ``R^T drag / m``, what a filter that carries the wind explains. ``commands``:
        ``(start_s, [F, tau])`` of the control steps, oldest first, the last one's ending at ``end_s``; the oldest
        also holds before its start. ``params``: the vehicle's ``mass_kg`` and ``pitch_inertia_kgm2``
        (``estimators.model.QuadrotorParams``)."""
        h = physics_step_s
        end = int(round(end_s / h))
        # everything on the physics grid, relative to the step's end: the weights repeat from step to step
        spans = tuple((a - end, b - end)
                      for a, b in (self.rate_steps(int(round(t / h)), h) for t in np.atleast_1d(sample_s)))
        starts = tuple(int(round(s / h)) - end for s, _ in commands)
        thrust_weights, torque_steps = _end_weights(spans, starts, self.averaging)
        command = np.array([c for _, c in commands], dtype=float)
        out = np.array(z, dtype=float).reshape(-1, 3)
        out[:, 1] += thrust_weights @ command[:, 0] / params.mass_kg
        out[:, 2] += torque_steps @ command[:, 1] * (h / params.pitch_inertia_kgm2)
        return out

    def measurement_model(self, R: np.ndarray | None = None):
        """The gyro: ``z[2] = q`` with noise variance ``R`` (1, 1) (default the white part's). The accelerometer
        has none (class docstring)."""
        return LinearMeasurement("gyro", [[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]], self.R[2:, 2:] if R is None else R)


def sensors_of(config) -> list[Sensor]:
    """The sensors of scenario ``config``, built by their registry entries (the paper's: the position fix at every
    control step); a ConfigError naming ``sensors.names`` for an entry that does not build a ``Sensor``."""
    built = [SENSORS[name].from_config(config) for name in config.sensors.names]
    for name, sensor in zip(config.sensors.names, built):
        if not isinstance(sensor, Sensor):
            raise ConfigError("sensors.names", name, f"builds a {type(sensor).__name__}, not a "
                              "quadsim.world.sensors.Sensor (the contract every sensor keeps)", config.source)
    return built


def silent_sensors(config, duration_s: float) -> dict[str, str]:
    """{sensor: why} for each sensor of scenario ``config`` that delivers no reading in ``duration_s``
    (``Sensor.undelivered``). Such a scenario runs: what needs the readings (that sensor's NIS, the measurement
    RMSE when it is the position fix) is null in the metrics."""
    reasons = {s.name: s.undelivered(duration_s, config.timing.physics_step_s) for s in sensors_of(config)}
    return {name: why for name, why in reasons.items() if why is not None}


def warn_silent_sensors(prog: str, config, duration_s: float) -> None:
    """One warning line on stderr per sensor of ``silent_sensors``."""
    for name, why in silent_sensors(config, duration_s).items():
        print(f"{prog}: warning: sensor {name} of {config.name} delivers no reading ({why}); its metrics are null",
              file=sys.stderr)
