"""Scenario configuration: frozen dataclasses read from YAML.

Every key a file may hold is a dataclass field below, with its unit in its name. Unknown keys, repeated keys, wrong
types, non-finite numbers and values outside the physical ranges of :data:`BOUNDS` raise :class:`ConfigError`, whose
one-line message names the file, the line where known, the key and the value, so a typo never runs silently with a
default. The commands turn a ConfigError into that line on stderr and exit status 2.

Files are read by :func:`load_yaml`: UTF-8 text of at most 1 MiB, one YAML mapping, without anchors, aliases or
merge keys (a configuration never needs them, and nested aliases expand exponentially). Numbers may be written in
any usual form (``1e-6``, ``1.0e3``, ``1E+3``, ``-2.5E-2``, ``.5``): all are floats, and integers stay integers.
"""

from __future__ import annotations

import dataclasses
import math
import re
import reprlib
import stat
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, NamedTuple

import yaml

from estimators import FilterParams
from estimators.wind import SETTINGS, WindModel
ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "configs"
MODEL_PATH = ROOT / "models" / "planar_quadrotor.xml"

_NO_VALUE = object()  # a ConfigError about a file or a line rather than a value
_MAX_VALUE_CHARS = 60


def _make_repr() -> reprlib.Repr:
    short = reprlib.Repr()
    short.maxlevel, short.maxstring, short.maxother, short.maxlong = 2, 40, 40, 40
    short.maxlist = short.maxtuple = short.maxdict = short.maxset = short.maxfrozenset = short.maxdeque = 4
    return short


_REPR = _make_repr()


def short_repr(value: Any) -> str:
    """``repr(value)`` cut to about 60 characters, in time and memory bounded whatever ``value`` holds."""
    text = _REPR.repr(value)
    return text if len(text) <= _MAX_VALUE_CHARS else text[: _MAX_VALUE_CHARS - 3] + "..."


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class ConfigError(ValueError):
    """A configuration value that cannot be used; ``str()`` is one line naming file, line, key and value.

    ``key`` is the dotted key (``vehicle.mass_kg``, ``q[2]``) or None for an error about the whole file, ``value``
    the offending value, ``reason`` what is wrong, ``source`` the file and ``line`` its 1-based line, when known.
    The message shows at most about 60 characters of the value.
    """

    def __init__(self, key: str | None, value: Any, reason: str, source: str | None = None,
                 line: int | None = None):
        self.key, self.value, self.reason, self.source, self.line = key, value, reason, source, line
        where = ""
        if source:
            where = f"{source}, line {line}: " if line else f"{source}: "
        what = ""
        if key is not None:
            what = key if key.isprintable() and len(key) <= 2 * _MAX_VALUE_CHARS else short_repr(key)
            what += ": " if value is _NO_VALUE else f" = {short_repr(value)}: "
        super().__init__(f"{where}{what}{_one_line(reason)}")

    def within(self, prefix: str = "", source: str | None = None, line: int | None = None) -> "ConfigError":
        key = f"{prefix}.{self.key}" if prefix and self.key is not None else self.key
        return ConfigError(key, self.value, self.reason, source or self.source, self.line or line)


def require(ok: bool, key: str, value: Any, reason: str) -> None:
    if not ok:
        raise ConfigError(key, value, reason)


