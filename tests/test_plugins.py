"""Adding a plug-in is one file plus one registration: a controller, a filter, a sensor (the gust model's case is in
tests/test_wind_force.py). Each plug-in below is defined in this file only and registered once."""

import dataclasses

import numpy as np
import pytest

from quadsim.config import CONFIG_DIR, ConfigError
from quadsim.loading import load_scenario
from quadsim.control.contract import Controller
from quadsim.registry import CONTROLLERS, FILTERS, UnknownName
from quadsim.world.sensors import NoiseSource, Sensor
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_filter_params
from tests.conftest import one_line_error, run_command

HURRICANE = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")


class AltitudeHold(Controller):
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
    result = run_trial(HURRICANE, seed=0, duration_s=20.0, filters={"ekf": params, "ukf": params},
                       controller="test_altitude_hold")  # by its registered name
    assert [f.flown_by for f in result.vehicles] == ["ekf", "ukf"] and set(result.flights) == {"ekf", "ukf"}
    open_loop = run_trial(HURRICANE, seed=0, duration_s=20.0)
    assert open_loop.truth.status.value == "crashed"
    ekf, ukf = result.flights["ekf"].truth, result.flights["ukf"].truth
    # the same gusts and the same sensor-noise draws, but each vehicle steered by its own filter
    np.testing.assert_array_equal(ekf.gust, ukf.gust)
    assert not np.array_equal(ekf.state, ukf.state)
    for name, truth in ((name, flight.truth) for name, flight in result.flights.items()):
        # open loop the vehicle falls 10 m to the ground; on its estimate the controller holds 10 m +- 2 m
        assert truth.status.value == "complete", (name, truth.status_detail)
        assert np.abs(truth.state[:, 1] - 10.0).max() < 2.0
        assert result.scores[name].rmse_position < 0.1  # scored against its own vehicle
    from quadsim.experiment.metrics import metrics_dict

    flights = {n: f["flight"] for n, f in metrics_dict(result, 20.0)["filters"].items()}
    for n in ("ekf", "ukf"):
        assert {k: flights[n][k] for k in ("status", "status_detail", "simulated_s", "crash_time_s")} == {
            "status": "complete", "status_detail": "", "simulated_s": 20.0, "crash_time_s": None}
        assert flights[n]["saturation_fraction"] is None  # a controller that does not count saturation says so
        assert "tracking_rmse" not in flights[n]  # and one without a reference is not scored against one
    # the command a vehicle flew is the one its filter predicted with: the loop feeds back the applied command
    np.testing.assert_array_equal(result.flights["ekf"].truth.command[0], [HURRICANE.vehicle.mass_kg * 9.81, 0.0])


def test_unknown_plug_in_names_are_one_clear_error():
    with pytest.raises(UnknownName) as err:
        CONTROLLERS["pid"]
    assert "open_loop" in str(err.value) and err.value.key == "controller"
    with pytest.raises(UnknownName, match="cannot load filter"):
        FILTERS.resolve("no_such_module:Filter")


# --- a filter from outside the package: examples/cv_filter.py through the real commands ---------------------------

import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CV = "examples.cv_filter:ConstantVelocityKF"


