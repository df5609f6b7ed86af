"""Scenario configuration: frozen dataclasses read from YAML.

Every key a file may hold is a dataclass field below, with its unit in its name. Unknown keys, wrong types and
out-of-range values raise :class:`ConfigError` naming the file, the key and the value, so a typo never runs
silently with a default. ``python -m quadsim.run`` turns a ConfigError into one line and exit status 2.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "configs"
MODEL_PATH = ROOT / "models" / "planar_quadrotor.xml"


class ConfigError(ValueError):
    """A configuration value that cannot be used; ``str()`` is one line naming file, key and value."""

    def __init__(self, key: str, value: Any, reason: str, source: str | None = None):
        self.key, self.value, self.reason, self.source = key, value, reason, source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{key} = {value!r}: {reason}")

    def within(self, prefix: str = "", source: str | None = None) -> "ConfigError":
        key = f"{prefix}.{self.key}" if prefix else self.key
        return ConfigError(key, self.value, self.reason, source or self.source)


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


@dataclass(frozen=True)
class VehicleConfig:
    """The vehicle MuJoCo simulates (the paper's values, Sec. III-A)."""

    mass_kg: float = 1.5
    pitch_inertia_kgm2: float = 0.057
    gravity_mps2: float = 9.81
    arm_length_m: float = 0.2  # rotor distance from the centre of mass
    max_rotor_thrust_n: float = 15.0  # each rotor; thrust is clipped to [0, max]
    motor_time_constant_s: float = 0.0  # first-order rotor lag; 0 = off (a model-mismatch knob)

    def __post_init__(self):
        _positive(self, "mass_kg", "pitch_inertia_kgm2", "gravity_mps2", "arm_length_m", "max_rotor_thrust_n")
        _non_negative(self, "motor_time_constant_s")


@dataclass(frozen=True)
class TimingConfig:
    """Physics step (MuJoCo RK4) and control/filter step; the second must be an integer multiple of the first."""

    physics_step_s: float = 0.001
    control_step_s: float = 0.01
    duration_s: float = 60.0

    def __post_init__(self):
        _positive(self, "physics_step_s", "control_step_s", "duration_s")
        ratio = self.control_step_s / self.physics_step_s
        require(abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio), "control_step_s", self.control_step_s,
                 f"must be an integer multiple of physics_step_s = {self.physics_step_s}")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_step_s / self.physics_step_s))

    def n_control_steps(self, duration_s: float | None = None) -> int:
        return int(round((self.duration_s if duration_s is None else duration_s) / self.control_step_s))


@dataclass(frozen=True)
class InitialState:
    """Initial state in the paper's coordinates (m, m, m/s, m/s, rad, rad/s); w is positive down."""

    p_n: float = 0.0
    h: float = 10.0
    u: float = 0.0
    w: float = 0.0
    theta: float = 0.0
    q: float = 0.0

    def as_array(self):
        import numpy as np

        return np.array([self.p_n, self.h, self.u, self.w, self.theta, self.q])


def _wind_models() -> tuple[str, ...]:
    """The gust models registered in ``quadsim.registry.GUST_MODELS`` (importing quadsim.wind registers the
    built-in ones)."""
    import quadsim.wind  # noqa: F401
    from quadsim.registry import GUST_MODELS

    return GUST_MODELS.names()


def __getattr__(name: str) -> Any:
    if name == "WIND_MODELS":  # read from the registry when asked, so a model registered later is listed
        return _wind_models()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_DIRECT_TURBULENCE = ("sigma_u_mps", "sigma_w_mps", "length_u_m", "length_w_m")