def _positive(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        require(value > 0 and math.isfinite(value), name, value, "must be a positive finite number")


def _non_negative(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        require(value >= 0 and math.isfinite(value), name, value, "must be a non-negative finite number")


# --- physical ranges ----------------------------------------------------------------------------------------------


class Bound(NamedTuple):
    """``low <= value <= high`` (``low < value`` when ``low_open``), in ``unit``; ``why`` says where it comes from."""

    low: float
    high: float
    unit: str
    why: str
    low_open: bool = False

    def holds(self, value: float) -> bool:
        return (value > self.low if self.low_open else value >= self.low) and value <= self.high

    def describe(self) -> str:
        low = f"above {self.low:g}" if self.low_open else f"at least {self.low:g}"
        return f"must be {low} and at most {self.high:g} {self.unit} ({self.why})"


#: What a small quadrotor, the air it flies in and a sensible simulation of it can be. A value outside is a typo or
#: a unit slip (grams for kilograms), not a scenario; a vehicle that merely cannot hover (a weak thrust limit) is a
#: scenario, and its crash is the result.
BOUNDS: dict[str, Bound] = {
    "vehicle.mass_kg": Bound(0.01, 50.0, "kg", "a 10 g nano quadrotor to twice the 25 kg small-UAS limit"),
    "vehicle.pitch_inertia_kgm2": Bound(1e-6, 10.0, "kg m^2", "below a 27 g Crazyflie's 1.4e-5 to past a 25 kg "
                                        "heavy-lift frame's ~2"),
    "vehicle.gravity_mps2": Bound(1.0, 25.0, "m/s^2", "Titan's 1.35 to Jupiter's 24.8; Earth's is 9.78-9.83"),
    "vehicle.arm_length_m": Bound(0.01, 2.0, "m", "a 1 cm nano frame to a 4 m heavy-lift span"),
    "vehicle.max_rotor_thrust_n": Bound(0.0, 1000.0, "N", "per rotor; 100 kgf is beyond any small-UAS rotor",
                                        low_open=True),
    "vehicle.motor_time_constant_s": Bound(0.0, 1.0, "s", "0 is off; ten times a large, slow motor's 0.1 s"),
    "timing.physics_step_s": Bound(1e-6, 0.01, "s", "1 us, below which RK4 only adds rounding, to 10 ms, above "
                                   "which it no longer resolves the attitude loop and the rotor lag"),
    "timing.control_step_s": Bound(1e-5, 1.0, "s", "a 100 kHz loop to a 1 Hz position fix"),
    "timing.duration_s": Bound(0.0, 86400.0, "s", "up to a day; a battery lasts under an hour", low_open=True),
    "wind.air_density_kgpm3": Bound(0.01, 10.0, "kg/m^3", "below Mars's 0.02 (where Ingenuity flew) to eight times "
                                    "sea level's 1.225, past Titan's 5.4"),
    "wind.cda_x_m2": Bound(0.0, 5.0, "m^2", "drag coefficient times area; a 2 m frame flat-on is about 4.8"),
    "wind.cda_z_m2": Bound(0.0, 5.0, "m^2", "drag coefficient times area; a 2 m frame flat-on is about 4.8"),
    "wind.w20_mps": Bound(0.0, 120.0, "m/s", "as the mean wind: beyond the 113 m/s record surface gust, "
                          "MIL-F-8785C's low-altitude model and the quadratic drag describe no real air"),
    "wind.mean_wind_mps": Bound(-120.0, 120.0, "m/s", "beyond the 113 m/s record surface gust"),
    # the other wind speeds and lengths a scenario can give, bounded as W20 and the low-altitude model bound theirs
    "wind.altitude_m": Bound(1.0, 304.8, "m", "the vehicle's own size above ground to MIL-F-8785C's low-altitude "
                             "1000 ft"),
    "wind.airspeed_mps": Bound(0.1, 120.0, "m/s", "V, a frozen field passing at walking pace up to the W20 bound"),
    "wind.sigma_u_mps": Bound(0.0, 120.0, "m/s", "as W20: beyond the 113 m/s record surface gust"),
    "wind.sigma_w_mps": Bound(0.0, 120.0, "m/s", "as W20: beyond the 113 m/s record surface gust"),
    "wind.length_u_m": Bound(1.0, 1000.0, "m", "as altitude_m (L_w = h at low altitude) to past MIL-F-8785C's "
                             "533 m at altitude"),
    "wind.length_w_m": Bound(1.0, 1000.0, "m", "as altitude_m (L_w = h at low altitude) to past MIL-F-8785C's "
                             "533 m at altitude"),
    "initial_state.u": Bound(-120.0, 120.0, "m/s", "as the wind: faster than any quadrotor flies"),
    "initial_state.w": Bound(-120.0, 120.0, "m/s", "as the wind: faster than any quadrotor flies"),
    "initial_state.q": Bound(-100.0, 100.0, "rad/s", "16 turns a second, past a racing quadrotor's flips"),
    "wind.cop_offset_m": Bound(-2.0, 2.0, "m", "within the largest frame"),
    "sensors.position_std_m": Bound(1e-4, 100.0, "m", "0.1 mm motion capture to a 100 m degraded GPS fix"),
}
#: The same ranges for every position fix (``sensors.position``, ``sensors.gnss``).
_FIX_BOUNDS = {
    "rate_hz": Bound(1e-5, 1e6, "Hz", "fewer than one reading in the longest flight, a day, to the physics rate"),
    "std_p_n_m": Bound(1e-4, 100.0, "m", "0.1 mm motion capture to a 100 m degraded GPS fix"),
    "std_h_m": Bound(1e-4, 100.0, "m", "0.1 mm motion capture to a 100 m degraded GPS fix"),
    "latency_s": Bound(0.0, 10.0, "s", "0 to ten times a slow receiver's 1 s"),
    "dropout_probability": Bound(0.0, 1.0, "", "1 loses every reading: accepted, with a warning, and what needs "
                                 "the readings is null in the metrics"),
}
#: The ranges of the sensors' own sections (``sensors.<sensor>.<key>``), checked as :data:`BOUNDS` are.
SENSOR_BOUNDS: dict[str, Bound] = {f"sensors.{section}.{key}": bound for section in ("position", "gnss")
                                   for key, bound in _FIX_BOUNDS.items()}
SENSOR_BOUNDS.update({
    "sensors.barometer.rate_hz": _FIX_BOUNDS["rate_hz"],
    "sensors.barometer.std_m": Bound(1e-4, 100.0, "m", "a laboratory barometer's 0.1 mm to a broken one's 100 m"),
    "sensors.barometer.bias_walk_m_per_rts": Bound(0.0, 10.0, "m/sqrt(s)", "0 is a fixed bias; 10 drifts 250 m an "
                                                   "hour"),
    "sensors.barometer.bias_std_m": Bound(0.0, 1000.0, "m", "the spread of the starting bias"),
    "sensors.barometer.bias_time_constant_s": Bound(0.0, 1e6, "s", "the bias's correlation time", low_open=True),
    "sensors.barometer.dynamic_pressure_m_per_mps2": Bound(-1.0, 1.0, "m/(m/s)^2", "1 reads 100 m off at 10 m/s"),
    "sensors.barometer.latency_s": _FIX_BOUNDS["latency_s"],
    "sensors.barometer.dropout_probability": _FIX_BOUNDS["dropout_probability"],
    "sensors.imu.rate_hz": _FIX_BOUNDS["rate_hz"],
    "sensors.imu.accel_noise_mps2_per_rthz": Bound(0.0, 1.0, "m/s^2/sqrt(Hz)", "above 0; 100 times a poor MEMS "
                                                   "accelerometer's", low_open=True),
    "sensors.imu.gyro_noise_rps_per_rthz": Bound(0.0, 0.1, "rad/s/sqrt(Hz)", "above 0; 100 times a poor MEMS "
                                                 "gyro's", low_open=True),
    "sensors.imu.accel_bias_walk_mps3_per_rthz": Bound(0.0, 1.0, "m/s^3/sqrt(Hz)", "0 is a fixed bias"),
    "sensors.imu.gyro_bias_walk_rps2_per_rthz": Bound(0.0, 0.1, "rad/s^2/sqrt(Hz)", "0 is a fixed bias"),
    "sensors.imu.accel_bias_std_mps2": Bound(0.0, 10.0, "m/s^2", "up to 1 g of starting bias"),
    "sensors.imu.gyro_bias_std_rps": Bound(0.0, 1.0, "rad/s", "up to 57 deg/s of starting bias"),
    "sensors.imu.bias_time_constant_s": Bound(0.0, 1e6, "s", "the biases' correlation time", low_open=True),
    "sensors.imu.accel_range_mps2": Bound(1.0, 2000.0, "m/s^2", "0.1 g to 200 g full scale"),
    "sensors.imu.gyro_range_rps": Bound(0.1, 100.0, "rad/s", "6 to 5700 deg/s full scale"),
    "sensors.imu.latency_s": _FIX_BOUNDS["latency_s"],
    "sensors.imu.dropout_probability": _FIX_BOUNDS["dropout_probability"],
})


def _check_bounds(obj: Any, section: str) -> None:
    for key, bound in (SENSOR_BOUNDS if section.startswith("sensors.") else BOUNDS).items():
        head, _, name = key.rpartition(".")
        if head == section:
            value = getattr(obj, name)
            require(value is None or bound.holds(value), name, value, bound.describe())


@dataclass(frozen=True)
class VehicleConfig:
    """The vehicle MuJoCo simulates (the paper's values, Sec. III-A).

    Checked ranges (:data:`BOUNDS`): mass 0.01 to 50 kg; gravity 1 to 25 m/s^2; arm length 0.01 to 2 m; rotor
    thrust limit above 0 and at most 1000 N (one too weak to hover is allowed: the vehicle falls); motor time
    constant 0 to 1 s; pitch inertia 1e-06 to 10 kg m^2 (the MJCF's roll and yaw inertias are scaled with it, so
    MuJoCo's triangle inequality on the principal inertias holds for every pitch inertia in range).
    """

    mass_kg: float = 1.5
    pitch_inertia_kgm2: float = 0.057
    gravity_mps2: float = 9.81
    arm_length_m: float = 0.2  # rotor distance from the centre of mass
    max_rotor_thrust_n: float = 15.0  # each rotor; thrust is clipped to [0, max]
    motor_time_constant_s: float = 0.0  # first-order rotor lag; 0 = off (a model-mismatch knob)

    def __post_init__(self):
        _check_bounds(self, "vehicle")


def compute_substeps(control_step_s: float, physics_step_s: float) -> int:
    """Physics steps per control step; ValueError unless the ratio is a whole number (as dm_control's
    ``compute_n_steps``). The one place this is decided: the config checks it, the truth world steps by it."""
    ratio = control_step_s / physics_step_s
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"control step {control_step_s} s is not an integer multiple of the physics step "
                         f"{physics_step_s} s")
    return n


@dataclass(frozen=True)
class TimingConfig:
    """Physics step (MuJoCo RK4) and control/filter step; the second must be an integer multiple of the first.

    Checked ranges (:data:`BOUNDS`): physics step 1e-06 to 0.01 s; control step 1e-05 to 1 s; duration above 0
    and at most 86400 s.
    """

    physics_step_s: float = 0.001
    control_step_s: float = 0.01
    duration_s: float = 60.0

    def __post_init__(self):
        _check_bounds(self, "timing")
        try:
            compute_substeps(self.control_step_s, self.physics_step_s)
        except ValueError:
            raise ConfigError("control_step_s", self.control_step_s,
                              f"must be an integer multiple of physics_step_s = {self.physics_step_s}") from None
        self.check_duration(self.duration_s, "duration_s")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return compute_substeps(self.control_step_s, self.physics_step_s)

    def n_control_steps(self, duration_s: float | None = None) -> int:
        return int(round((self.duration_s if duration_s is None else duration_s) / self.control_step_s))

    def check_duration(self, duration_s: float, key: str = "--duration", source: str | None = None) -> int:
        """The control steps in ``duration_s``; a ConfigError naming ``key`` unless it is a whole number of them
        (at least one). One rule whatever the size: a duration is refused rather than rounded, so that no run
        silently simulates a time other than the one asked for."""
        ratio = duration_s / self.control_step_s
        n = int(round(ratio))
        if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
            near = max(n, 1) * self.control_step_s
            raise ConfigError(key, duration_s, f"must be a whole number of control steps of {self.control_step_s:g} s "
                              f"(timing.control_step_s; e.g. {near:.10g} s)", source)
        return n


@dataclass(frozen=True)
class InitialState:
    """Initial state in the paper's coordinates (m, m, m/s, m/s, rad, rad/s); w is positive down. All finite.

    Checked ranges (:data:`BOUNDS`): u and w -120 to 120 m/s; q -100 to 100 rad/s.
    """

    p_n: float = 0.0
    h: float = 10.0
    u: float = 0.0
    w: float = 0.0
    theta: float = 0.0
    q: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            require(math.isfinite(value), f.name, value, "must be a finite number")
        _check_bounds(self, "initial_state")

    def as_array(self):
        import numpy as np

        return np.array([self.p_n, self.h, self.u, self.w, self.theta, self.q])



_DIRECT_TURBULENCE = ("sigma_u_mps", "sigma_w_mps", "length_u_m", "length_w_m")


@dataclass(frozen=True)
class WindConfig:
    """Turbulence and how it pushes the vehicle (quadratic drag of the air speed, optionally a pitching moment;
    ``quadsim.world.aero``).

    ``model`` names a gust model of ``quadsim.registry.GUST_MODELS``; ``quadsim.wind.gust_model`` builds it.
    Parameters come from ``altitude_m`` and ``w20_mps`` (MIL-F-8785C low altitude) unless all four of
    ``sigma_u_mps, sigma_w_mps, length_u_m, length_w_m`` are given. ``airspeed_mps`` (V, the speed at which the
    frozen field passes) defaults to W20.

    Checked ranges (:data:`BOUNDS`): W20 0 to 120 m/s; air density 0.01 to 10 kg/m^3; each drag area 0 to 5 m^2;
    mean wind -120 to 120 m/s; centre-of-pressure offset -2 to 2 m; altitude_m 1 to 304.8 m; V 0.1 to 120 m/s (W20
    too when V defaults to it); each sigma 0 to 120 m/s; each length 1 to 1000 m.
    """

    model: str = "none"
    altitude_m: float = 10.0
    w20_mps: float = 0.0
    airspeed_mps: float | None = None
    sigma_u_mps: float | None = None
    sigma_w_mps: float | None = None
    length_u_m: float | None = None
    length_w_m: float | None = None
    paper_zeta: float = 0.7071067811865476  # damping of the paper's second-order form
    air_density_kgpm3: float = 1.225
    cda_x_m2: float = 0.05
    cda_z_m2: float = 0.1
    mean_wind_mps: float = 0.0  # along +p_n; 0 in the paper's scenario, which applies only the gusts
    cop_offset_m: float = 0.0  # centre of pressure above the centre of mass along body z: adds a pitching moment

    def __post_init__(self):
        _check_bounds(self, "wind")
        if self.model != "none" and self.airspeed_mps is None and self.w20_mps > 0:  # V defaults to W20: bound it so
            require(BOUNDS["wind.airspeed_mps"].holds(self.w20_mps), "w20_mps", self.w20_mps, "is also V (airspeed_mps "
                    f"defaults to it), which {BOUNDS['wind.airspeed_mps'].describe()}; give airspeed_mps")
        _positive(self, "air_density_kgpm3")
        _non_negative(self, "cda_x_m2", "cda_z_m2")
        require(math.isfinite(self.mean_wind_mps), "mean_wind_mps", self.mean_wind_mps, "must be finite")
        require(math.isfinite(self.cop_offset_m), "cop_offset_m", self.cop_offset_m, "must be finite")
        given = [getattr(self, k) is not None for k in _DIRECT_TURBULENCE]
        require(all(given) or not any(given), "sigma_u_mps", self.sigma_u_mps,
                 f"give all of {', '.join(_DIRECT_TURBULENCE)} or none of them")


def _check_outages(obj: Any) -> None:
    for i, interval in enumerate(obj.outages_s):
        require(len(interval) == 2 and 0 <= interval[0] < interval[1], f"outages_s[{i}]", list(interval),
                "must be [start_s, end_s] with 0 <= start_s < end_s")


@dataclass(frozen=True)
class PositionConfig:
    """``sensors.position``: the paper's position fix ``[p_n, h]``, generalised. Left out: ``rate_hz`` is the
    control rate (one fix per control step, as the paper's), the standard deviations ``sensors.position_std_m``.

    Readings describe the vehicle at their sample time and reach the filters ``latency_s`` later; each is lost
    with ``dropout_probability`` (independently), and every one sampled in an interval of ``outages_s``
    (``[[start_s, end_s], ...]``) is lost. Checked ranges (:data:`SENSOR_BOUNDS`): rate 1e-5 Hz to the physics
    rate; standard deviations 0.0001 to 100 m; latency 0 to 10 s; dropout probability 0 to 1.
    """

    SECTION = "position"
    rate_hz: float | None = None
    std_p_n_m: float | None = None
    std_h_m: float | None = None
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    outages_s: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self):
        _check_bounds(self, f"sensors.{self.SECTION}")
        _check_outages(self)


