"""One scenario: the sections together, and the same scenario with another sensor preset."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from quadsim.config.control import ControlConfig
from quadsim.config.errors import ConfigError, require
from quadsim.config.sensors import SENSOR_SECTIONS, SensorConfig
from quadsim.config.vehicle import InitialState, TimingConfig, VehicleConfig
from quadsim.config.wind import WindConfig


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