@dataclass(frozen=True)
class WindConfig:
    """Turbulence and how it pushes the vehicle (drag, ``quadsim.world.aero``).

    ``model`` names a gust model of ``quadsim.registry.GUST_MODELS``; ``quadsim.wind.gust_model`` builds it.
    Parameters come from ``altitude_m`` and ``w20_mps`` (MIL-F-8785C low altitude) unless all four of
    ``sigma_u_mps, sigma_w_mps, length_u_m, length_w_m`` are given. ``airspeed_mps`` (V, the speed at which the
    frozen field passes) defaults to W20.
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
        models = _wind_models()
        require(self.model in models, "model", self.model, f"must be one of {', '.join(models)}")
        _positive(self, "air_density_kgpm3")
        _non_negative(self, "cda_x_m2", "cda_z_m2")
        require(math.isfinite(self.mean_wind_mps), "mean_wind_mps", self.mean_wind_mps, "must be finite")
        require(math.isfinite(self.cop_offset_m), "cop_offset_m", self.cop_offset_m, "must be finite")
        given = [getattr(self, k) is not None for k in _DIRECT_TURBULENCE]
        require(all(given) or not any(given), "sigma_u_mps", self.sigma_u_mps,
                 f"give all of {', '.join(_DIRECT_TURBULENCE)} or none of them")
        from quadsim import wind

        try:
            wind.check_config(self)
        except wind.WindParameterError as err:  # err.key is the key of this dataclass at fault
            raise ConfigError(err.key, getattr(self, err.key, err.value), str(err)) from None


@dataclass(frozen=True)
class SensorConfig:
    """Position measurements at the control rate (SPEC section 4)."""

    position_std_m: float = 0.1

    def __post_init__(self):
        _positive(self, "position_std_m")


@dataclass(frozen=True)
class ScenarioConfig:
    """One scenario: vehicle, timing, initial state, wind and sensors."""

    name: str = "scenario"
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    initial_state: InitialState = field(default_factory=InitialState)
    wind: WindConfig = field(default_factory=WindConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    source: str = field(default="<defaults>", compare=False)


# --- generic loading -------------------------------------------------------------------------------------------


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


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
        return build(tp, value, prefix=key)
    if origin is tuple:
        (item_tp, _) = typing.get_args(tp)
        require(isinstance(value, list), key, value, "must be a list")
        return tuple(_convert(v, item_tp, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is float:
        require(isinstance(value, (int, float)) and not isinstance(value, bool), key, value,
                 "must be a number (write 1.0e-6, not 1e-6: YAML reads the latter as text)")
        return float(value)
    if tp is int:
        require(isinstance(value, int) and not isinstance(value, bool), key, value, "must be an integer")
        return value
    if tp is bool:
        require(isinstance(value, bool), key, value, "must be true or false")
        return value
    if tp is str:
        require(isinstance(value, str), key, value, "must be a string")
        return value
    raise TypeError(f"unsupported config annotation {tp!r} for {key}")


def build(cls: type, data: Any, *, prefix: str = "") -> Any:
    """Make dataclass ``cls`` from a mapping, rejecting unknown keys; errors carry the dotted key."""
    if data is None:
        data = {}
    require(isinstance(data, dict), prefix or "<top level>", data, "must be a mapping")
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


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file; a missing or malformed file is a ConfigError naming it."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError("file", str(path), f"cannot be read ({err.strerror or err})", str(path)) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "file"
        raise ConfigError(where, "", f"is not valid YAML ({getattr(err, 'problem', err)})", str(path)) from None


def load(cls: type, path: str | Path) -> Any:
    """Read dataclass ``cls`` from a YAML file; every error names the file. Sets ``source`` when ``cls`` has it."""
    try:
        value = build(cls, load_yaml(path))
    except ConfigError as err:
        raise err.within(source=str(path)) from None
    if "source" in {f.name for f in dataclasses.fields(cls)}:
        value = dataclasses.replace(value, source=str(path))
    return value


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Read a scenario YAML file (see ``configs/``)."""
    return load(ScenarioConfig, path)


# --- filter parameter files (configs/filters/*.yaml) ----------------------------------------------------------

FILTER_NAMES = ("ekf", "ukf", "pf")


@dataclass(frozen=True)
class FilterParamsFile:
    """A ``--params`` file: diagonals of Q (6) and R (2) per filter step, and the filter-specific options.

    Keys left out take the run's defaults (``quadsim.experiment.trial.default_filter_params``). ``filter`` names the filter
    the values were tuned for; the run warns when it differs.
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
    source: str = field(default="<defaults>", compare=False)

    def __post_init__(self):
        require(self.filter is None or self.filter in FILTER_NAMES, "filter", self.filter,
                 f"must be one of {', '.join(FILTER_NAMES)}")
        for key, n in (("q", 6), ("r", 2), ("x0", 6), ("p0", 6)):
            value = getattr(self, key)
            require(value is None or len(value) == n, key, value, f"must list {n} numbers")

    def apply(self, defaults):
        """``defaults`` (an ``estimators.FilterParams``) with this file's values in place; errors name the key."""
        import numpy as np

        changes = {k: getattr(self, k) for k in ("x0", "alpha", "beta", "kappa", "n_particles", "resampling",
                                                  "resample_threshold") if getattr(self, k) is not None}
        try:
            if self.q is not None:
                changes["Q"] = np.diag(_positive_list(self.q, "q"))
            if self.r is not None:
                changes["R"] = np.diag(_positive_list(self.r, "r"))
            if self.p0 is not None:
                changes["P0"] = np.diag(_positive_list(self.p0, "p0"))
            return defaults.replace(**changes)
        except ConfigError as err:
            raise err.within(source=self.source) from None
        except ValueError as err:
            # estimators.FilterParams names the field first (Q, R, P0, x0, alpha ...); the file's key is lower case.
            field_name = str(err).split()[0].lower()
            key = field_name if field_name in FilterParamsFile.__dataclass_fields__ else "file"
            raise ConfigError(key, getattr(self, key, None), str(err), self.source) from None


def _positive_list(values: tuple[float, ...], key: str):
    require(all(v > 0 and math.isfinite(v) for v in values), key, list(values),
             "must hold positive finite variances (Q and R must be positive definite)")
    return list(values)


def load_filter_params(path: str | Path) -> FilterParamsFile:
    """Read a ``--params`` YAML file (see ``configs/filters/``)."""
    return load(FilterParamsFile, path)