@dataclass(frozen=True)
class GnssConfig(PositionConfig):
    """``sensors.gnss``: a GNSS receiver's position fix (``quadsim.world.sensors.GnssSensor``), the keys of
    ``sensors.position`` with a consumer u-blox M8/M9 receiver's figures as defaults: 10 Hz, 0.5 m horizontal and
    1 m vertical (the fast, white part of its error; its datasheets give 2.5 m and 1.5 m CEP for the whole error,
    mostly slowly varying), delivered 0.1 s after the instant it describes."""

    SECTION = "gnss"
    rate_hz: float | None = 10.0
    std_p_n_m: float | None = 0.5
    std_h_m: float | None = 1.0
    latency_s: float = 0.1


@dataclass(frozen=True)
class BarometerConfig:
    """``sensors.barometer``: altitude ``h`` plus white noise of ``std_m``, a bias that starts at
    ``N(0, bias_std_m^2)`` and drifts as a random walk of ``bias_walk_m_per_rts`` (m per root second; with
    ``bias_time_constant_s``, first-order Gauss-Markov), and an error ``dynamic_pressure_m_per_mps2 |v_air|^2`` from
    the dynamic pressure of the air past the static port (a model-mismatch knob, 0 by default). The white noise and
    drift are of the order a small drone's barometer (an MS5611 or a BMP388 behind foam) shows in flight; latency and
    dropouts as ``sensors.position``. Checked ranges (:data:`SENSOR_BOUNDS`): std 0.0001 to 100 m; bias walk 0 to
    10 m/sqrt(s); starting bias std 0 to 1000 m; time constant above 0, at most 1e+06 s; dynamic-pressure
    coefficient -1 to 1 m/(m/s)^2."""

    SECTION = "barometer"
    rate_hz: float = 50.0
    std_m: float = 0.1
    bias_walk_m_per_rts: float = 0.02  # about 0.5 m of drift over 10 minutes
    bias_std_m: float = 0.0
    bias_time_constant_s: float | None = None
    dynamic_pressure_m_per_mps2: float = 0.0
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    outages_s: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self):
        _check_bounds(self, f"sensors.{self.SECTION}")
        _check_outages(self)


