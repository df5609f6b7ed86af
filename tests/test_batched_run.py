"""One filter over the flights of several seeds at once (``quadsim.experiment.batched_run.BatchedRun``, through
``run_trials``): each seed gets the ``FilterRecord`` its single filter's ``EstimatorRun`` gives (``run_trial``), bit
for bit but the step times, with the px4_like sensors (an IMU between control steps carried to the steps' ends, a
barometer, a GNSS fix 0.1 s late) and readings dropped at random, differently in each seed; a member that breaks down
is lost as its single filter is, the others fly on."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadsim.config import CONFIG_DIR, with_sensor_preset
from quadsim.experiment.batched_run import BatchedRun
from quadsim.experiment.estimator_run import EstimatorRun
from quadsim.experiment.loop import replay, replay_all
from quadsim.experiment.records import FlightRecord
from quadsim.experiment.trial import run_trial, run_trials
from quadsim.filters import default_params_for, resolve
from quadsim.loading import load_scenario
from quadsim.world import substeps
from quadsim.world.sensors import SensorRecord

BATCHED = ("ekf", "ukf", "ekf_wind", "ukf_wind", "ekf_strapdown", "ukf_strapdown")


def dropping(config, p: float = 0.3):
    """``config`` whose IMU, barometer and GNSS lose each reading with probability ``p``."""
    s = config.sensors
    return dataclasses.replace(config, sensors=dataclasses.replace(
        s, **{name: dataclasses.replace(getattr(s, name), dropout_probability=p) for name in ("imu", "barometer",
                                                                                                 "gnss")}))


def assert_same_record(a, b, what):
    for field in ("x", "P", "y", "S", "x_all", "std_all"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{what}: {field}")
    assert a.nis_by_sensor.keys() == b.nis_by_sensor.keys(), what
    for sensor, (nis, m) in a.nis_by_sensor.items():
        np.testing.assert_array_equal(nis, b.nis_by_sensor[sensor][0], err_msg=f"{what}: NIS of {sensor}")
    assert (a.error, a.failure, a.state_names) == (b.error, b.failure, b.state_names), what


@pytest.mark.parametrize("scenario", ["hurricane_cat5", "hold_mil_severe"], ids=["open_loop", "closed_loop"])
def test_each_seed_of_a_population_gets_its_single_filters_record(scenario, monkeypatch):
    # closed loop: each filter's vehicles fly as a population (commands together, physics steps in one call), its
    # members' estimates formed at once, against each seed's single filters flying beside each other
    monkeypatch.setattr(substeps, "WORTH_COMPILING_STEPS", 0)
    config = dropping(with_sensor_preset(load_scenario(CONFIG_DIR / f"{scenario}.yaml"), "px4_like"))
    params = {name: default_params_for(name, config) for name in BATCHED}
    seeds = (3, 4)
    together = run_trials(config, {seed: params for seed in seeds}, duration_s=0.3)
    kept = set()
    for seed in seeds:
        alone = run_trial(config, seed=seed, duration_s=0.3, filters=params)
        kept.add(tuple(len(alone.sensors[s].time_s) for s in ("imu", "barometer", "gnss")))
        for name in BATCHED:
            assert_same_record(together[seed].filters[name], alone.filters[name], f"seed {seed}, {name}")
            assert together[seed].statuses[name] == alone.statuses[name]
            assert together[seed].scores[name].rmse_position == alone.scores[name].rmse_position
            np.testing.assert_array_equal(together[seed].flights[name].truth.state, alone.flights[name].truth.state)
    assert len(kept) == len(seeds)  # the dropouts differ from seed to seed
    # a step of the population is shared evenly by its members: the same step time in every seed's record
    times = np.stack([together[seed].filters["ukf"].step_time_s for seed in seeds])
    assert np.all(times > 0) and np.all(times == times[0])


def test_a_member_that_breaks_down_is_lost_as_its_single_filter_is_and_the_others_fly_on():
    """The paper's scenario, three seeds; the second flight's fix reads NaN from step 20 on: its EKF's estimate goes
    non-finite, its next innovation covariance too, and scipy's inverse raises where the single EKF's does. The
    member is lost with that error at that time; the other members are their single filters, bit for bit."""
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    n, dt = 40, config.timing.control_step_s
    flights = [run_trial(config, seed=seed, duration_s=n * dt).vehicles[0] for seed in (0, 1, 2)]
    fix = flights[1].sensors["position"]
    z = fix.z.copy()
    z[20:] = np.nan
    flights[1] = FlightRecord(flights[1].truth, {"position": SensorRecord("position", fix.step, fix.time_s, z)})
    params = default_params_for("ekf", config)
    batch = BatchedRun("ekf", resolve("ekf"), params, config, len(flights), n)
    replay_all(flights, batch, dt)
    for i, flight in enumerate(flights):
        single = EstimatorRun("ekf", resolve("ekf"), params, config, i, n)
        replay(flight, [single], dt)
        assert_same_record(batch.members[i].record(), single.record(), f"flight {i}")
    lost = batch.members[1].record()
    assert lost.failure is not None and "ValueError" in lost.error and np.isnan(lost.x[-1]).all()
    assert batch.members[0].failure is None and batch.members[2].failure is None


def test_a_wind_filter_with_the_aware_settings_runs_seed_by_seed_as_its_single_filter(monkeypatch):
    """A wind filter whose settings turn on the momentum inflow and the motor lag (single-state Jacobian terms)
    has no population over seeds: ``run_trials`` runs it seed by seed, each seed's record its ``run_trial``'s, and
    no ``BatchedRun`` is built for it."""
    from quadsim.experiment import trial

    config = with_sensor_preset(load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"), "px4_like")
    aware = default_params_for("ukf_wind", config)
    aware = dataclasses.replace(aware, model_settings={**aware.model_settings, "inflow_model": "momentum",
                                                       "motor_time_constant_s": 0.03})
    params = {"ukf_wind": aware, "ekf": default_params_for("ekf", config)}
    built = []
    real = trial.BatchedRun

    def counting(name, *args, **kwargs):
        built.append(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(trial, "BatchedRun", counting)
    seeds = (3, 4)
    together = run_trials(config, {seed: params for seed in seeds}, duration_s=0.2)
    assert built == ["ekf"]
    for seed in seeds:
        alone = run_trial(config, seed=seed, duration_s=0.2, filters=params)
        for name in params:
            assert_same_record(together[seed].filters[name], alone.filters[name], f"seed {seed}, {name}")
    assert together[3].filters["ukf_wind"].state_names[-2:] == ("F_act", "tau_act")
