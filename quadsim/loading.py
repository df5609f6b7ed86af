"""Reading scenarios and filter-parameter files: the data of ``quadsim.config``, then every name in them that a
plug-in registry must know (gust model, sensors, controller and its gains, reference, filter) and what depends on
those names (the turbulence parameters of the gust model, a reference above the ground), each error one line
naming the file, the line, the key and the value.

``quadsim.config`` holds the data and knows no plug-in; this module sits above the plug-ins (world, wind,
control), so the registries it asks hold the package's own entries whoever imported what first.
"""

from __future__ import annotations

from pathlib import Path

from quadsim import wind
from quadsim.config import ConfigError, FilterParamsFile, ScenarioConfig, load, require
from quadsim.control.build import check_above_ground, check_controller, check_reference, tracks_reference
from quadsim.registry import FILTERS, GUST_MODELS, SENSORS


def _within(prefix: str, check, *args) -> None:
    try:
        check(*args)
    except ConfigError as err:
        raise err.within(prefix) from None


def check_wind(w) -> None:
    require(w.model in GUST_MODELS, "model", w.model, f"must be one of {', '.join(GUST_MODELS.names())}")
    try:
        wind.check_config(w)
    except wind.WindParameterError as err:  # err.key is the key of the wind section at fault
        raise ConfigError(err.key, getattr(w, err.key, err.value), str(err)) from None


def check_sensors(sensors) -> None:
    for name in sensors.names:
        require(name in SENSORS, "names", list(sensors.names),
                f"{name!r} is not a registered sensor (known: {', '.join(SENSORS.names())})")


def check_scenario(config: ScenarioConfig) -> None:
    """Every plug-in name of ``config`` and what depends on it; a ConfigError with the dotted key otherwise."""
    _within("wind", check_wind, config.wind)
    _within("sensors", check_sensors, config.sensors)
    _within("control.reference", check_reference, config.control.reference)
    _within("control", check_controller, config.control)
    if tracks_reference(config.control.controller):
        check_above_ground(config.control.reference, config.initial_state)


def check_filter_params_file(params: FilterParamsFile) -> None:
    if params.filter is not None:
        require(params.filter in FILTERS or ":" in params.filter, "filter", params.filter,
                f"must be one of {', '.join(FILTERS.names())} or a module:attribute")


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Read a scenario YAML file (see ``configs/``) and check its plug-in names."""
    return load(ScenarioConfig, path, check=check_scenario)


def load_filter_params(path: str | Path) -> FilterParamsFile:
    """Read a ``--params`` file and check the filter it names."""
    return load(FilterParamsFile, path, check=check_filter_params_file)