@dataclass(frozen=True)
class ImuConfig:
    """``sensors.imu``: the planar IMU, ``[f_x, f_z, q]`` (body-frame specific force with z down, m/s^2, and pitch
    rate, rad/s) from MuJoCo's accelerometer and gyro at the centre of mass (``quadsim.world.sensors.ImuSensor``).

    Defaults from the TDK InvenSense ICM-42688-P datasheet (DS-000347), low-noise mode: accelerometer noise
    70 ug/sqrt(Hz) = 6.87e-4 m/s^2/sqrt(Hz), gyro noise 2.8 mdps/sqrt(Hz) = 4.89e-5 rad/s/sqrt(Hz), full scale
    +-16 g = 156.9 m/s^2 and +-2000 dps = 34.9 rad/s (readings are clipped there; null: no clipping). The datasheet
    gives no bias random walk: 1e-4 m/s^3/sqrt(Hz) and 1e-5 rad/s^2/sqrt(Hz) are of the order consumer MEMS IMUs show
    in an Allan deviation. ``averaging`` (default true): each reading is the mean over its sample interval, what the
    device's anti-aliasing filter and a flight stack's delta-velocity integration give; false, the value at the
    sample instant, which aliases the gusts' drag (at Category 5 the mean of a control step's point samples misses
    the step's mean specific force by 0.17 and 0.33 m/s^2 RMS along x and z). Biases start at ``N(0, std^2)`` (0: calibrated at the start) and drift as random walks
    (with ``bias_time_constant_s``, first-order Gauss-Markov). Latency and dropouts as ``sensors.position``.
    Checked ranges (:data:`SENSOR_BOUNDS`): noise densities above 0 and at most 1 m/s^2/sqrt(Hz) and
    0.1 rad/s/sqrt(Hz); bias walks 0 to 1 m/s^3/sqrt(Hz) and 0 to 0.1 rad/s^2/sqrt(Hz); starting biases' std 0 to
    10 m/s^2 and 0 to 1 rad/s; time constant above 0, at most 1e+06 s; ranges 1 to 2000 m/s^2 and 0.1 to
    100 rad/s.
    """

    SECTION = "imu"
    rate_hz: float = 250.0
    accel_noise_mps2_per_rthz: float = 6.87e-4  # ICM-42688-P: 70 ug/sqrt(Hz)
    gyro_noise_rps_per_rthz: float = 4.89e-5  # ICM-42688-P: 2.8 mdps/sqrt(Hz)
    accel_bias_walk_mps3_per_rthz: float = 1e-4
    gyro_bias_walk_rps2_per_rthz: float = 1e-5
    accel_bias_std_mps2: float = 0.0
    gyro_bias_std_rps: float = 0.0
    bias_time_constant_s: float | None = None
    accel_range_mps2: float | None = 156.9  # ICM-42688-P: +-16 g
    gyro_range_rps: float | None = 34.9  # ICM-42688-P: +-2000 dps
    averaging: bool = True  # each reading the mean over its sample interval; false: the instant's value
    latency_s: float = 0.0
    dropout_probability: float = 0.0
    outages_s: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self):
        _check_bounds(self, f"sensors.{self.SECTION}")
        _check_outages(self)


