import dataclasses
import functools

import numpy as np
import pytest

from quadsim.config import CONFIG_DIR, ScenarioConfig, load_scenario


@pytest.fixture
def hover_config() -> ScenarioConfig:
    return load_scenario(CONFIG_DIR / "paper_hover.yaml")


def with_timing(config: ScenarioConfig, **timing) -> ScenarioConfig:
    return dataclasses.replace(config, timing=dataclasses.replace(config.timing, **timing))


def build_filter(name, params, model, rng=None):
    """A filter by its registry name (quadsim.filters), as the commands build it; ``rng`` defaults to a fixed one."""
    from quadsim.filters import resolve

    return resolve(name.lower()).build(params, model, np.random.default_rng(0) if rng is None else rng)


@functools.cache
def _hurricane_wind() -> dict:
    from quadsim.experiment.trial import unmodelled_wind

    return unmodelled_wind(load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"))


def paper_params(dt_s=0.01, **options):
    """``estimators.default_params`` sized to the paper's Category 5 scenario (Q from its wind, R = 0.01 m^2), as
    ``quadsim.experiment.trial.default_filter_params`` sizes it: estimators itself knows no scenario."""
    from estimators import default_params

    options.setdefault("measurement_var_m2", 0.01)
    return default_params(dt_s, **{**_hurricane_wind(), **options})
