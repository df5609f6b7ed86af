import dataclasses

import pytest

from quadsim.config import CONFIG_DIR, ScenarioConfig, load_scenario


@pytest.fixture
def hover_config() -> ScenarioConfig:
    return load_scenario(CONFIG_DIR / "paper_hover.yaml")


def with_timing(config: ScenarioConfig, **timing) -> ScenarioConfig:
    return dataclasses.replace(config, timing=dataclasses.replace(config.timing, **timing))