#: The sections of ``sensors:`` and their keys' types, in the order their readings of one instant reach a filter.
SENSOR_SECTIONS = {"imu": ImuConfig, "barometer": BarometerConfig, "gnss": GnssConfig, "position": PositionConfig}
#: ``sensors: NAME`` (or ``--sensors NAME``): what a vehicle carries. ``paper``: the paper's position fix, every
#: control step, 0.1 m. ``px4_like``: what a PX4 drone flies on, an IMU at 250 Hz, a barometer at 50 Hz and a GNSS
#: receiver at 10 Hz with 0.1 s latency (the sections' defaults). ``mocap``: motion capture, the position at 100 Hz
#: to 1 mm.
SENSOR_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "px4_like": {"imu": ImuConfig(), "barometer": BarometerConfig(), "gnss": GnssConfig()},
    "mocap": {"position_std_m": 0.001, "position": PositionConfig(rate_hz=100.0)},
}


@dataclass(frozen=True)
class SensorConfig:
    """The sensors the vehicle carries, a section per sensor (``imu``, ``barometer``, ``gnss``, ``position``;
    each ``*Config`` above), or ``sensors: NAME`` for one of :data:`SENSOR_PRESETS` (``paper``, the default;
    ``px4_like``; ``mocap``). ``preset: NAME`` beside sections starts from the preset and replaces the sections
    and keys given.

    ``names`` lists the sensors carried (registered in ``quadsim.registry.SENSORS``, each built from the scenario
    by its entry's ``from_config``); left out, they are the sections given, in the order above, and the paper's
    ``position`` fix unless a ``gnss`` or ``position`` section is given. It must hold a position fix (``position`` or ``gnss``): every filter is scored on
    it. ``position_std_m`` is the position fix's standard deviation on each axis where its section gives none
    (default 0.1 m; it also sizes the filters' default R and P0).

    Checked range (:data:`BOUNDS`): 0.0001 to 100 m.
    """

    position_std_m: float | None = None  # 0.1 unless a preset says otherwise
    names: tuple[str, ...] | None = None
    imu: ImuConfig | None = None
    barometer: BarometerConfig | None = None
    gnss: GnssConfig | None = None
    position: PositionConfig | None = None
    preset: str | None = None  # read, applied and cleared: the configuration holds what it stands for

    def __post_init__(self):
        if self.preset is not None:
            require(self.preset in SENSOR_PRESETS, "preset", self.preset,
                    f"must be one of {', '.join(SENSOR_PRESETS)}")
            for key, value in SENSOR_PRESETS[self.preset].items():
                if getattr(self, key) is None:
                    object.__setattr__(self, key, value)
            object.__setattr__(self, "preset", None)
        if self.position_std_m is None:
            object.__setattr__(self, "position_std_m", 0.1)
        _check_bounds(self, "sensors")
        if self.names is None:
            given = tuple(name for name in SENSOR_SECTIONS if getattr(self, name) is not None)
            if "gnss" not in given and "position" not in given:
                given += ("position",)  # the paper's fix, unless the sections give one
            object.__setattr__(self, "names", given)
        require(len(set(self.names)) == len(self.names), "names", list(self.names), "lists a sensor twice")
        for name in SENSOR_SECTIONS:
            require(getattr(self, name) is None or name in self.names, name, _NO_VALUE,
                    f"is given but names {list(self.names)} leaves the {name} out")
        require("position" in self.names or "gnss" in self.names, "names", list(self.names),
                "must include a position fix, position or gnss (every filter is scored on it)")

    def section(self, name: str) -> Any:
        """The section of sensor ``name`` (its defaults when not given)."""
        return getattr(self, name) or SENSOR_SECTIONS[name]()

    @property
    def position_fix(self) -> str:
        """The name of the position fix the filters are scored on: ``position``, else ``gnss``."""
        return "position" if "position" in self.names else "gnss"


