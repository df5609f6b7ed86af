"""The sensors a vehicle carries: one section per sensor, and the named presets."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from quadsim.config.bounds import _check_bounds
from quadsim.config.errors import _NO_VALUE, require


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
    sample instant, which aliases the gusts' drag (the mean of a control step's point samples misses the step's
    mean specific force). Biases start at ``N(0, std^2)`` (0: calibrated at the start) and drift as random walks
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
