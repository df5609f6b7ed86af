"""Adding a plug-in is one file plus one registration: a controller, a filter, a sensor (the gust model's case is in
tests/test_wind_force.py). Each plug-in below is defined in this file only and registered once."""

import numpy as np
import pytest

from quadsim.config import CONFIG_DIR, load_scenario
from quadsim.registry import CONTROLLERS, FILTERS, UnknownName
from quadsim.experiment.trial import default_filter_params, run_trial

HURRICANE = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")


class AltitudeHold:
    """A closed-loop test controller: PD on the estimated height and pitch (thrust about m g, no position hold)."""

    open_loop = False

    def __init__(self, config):
        self.m, self.g = config.vehicle.mass_kg, config.vehicle.gravity_mps2
        self.h_ref = config.initial_state.h

    def command(self, t_s, estimate):
        if estimate is None:
            return np.array([self.m * self.g, 0.0])
        p_n, h, u, w, theta, q = estimate
        h_dot = u * np.sin(theta) - w * np.cos(theta)
        thrust = self.m * (self.g + 4.0 * (self.h_ref - h) - 3.0 * h_dot) / max(np.cos(theta), 0.5)
        return np.array([thrust, -0.5 * theta - 0.1 * q])


@pytest.fixture
def altitude_hold():
    CONTROLLERS.register("test_altitude_hold", AltitudeHold)
    yield CONTROLLERS["test_altitude_hold"]
    del CONTROLLERS._entries["test_altitude_hold"]


def test_a_registered_closed_loop_controller_flies_each_filter_on_its_own_estimate(altitude_hold):
    params = default_filter_params(HURRICANE)
    controller = altitude_hold(HURRICANE)
    result = run_trial(HURRICANE, seed=0, duration_s=20.0, filters={"ekf": params, "ukf": params},
                       controller=controller)
    assert not result.open_loop and set(result.truths) == {"ekf", "ukf"}
    open_loop = run_trial(HURRICANE, seed=0, duration_s=20.0)
    assert open_loop.truth.status.value == "crashed"
    ekf, ukf = result.truths["ekf"], result.truths["ukf"]
    # the same gusts and the same sensor-noise draws, but each vehicle steered by its own filter
    np.testing.assert_array_equal(ekf.gust, ukf.gust)
    assert not np.array_equal(ekf.state, ukf.state)
    for name, truth in result.truths.items():
        # open loop the vehicle falls 10 m to the ground; on its estimate the controller holds 10 m +- 2 m
        assert truth.status.value == "complete", (name, truth.status_detail)
        assert np.abs(truth.state[:, 1] - 10.0).max() < 2.0
        assert result.scores[name].rmse_position < 0.1  # scored against its own vehicle
    # the command a vehicle flew is the one its filter predicted with: the loop feeds back the applied command
    np.testing.assert_array_equal(result.truths["ekf"].command[0], [HURRICANE.vehicle.mass_kg * 9.81, 0.0])


def test_unknown_plug_in_names_are_one_clear_error():
    with pytest.raises(UnknownName) as err:
        CONTROLLERS["pid"]
    assert "open_loop" in str(err.value) and err.value.key == "controller"
    with pytest.raises(UnknownName, match="cannot load filter"):
        FILTERS.resolve("no_such_module:Filter")