class FrozenDict(dict):
    """A dict that cannot change after it is made, hence hashable, so that a configuration holding one (the
    controller's gains) stays hashable like every other."""

    def _frozen(self, *args, **kwargs):
        raise TypeError("a configuration's mapping cannot be changed; use dataclasses.replace")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _frozen

    def __hash__(self):
        return hash(tuple(sorted(self.items())))

    def __reduce__(self):  # pickle and copy rebuild it from its items, never by setting them one by one
        return FrozenDict, (dict(self),)


_REFERENCE_PARAMS = ("p_n_m", "h_m", "dp_n_m", "dh_m", "t_step_s", "a_m", "b_m", "omega_rps")


@dataclass(frozen=True)
class ReferenceConfig:
    """What a closed-loop controller tracks: ``kind`` names a reference of ``quadsim.control.references``
    (``hold``, ``step``, ``figure8``) and the other keys are that kind's parameters (a key another kind has is an
    error); ``p_n_m`` and ``h_m`` default to the initial state, the rest to the kind's defaults."""

    kind: str = "hold"
    p_n_m: float | None = None
    h_m: float | None = None
    dp_n_m: float | None = None
    dh_m: float | None = None
    t_step_s: float | None = None
    a_m: float | None = None
    b_m: float | None = None
    omega_rps: float | None = None

    def __post_init__(self):
        for name in _REFERENCE_PARAMS:
            value = getattr(self, name)
            require(value is None or math.isfinite(value), name, value, "must be a finite number")
        if self.kind == "figure8":
            for name in ("a_m", "b_m", "omega_rps"):
                value = getattr(self, name)
                require(value is None or value >= 0, name, value, "must be a non-negative number")

    def given(self) -> dict[str, float]:
        """The parameters this section gives (the others take the kind's defaults)."""
        return {n: getattr(self, n) for n in _REFERENCE_PARAMS if getattr(self, n) is not None}


@dataclass(frozen=True)
class ControlConfig:
    """The controller that flies the vehicle: ``controller`` names an entry of ``quadsim.registry.CONTROLLERS``
    (default ``open_loop``, the paper's hover F = m g, tau = 0); ``gains`` overrides fields of its gains
    (``quadsim.control.cascade.CascadeGains``, ``quadsim.control.lqr.LqrGains``); ``reference`` is what a
    closed-loop controller tracks (default: hold the initial position)."""

    controller: str = "open_loop"
    gains: dict[str, float] = field(default_factory=dict)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)

    def __post_init__(self):
        object.__setattr__(self, "gains", FrozenDict(self.gains))


