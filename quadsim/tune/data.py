"""What every candidate is scored on (``TuningData``) and the sensor checks that make it scoreable: the batched
filters read one position fix a control step, on time and never lost."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from quadsim.config import ConfigError, ScenarioConfig
from quadsim.control.build import build_controller
from quadsim.experiment.records import TrialResult
from quadsim.experiment.trial import run_trial


@dataclass(frozen=True)
class TuningData:
    """What every candidate is scored on: open loop, the fixed trajectories (``trials``) of ``seeds``; closed loop
    (``closed_loop``), the seeds' gusts and sensor-noise streams, in which every candidate flies its own vehicle."""

    config: ScenarioConfig
    trials: tuple[TrialResult, ...]
    seeds: tuple[int, ...] = ()
    duration_s: float | None = None
    closed_loop: bool = False

    @classmethod
    def make(cls, config: ScenarioConfig, seeds: Sequence[int], duration_s: float) -> "TuningData":
        closed = not build_controller(config).open_loop
        trials = () if closed else tuple(run_trial(config, seed=s, duration_s=duration_s) for s in seeds)
        return cls(config, trials, tuple(seeds), duration_s, closed)


def check_closed_loop_sensors(config: ScenarioConfig) -> None:
    """ConfigError unless the scenario carries the paper's sensors: the position fix alone, one reading every
    control step, on time and never lost. That is what the batched population fuses (every vehicle's reading at
    the same step, nothing late to re-propagate); any other sensor is refused before any work."""
    sensors = config.sensors
    if tuple(sensors.names) != ("position",):
        raise ConfigError("sensors.names", list(sensors.names), "closed-loop tuning reads the paper's position "
                          "fix only (--sensors paper)", config.source)
    check_fix_every_step(config, "closed-loop tuning reads the paper's position fix only: one reading every "
                                 "control step, on time, none lost")


def check_fix_every_step(config: ScenarioConfig, why: str) -> None:
    """ConfigError (the key, its value, ``why``) unless the scenario's position fix reads once every control step,
    on time and never lost: the batched filters read one bare reading a step, and a missing one would make every
    candidate's estimate NaN (cost inf) rather than a result."""
    name = config.sensors.position_fix
    fix = getattr(config.sensors, name, None)
    if fix is None:
        return
    rate_ok = fix.rate_hz is None or abs(fix.rate_hz * config.timing.control_step_s - 1.0) < 1e-9
    for key, value, ok in (("rate_hz", fix.rate_hz, rate_ok), ("latency_s", fix.latency_s, fix.latency_s == 0),
                           ("dropout_probability", fix.dropout_probability, fix.dropout_probability == 0),
                           ("outages_s", [list(o) for o in fix.outages_s], not fix.outages_s)):
        if not ok:
            raise ConfigError(f"sensors.{name}.{key}", value, why, config.source)