def test_the_example_filter_runs_through_quadsim_run(tmp_path):
    result = subprocess.run([sys.executable, "-m", "quadsim.run", "--filter", CV, "--duration", "5", "--seed", "5",
                             "--out", str(tmp_path / "cv.rrd"), "--metrics", str(tmp_path / "cv.json"),
                             "--no-progress"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    cv = json.loads((tmp_path / "cv.json").read_text())["filters"][CV]
    assert cv["status"] == "ok"
    # scored on the four states it has; no pitch estimate, so no pitch RMSE
    assert cv["rmse"]["theta"] is None and cv["rmse"]["q"] is None and cv["rmse"]["u"] > 0
    measured = json.loads((tmp_path / "cv.json").read_text())["measurement_rmse"]
    assert cv["rmse"]["p_n"] < measured["p_n"] and cv["rmse"]["h"] < measured["h"]  # it filters
    assert cv["nees_bounds_95"][0] < 4.0 < cv["nees_bounds_95"][1]  # the band of 4 degrees of freedom


def test_the_example_filter_runs_through_quadsim_campaign(tmp_path):
    out = tmp_path / "campaign"
    result = run_command("quadsim.campaign", "--filter", f"ekf,{CV}", "--seeds", "2", "--duration", "2", "--workers",
                         "1", "--out", out, "--no-progress")
    assert result.returncode == 0, result.stderr
    import pandas as pd

    table = pd.read_parquet(out / "trials.parquet")
    assert sorted(table["filter"]) == sorted(["ekf", "ekf", CV, CV])
    assert (table["status"] == "complete").all() and table["rmse_position"].notna().all()
    # paired seed by seed on the same data
    assert table.groupby("seed")["truth_digest"].nunique().eq(1).all()
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    stored = sorted((out / "trials").glob("*.json"))
    assert len(stored) == 4
    for path in stored:  # every stored trial is strict JSON
        json.loads(path.read_text(), parse_constant=refuse)
    assert table.loc[table["filter"] == CV, "code_digest"].str.contains(r"\+").all()  # the plug-in's file counted
    # ... and the package's filter beside it is the same version of the code: no note of two
    assert "versions of the code" not in result.stderr and "versions of the code" not in (out / "report.md").read_text()


def test_the_example_filter_fuses_a_sensor_it_has_never_seen():
    """A sensor registered here (a barometer-like altitude fix) reaches every filter through a Measurement with
    its own model; neither the EKF nor the example filter has a line about it."""
    import dataclasses

    from estimators.measurement import LinearMeasurement
    from quadsim.registry import SENSORS

    @dataclasses.dataclass(frozen=True)
    class Altimeter(Sensor):
        std_m: float = 0.02
        rate_hz: float = 50.0  # at half the control rate
        latency_s: float = 0.0
        dropout_probability: float = 0.0
        outages_s: tuple = ()
        name: str = "test_altimeter"
        size: int = 1

        @classmethod
        def from_config(cls, config):
            return cls()

        @property
        def R(self):
            return np.array([[self.std_m**2]])

        def clean(self, sample):
            return sample.state[1:2]

        def noise_source(self, rng):
            return NoiseSource(rng, [self.std_m])

        def measurement_model(self, R=None):
            return LinearMeasurement("test_altimeter", [[0, 1.0, 0, 0, 0, 0]], self.R if R is None else R)

    SENSORS.register("test_altimeter", Altimeter)
    try:
        with_alt = dataclasses.replace(HURRICANE, sensors=dataclasses.replace(
            HURRICANE.sensors, names=("position", "test_altimeter")))
        params = default_filter_params(HURRICANE)
        plain = run_trial(HURRICANE, seed=5, duration_s=5.0, filters={"ekf": params, CV: params})
        fused = run_trial(with_alt, seed=5, duration_s=5.0, filters={"ekf": params, CV: params})
    finally:
        del SENSORS._entries["test_altimeter"]
    alt = fused.sensors["test_altimeter"]
    np.testing.assert_array_equal(alt.step, np.arange(1, 500, 2))  # its own rate
    np.testing.assert_array_equal(plain.measurement, fused.measurement)  # its own noise stream
    for name in ("ekf", CV):
        # a 2 cm altimeter beside the 10 cm position fix: the height error falls, p_n is untouched by it
        assert fused.scores[name].rmse[1] < 0.8 * plain.scores[name].rmse[1], name


def test_an_installed_package_registers_a_filter_through_the_entry_point_group(monkeypatch):
    from importlib import metadata

    from quadsim.filters import resolve
    from quadsim.registry import Registry

    ekf = FILTERS["ekf"]  # the real registry reads its entry points now, before they are faked
    seen = []

    def entry_points(group):
        seen.append(group)
        return [metadata.EntryPoint(name="cv", value=CV, group=group)] if group == "quadsim.filters" else []

    monkeypatch.setattr(metadata, "entry_points", entry_points)
    registry = Registry("filter", entry_point_group="quadsim.filters")
    registry.register("ekf", ekf)
    monkeypatch.setattr("quadsim.filters.entries.FILTERS", registry)
    assert registry.names() == ("ekf", "cv") and seen == ["quadsim.filters"]
    entry = resolve("cv")
    params = default_filter_params(HURRICANE)
    from quadsim.filters import filter_model

    f = entry.build(params, filter_model(HURRICANE), np.random.default_rng(0))
    assert type(f).__name__ == "ConstantVelocityKF" and f.state_names == ("p_n", "h", "u", "w")


class WithOffset:
    """The example filter plus one constant extra state, ``offset``: a filter with a state of its own."""

    def __init__(self, params, model):
        from examples.cv_filter import ConstantVelocityKF

        self.cv = ConstantVelocityKF(params, model)
        self.state_names = self.cv.state_names + ("offset",)

    def predict(self, u):
        self.cv.predict(u)

    def update(self, measurement):
        self.cv.update(measurement)

    x = property(lambda self: np.append(self.cv.x, 0.5))
    P = property(lambda self: np.block([[self.cv.P, np.zeros((4, 1))], [np.zeros((1, 4)), np.full((1, 1), 0.04)]]))
    y = property(lambda self: self.cv.y)
    S = property(lambda self: self.cv.S)


def test_a_filter_s_own_extra_states_are_recorded_under_their_own_names(tmp_path):
    from quadsim import run as run_command
    from quadsim.experiment.record import entity_part, read_scalars

    name = "tests.test_plugins:WithOffset"
    assert run_command.main(["--filter", name, "--duration", "1", "--out", str(tmp_path / "o.rrd"),
                             "--no-progress"]) == 0
    series = read_scalars(tmp_path / "o.rrd")
    f = entity_part(name)
    np.testing.assert_array_equal(series[f"/estimate/{f}/offset"][1], 0.5)
    np.testing.assert_allclose(series[f"/estimate/{f}/std/offset"][1], 0.2)
    assert f"/estimate/{f}/theta" not in series  # a state it does not have is not drawn as NaN
    assert len(series[f"/estimate/{f}/h"][1]) == 100


def test_the_example_filter_is_tuned_by_quadsim_tune(tmp_path):
    # no population form: the candidates run one at a time, each reading positions with its own R
    out = tmp_path / "cv.yaml"
    result = subprocess.run([sys.executable, "-m", "quadsim.tune", "--filter", CV, "--generations", "2",
                             "--population", "4", "--duration", "2", "--out", str(out), "--no-progress"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in result.stdout.splitlines()
            if line.split() and line.split()[0] in ("default", "tuned")}
    assert 0 < rows["tuned"][0] <= rows["default"][0] < float("inf")  # finite costs: every candidate ran
    from quadsim.loading import load_filter_params

    assert load_filter_params(out).filter == CV


# --- plug-ins that misbehave (tests/data/plugins/misbehaving.py), loaded by module:attribute as a user's ----------

BAD = "tests.data.plugins.misbehaving"


@pytest.mark.parametrize("attribute, says", [
    ("ShortState", "x has 4 entries, state_names names 6"),
    ("ReturnsNone", "its constructor returned None, not a filter (give a class, or a function returning a filter "
                    "object)"),
    ("MissingUpdate", "the MissingUpdate it built has no update (a filter needs predict, update, x, P, y, S; see "
                      "README 'Your own filter')"),
    ("NaNStart", "its initial P is not finite"),
])
def test_a_plug_in_that_is_not_a_filter_is_refused_in_one_line_before_any_flight(tmp_path, attribute, says):
    from tests.conftest import run_command

    out = tmp_path / "r.rrd"
    result = run_command("quadsim.run", "--filter", f"{BAD}:{attribute}", "--duration", "0.5", "--out", out,
                         "--no-progress")
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [f"python -m quadsim.run: error: --filter {BAD}:{attribute}: {says}"]
    assert result.stdout == "" and not out.exists()  # refused before the truth was flown


def test_a_plug_in_that_is_not_a_filter_is_refused_by_tune_before_any_work(tmp_path):
    from tests.conftest import run_command

    out = tmp_path / "t.yaml"
    result = run_command("quadsim.tune", "--filter", f"{BAD}:ShortState", "--generations", "1", "--population", "2",
                         "--duration", "0.5", "--out", out, "--no-progress")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"python -m quadsim.tune: error: --filter {BAD}:ShortState: x has 4 entries, state_names names 6"]
    assert not out.exists()


def test_a_plug_in_that_is_not_a_filter_is_refused_by_campaign_before_any_trial(tmp_path):
    # refused while loading, before a cluster is started: no trial is stored as an error
    from tests.conftest import run_command

    out = tmp_path / "c"
    result = run_command("quadsim.campaign", "--filter", f"ekf,{BAD}:ReturnsNone", "--seeds", "1", "--duration",
                         "0.5", "--workers", "1", "--out", out, "--no-progress")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"python -m quadsim.campaign: error: --filter {BAD}:ReturnsNone: its constructor returned None, not a filter "
        "(give a class, or a function returning a filter object)"]
    assert not (out / "trials").exists()


DECLARED = "tests.data.plugins.declared"


def test_a_filter_that_predicts_with_the_imu_runs_from_outside_the_package(tmp_path):
    """Declared ``PredictsWithSensor``: the loop hands it the IMU's mean reading (its predict refuses anything
    else), and a scenario without an IMU refuses it in one line naming the filter."""
    name = f"{DECLARED}:ConstantVelocityOnImu"
    metrics = tmp_path / "m.json"
    result = run_command("quadsim.run", "--filter", name, "--sensors", "px4_like", "--duration", "2", "--seed", "3",
                         "--out", tmp_path / "r.rrd", "--metrics", metrics, "--no-progress")
    assert result.returncode == 0, result.stderr
    got = json.loads(metrics.read_text())["filters"][name]
    assert got["status"] == "ok" and got["rmse"]["p_n"] is not None
    refused = run_command("quadsim.run", "--filter", name, "--duration", "1", "--out", tmp_path / "x.rrd",
                          "--no-progress")
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert "VelocityOnImu" in refused.stderr and "imu" in refused.stderr  # the name, shortened to fit the line


def test_a_declared_capability_works_through_tune_and_campaign(tmp_path):
    """Both declared filters are tuned (open loop: closed-loop tuning flies batched populations, which only the EKF
    and UKF have), each candidate as a trial runs it, the IMU-driven one predicting with the IMU; on the paper's
    sensors, without an IMU, tune refuses that one in one line naming it; the campaign flies both."""
    imu, push = f"{DECLARED}:ConstantVelocityOnImu", f"{DECLARED}:ConstantVelocityWithPush"
    with_imu = Path(__file__).parent / "data" / "tuning" / "hurricane_with_imu.yaml"
    for name, config, out in ((push, CONFIG_DIR / "hurricane_cat5.yaml", "t.yaml"), (imu, with_imu, "u.yaml")):
        tuned = run_command("quadsim.tune", "--filter", name, "--config", config, "--generations", "1",
                            "--population", "4", "--duration", "1", "--out", tmp_path / out, "--no-progress")
        assert tuned.returncode == 0, tuned.stderr
        assert (tmp_path / out).is_file()
        rows = {line.split()[0]: float(line.split()[1]) for line in tuned.stdout.splitlines()
                if line.split() and line.split()[0] in ("default", "tuned")}
        assert 0 < rows["tuned"] <= rows["default"] < float("inf")  # finite costs: every candidate ran
    refused = run_command("quadsim.tune", "--filter", imu, "--out", tmp_path / "v.yaml", "--no-progress")
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert "VelocityOnImu" in refused.stderr and "imu" in refused.stderr  # the name, shortened to fit the line
    out = tmp_path / "campaign"
    done = run_command("quadsim.campaign", "--filter", f"{imu},{push}", "--sensors", "px4_like", "--seeds", "1",
                       "--duration", "1", "--workers", "1", "--out", out, "--no-progress")
    assert done.returncode == 0, done.stderr
    import pandas as pd

    table = pd.read_parquet(out / "trials.parquet")
    assert sorted(table["filter"]) == sorted([imu, push]) and (table["status"] == "complete").all()
    assert (table["filter_status"] == "ok").all()


def test_a_declared_disturbance_reaches_the_controller():
    """Declared ``EstimatesDisturbance``: the cascade feeds its push forward, so the flight's commands differ from
    the same tracker's without it (the estimates are the same filter's)."""
    config = load_scenario(CONFIG_DIR / "hold_mil_severe.yaml")
    params = default_filter_params(config)
    plain = run_trial(config, seed=2, duration_s=0.5, filters={CV: params})
    pushed = run_trial(config, seed=2, duration_s=0.5, filters={f"{DECLARED}:ConstantVelocityWithPush": params})
    a = plain.flights[CV].truth.command
    b = pushed.flights[f"{DECLARED}:ConstantVelocityWithPush"].truth.command
    assert a.shape == b.shape and not np.array_equal(a, b)


@pytest.mark.parametrize("name", FILTERS.names())
def test_every_registered_filter_keeps_the_contract(name):
    """Built as a trial builds it, each registered filter has the minimum (``check_built``), and what its entry says
    agrees with what the filter declares (``estimators.capabilities``)."""
    from estimators.capabilities import PredictsWithSensor, ReadsTruth
    from quadsim.config import with_sensor_preset
    from quadsim.filters import check_built, default_params_for, model_of, resolve

    config = with_sensor_preset(HURRICANE, "px4_like")
    entry = resolve(name)
    f = entry.build(default_params_for(name, config), model_of(entry, config), np.random.default_rng(0))
    names = check_built(name, f)
    assert "p_n" in names and "h" in names
    assert entry.needs_sensor == (f.input_sensor if isinstance(f, PredictsWithSensor) else None)
    assert entry.estimator is not isinstance(f, ReadsTruth)


class NotAController:
    """Commands without the contract: no ``Controller`` base, so the loop could only guess what it has."""

    open_loop = False

    def __init__(self, config):
        pass

    def command(self, t_s, estimate):
        return np.zeros(2)


class NotASensor:
    name, size = "test_not_a_sensor", 1

    @classmethod
    def from_config(cls, config):
        return cls()


def test_a_plug_in_without_the_contract_is_refused_in_one_line():
    """A controller or a sensor is what subclasses its contract (``quadsim.control.Controller``,
    ``quadsim.world.sensors.Sensor``): the loop asks those declarations, so an object that only looks like one is
    refused before any work, naming the key, the plug-in and what it is missing."""
    from quadsim.registry import SENSORS

    CONTROLLERS.register("test_not_a_controller", NotAController)
    try:
        result = run_command("quadsim.run", "--filter", "ekf", "--controller", "test_not_a_controller",
                             "--duration", "0.1")
    finally:
        del CONTROLLERS._entries["test_not_a_controller"]
    one_line_error(result, "control.controller", "test_not_a_controller", "not a quadsim.control.Controller")
    SENSORS.register("test_not_a_sensor", NotASensor)
    try:
        config = dataclasses.replace(HURRICANE, sensors=dataclasses.replace(
            HURRICANE.sensors, names=("position", "test_not_a_sensor")))
        with pytest.raises(ConfigError, match="sensors.names.*test_not_a_sensor.*not a quadsim.world.sensors.Sensor"):
            run_trial(config, duration_s=0.1, filters={"ekf": default_filter_params(HURRICANE)})
    finally:
        del SENSORS._entries["test_not_a_sensor"]