@dataclass(frozen=True)
class ScenarioConfig:
    """One scenario: vehicle, timing, initial state, wind, sensors and the control that flies the vehicle."""

    name: str = "scenario"
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    initial_state: InitialState = field(default_factory=InitialState)
    wind: WindConfig = field(default_factory=WindConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    source: str = field(default="<defaults>", compare=False)

    def __post_init__(self):
        # sensors sample on the physics grid: at most once per physics step
        physics_hz = 1.0 / self.timing.physics_step_s
        for name in SENSOR_SECTIONS:
            section = getattr(self.sensors, name)
            if section is not None and section.rate_hz is not None:
                require(section.rate_hz <= physics_hz * (1 + 1e-9), f"sensors.{name}.rate_hz", section.rate_hz,
                        f"must be at most the physics rate, {physics_hz:g} Hz (timing.physics_step_s = "
                        f"{self.timing.physics_step_s:g})")


def with_sensor_preset(config: ScenarioConfig, preset: str | None) -> ScenarioConfig:
    """``config`` carrying the sensors of ``preset`` (:data:`SENSOR_PRESETS`, the commands' ``--sensors``) instead
    of its own, named ``<name>+<preset>`` so that its results stand apart from the file's own; None: unchanged."""
    if preset is None:
        return config
    try:
        sensors = SensorConfig(preset=preset)
        return dataclasses.replace(config, name=f"{config.name}+{preset}", sensors=sensors)
    except ConfigError as err:
        raise ConfigError("--sensors", preset, err.reason) from None


# --- generic loading -------------------------------------------------------------------------------------------


def _convert(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp`` (float, int, str, bool, Optional, tuple, dataclass)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(value, inner, key)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, str) and "preset" in {f.name for f in dataclasses.fields(tp)}:
            try:  # ``sensors: px4_like``
                return build(tp, {"preset": value}, prefix=key)
            except ConfigError as err:
                if err.key == f"{key}.preset":  # the user wrote no ``preset:`` key
                    raise ConfigError(key, value, err.reason) from None
                raise
        return build(tp, value, prefix=key)
    if origin is dict:
        key_tp, item_tp = typing.get_args(tp)
        require(isinstance(value, dict), key, value, "must be a mapping")
        return {_convert(k, key_tp, key): _convert(v, item_tp, f"{key}.{k}") for k, v in value.items()}
    if origin is tuple:
        (item_tp, _) = typing.get_args(tp)
        require(isinstance(value, list), key, value, "must be a list")
        return tuple(_convert(v, item_tp, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is float:
        require(isinstance(value, (int, float)) and not isinstance(value, bool), key, value, "must be a number")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond 1.8e308
            number = math.inf
        require(math.isfinite(number), key, value, "must be a finite number")
        return number
    if tp is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)  # 1e3 particles are 1000
        require(isinstance(value, int) and not isinstance(value, bool), key, value, "must be an integer")
        return value
    if tp is bool:
        require(isinstance(value, bool), key, value, "must be true or false")
        return value
    if tp is str:
        require(isinstance(value, str), key, value, "must be a string")
        return value
    if tp is typing.Any:  # checked by the dataclass that holds it
        return value
    raise TypeError(f"unsupported config annotation {tp!r} for {key}")


def build(cls: type, data: Any, *, prefix: str = "") -> Any:
    """Make dataclass ``cls`` from a mapping, rejecting unknown keys; errors carry the dotted key."""
    if data is None:
        data = {}
    require(isinstance(data, dict), prefix or "<top level>", data, "must be a mapping of keys to values")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    for key in data:
        if key not in fields:
            raise ConfigError(f"{prefix}.{key}" if prefix else str(key), data[key],
                              f"unknown key (known: {', '.join(fields)})")
    kwargs = {name: _convert(data[name], hints[name], f"{prefix}.{name}" if prefix else name)
              for name in fields if name in data}
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise err.within(prefix) from None


MAX_FILE_BYTES = 1 << 20  # a configuration is a few hundred bytes; this stops a wrong path (a log, a device) early
_MAX_DEPTH = 32  # configurations nest two levels deep; deeper YAML would only exhaust Python's recursion
_FLOAT_TAG = "tag:yaml.org,2002:float"
_MERGE_TAG = "tag:yaml.org,2002:merge"
# PyYAML's YAML 1.1 floats need a '.' and a signed exponent, so `1e-6` and `1.0e3` would be read as text. These are
# YAML 1.2's forms plus 1.1's sexagesimal and special values: whatever a person writes as a real number.
_FLOAT = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?
                        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                        |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
                        |[-+]?\.(?:inf|Inf|INF)
                        |\.(?:nan|NaN|NAN))$""", re.X)


class ConfigLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` for configuration files.

    Refuses anchors, aliases, merge keys (``<<`` is an ordinary, hence unknown, key), repeated keys and nesting
    deeper than 32 levels, each as a ConfigError naming the key and line; reads every usual way of writing a real
    number as a float; and records in ``lines`` the line of every dotted key (``vehicle.mass_kg``, ``q[2]``).
    """

    yaml_implicit_resolvers = {first: [(tag, rx) for tag, rx in resolvers if tag not in (_FLOAT_TAG, _MERGE_TAG)]
                               for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}

    def __init__(self, text: str, source: str):
        super().__init__(text)
        self.source = source
        self.lines: dict[str, int] = {}
        self._path: list[str] = []  # the key parts down to the node being composed
        self._seen: dict[int, dict[tuple[str, str], int]] = {}  # id(mapping node) -> {key: line}
        self._depth = 0  # nodes being composed, keys included

    def _key(self) -> str | None:
        key = ""
        for part in self._path:
            key += part if part.startswith("[") or not key else f".{part}"
        return key or None

    def _refuse(self, reason: str, mark, value: Any = _NO_VALUE) -> "NoReturn":  # noqa: F821
        raise ConfigError(self._key() or "<top level>", value, reason, self.source, mark.line + 1)

    def compose_node(self, parent, index):
        # ``index`` is the key node for a mapping value, the position for a sequence item, None otherwise.
        event = self.peek_event()
        part = None
        if isinstance(index, yaml.Node):
            part, line = (str(index.value) if isinstance(index, yaml.ScalarNode) else "?"), index.start_mark.line + 1
        elif isinstance(index, int):
            part, line = f"[{index}]", event.start_mark.line + 1
        if part is not None:
            self._path.append(part)
        self._depth += 1
        try:
            if isinstance(index, yaml.ScalarNode):
                seen = self._seen.setdefault(id(parent), {})
                if (index.tag, index.value) in seen:
                    self._refuse(f"is given twice (first on line {seen[index.tag, index.value]}); give each key "
                                 "once", index.start_mark)
                seen[index.tag, index.value] = line
            if part is not None:
                self.lines[self._key()] = line
            if isinstance(event, yaml.AliasEvent):
                self._refuse(f"is an alias (*{event.anchor}): configuration files may not use anchors or aliases; "
                             "write the value out", event.start_mark)
            if event.anchor is not None:
                self._refuse(f"has an anchor (&{event.anchor}): configuration files may not use anchors or "
                             "aliases; write the value out", event.start_mark)
            if self._depth > _MAX_DEPTH:
                self._refuse(f"nests deeper than {_MAX_DEPTH} levels", event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1
            if part is not None:
                self._path.pop()


ConfigLoader.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))


def _file_kind(mode: int) -> str | None:
    """What a file that is not a regular file is ("a directory", "a FIFO", ...), None for a regular file."""
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character "
             "device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), None if stat.S_ISREG(mode) else "not a regular file")


def _read_text(path: Path) -> str:
    # Only a regular file is read: opening a FIFO waits for a writer and a device may never end, so either would
    # hang the command instead of refusing it.
    try:
        kind = _file_kind(path.stat().st_mode)
    except OSError as err:
        raise ConfigError(None, _NO_VALUE, f"cannot be read ({err.strerror or err})", str(path)) from None
    if kind is not None:
        raise ConfigError(None, _NO_VALUE, f"is {kind}, not a regular file: give a YAML file", str(path))
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ConfigError(None, _NO_VALUE, f"cannot be read ({err.strerror or err})", str(path)) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(None, _NO_VALUE, f"is larger than {MAX_FILE_BYTES >> 20} MiB: not a configuration file",
                          str(path))
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise ConfigError(None, _NO_VALUE, f"is not UTF-8 text (byte 0x{raw[err.start]:02x}); save it as UTF-8",
                          str(path), line) from None


def _parse(path: Path) -> tuple[Any, dict[str, int]]:
    """The data in ``path`` and the line of each dotted key in it."""
    text = _read_text(path)
    loader = None
    try:
        loader = ConfigLoader(text, str(path))
        data = loader.get_single_data()
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        raise ConfigError(None, _NO_VALUE, f"is not valid YAML ({err.problem or err.context})", str(path),
                          mark.line + 1 if mark else None) from None
    except yaml.reader.ReaderError as err:  # a character YAML does not allow (a control character, say)
        line = text.count("\n", 0, err.position) + 1
        char = chr(err.character) if isinstance(err.character, int) else err.character
        raise ConfigError(None, _NO_VALUE, f"is not valid YAML (character {char!r} (U+{ord(char):04X}) is not "
                          "allowed)", str(path), line) from None
    except yaml.YAMLError as err:
        raise ConfigError(None, _NO_VALUE, f"is not valid YAML ({err})", str(path)) from None
    finally:
        if loader is not None:
            loader.dispose()
    if data is None:
        raise ConfigError(None, _NO_VALUE, "is empty: give at least one key (or {} to take every default)",
                          str(path))
    return data, loader.lines


def load_yaml(path: str | Path) -> Any:
    """Parse a configuration file with :class:`ConfigLoader`; an unreadable, non-UTF-8, malformed or empty file,
    an anchor, alias or repeated key is a ConfigError naming the file (and the line and key where known)."""
    return _parse(Path(path))[0]


def _line_of(key: str | None, lines: dict[str, int]) -> int | None:
    while key:
        if key in lines:
            return lines[key]
        key = re.sub(r"\[\d+\]$", "", key) if key.endswith("]") else None
    return None


def load(cls: type, path: str | Path, *, check: Callable[[Any], None] | None = None) -> Any:
    """Read dataclass ``cls`` from a YAML file; every error names the file (and line). ``check(value)``, when
    given, checks what the data alone cannot (``quadsim.loading``: the plug-in names); its ConfigError's dotted key
    is placed in the file the same way. Sets ``source`` when ``cls`` has it."""
    data, lines = _parse(Path(path))
    try:
        value = build(cls, data)
        if check is not None:
            check(value)
    except ConfigError as err:
        raise err.within(source=str(path), line=_line_of(err.key, lines)) from None
    if "source" in {f.name for f in dataclasses.fields(cls)}:
        value = dataclasses.replace(value, source=str(path))
    return value


# --- filter parameter files (configs/filters/*.yaml) ----------------------------------------------------------



#: (file key, ``estimators.FilterParams`` field). Each field's check there depends only on that field and the state
#: size, so applying them one at a time tells which key a rejected value came from.
_FILTER_FIELDS = (("q", "Q"), ("r", "R"), ("x0", "x0"), ("p0", "P0"), ("alpha", "alpha"), ("beta", "beta"),
                  ("kappa", "kappa"), ("n_particles", "n_particles"), ("resampling", "resampling"),
                  ("resample_threshold", "resample_threshold"), ("bandwidth_scale", "bandwidth_scale"))
MAX_PARTICLES = 10**7  # 480 MB for each copy of the particle states (6 float64 each)


@dataclass(frozen=True)
class FilterParamsFile:
    """A ``--params`` file: diagonals of Q (6) and R (2) per filter step, and the filter-specific options.
    ``model`` sets the wind filters' model (``estimators.wind.SETTINGS``): the mismatch between what they assume
    and the scenario's truth (the defaults are the scenario's values).

    Keys left out take the run's defaults (``quadsim.filters.default_filter_params``). ``filter`` names the
    filter the values were tuned for; the run warns when it differs. Every value is checked when the file is read,
    as ``estimators.FilterParams`` would check it, and ``n_particles`` is at most 10^7.
    """

    filter: str | None = None
    q: tuple[float, ...] | None = None
    r: tuple[float, ...] | None = None
    x0: tuple[float, ...] | None = None
    p0: tuple[float, ...] | None = None  # diagonal of P0
    alpha: float | None = None
    beta: float | None = None
    kappa: float | None = None
    n_particles: int | None = None
    resampling: str | None = None
    resample_threshold: float | None = None
    bandwidth_scale: float | None = None  # the regularised PF's kernel bandwidth, a multiple of the optimal one
    # the wind filters' model settings (estimators.wind.SETTINGS): what their model assumes, e.g. cda_x_m2: 0.04,
    # gust_sigma_scale: [1.0, 1.0], gust_model: dryden
    model: dict[str, Any] | None = None
    source: str = field(default="<defaults>", compare=False)

    def __post_init__(self):
        for key, n in (("q", 6), ("r", 2), ("x0", 6), ("p0", 6)):
            value = getattr(self, key)
            require(value is None or len(value) == n, key, value, f"must list {n} numbers")
        require(self.n_particles is None or self.n_particles <= MAX_PARTICLES, "n_particles", self.n_particles,
                f"must be at most {MAX_PARTICLES:.0e} (each copy of the particles would take "
                f"{48 * (self.n_particles or 0) / 1e9:.3g} GB)")
        if self.model is not None:
            for key, value in self.model.items():
                require(key in SETTINGS, f"model.{key}", value,
                        f"is not a model setting (known: {', '.join(SETTINGS)})")
            try:
                WindModel().with_settings(self.model)
            except ValueError as err:
                raise ConfigError("model", dict(self.model), str(err)) from None
        # Check now, before any work, rather than when a run applies the file to its defaults.
        self.apply(FilterParams(Q=[[1.0 if i == j else 0.0 for j in range(6)] for i in range(6)],
                                R=[[1.0, 0.0], [0.0, 1.0]]))

    def apply(self, defaults):
        """``defaults`` (an ``estimators.FilterParams``) with this file's values in place; a ConfigError names the
        key of a value FilterParams rejects."""
        import numpy as np

        params = defaults
        for key, name in _FILTER_FIELDS:
            value = getattr(self, key)
            if value is None:
                continue
            if key in ("q", "r", "p0"):
                if not all(v > 0 for v in value):
                    raise ConfigError(key, list(value), "must hold positive variances (the covariance must be "
                                      "positive definite)", self.source)
                value = np.diag(value)
            try:
                params = params.replace(**{name: value})
            except ValueError as err:  # one field at a time: the key is known, the text is only the reason
                raise ConfigError(key, getattr(self, key), str(err), self.source) from None
        if self.model:
            try:
                params = params.replace(model_settings={**params.model_settings, **self.model})
            except ValueError as err:
                raise ConfigError("model", dict(self.model), str(err), self.source) from None
        return params
