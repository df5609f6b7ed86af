"""GA tuning: batched scoring equals one-at-a-time runs (open loop on fixed data; closed loop, each candidate flying
its own vehicle, against the single closed-loop trials), the result reproduces and never loses to its starts."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadsim.config import CONFIG_DIR, with_sensor_preset
from quadsim.loading import load_filter_params, load_scenario
from quadsim.experiment.metrics import cost_j1, cost_j2
from quadsim.experiment.estimator_run import EstimatorRun
from quadsim.experiment.loop import EstimatorRuns, fly, fly_one, replay
from quadsim.experiment.vehicles import population
from quadsim.experiment.records import ExitStatus, TruthRecord
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_filter_params, default_params_for
from quadsim.filters import resolve
from quadsim.tune import (CRASH_COST, TuningConfig, TuningData, closed_loop_flights, population_costs, tracking_cost,
                          tune)
from quadsim.tune import main as tune_main
from quadsim.control.build import build_controller
from tests.conftest import run_command

CONFIG = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")


@pytest.fixture(scope="module")
def data():
    return TuningData.make(CONFIG, [0, 1], 1.0)


def candidates(name, n_particles=300):
    base = default_filter_params(CONFIG).replace(n_particles=n_particles, resample_threshold=0.5)
    rng = np.random.default_rng(2)
    out = [base]
    for _ in range(3):
        q = np.diag(base.Q) * 10.0 ** rng.uniform(-2, 2, 6)
        r = np.diag(base.R) * 10.0 ** rng.uniform(-1, 1, 2)
        extra = {"alpha": rng.uniform(0.3, 1.0), "beta": rng.uniform(0, 3), "kappa": rng.uniform(-1, 2)}
        out.append(base.replace(Q=np.diag(q), R=np.diag(r), **(extra if name == "ukf" else {})))
    return out


@pytest.mark.parametrize("name", ["ekf", "ukf", "pf"])
@pytest.mark.parametrize("cost", ["j1", "j2"])
def test_batched_costs_equal_one_at_a_time(data, name, cost):
    population = candidates(name)
    batched = population_costs(name, population, data, cost)
    single = []
    for params in population:
        total = 0.0
        for trial in data.trials:
            run = EstimatorRun(name, resolve(name), params, CONFIG, trial.seed, trial.truth.n_steps)
            replay(trial.vehicles[0], [run], CONFIG.timing.control_step_s)
            est = run.record().x[:, :2]
            total += (cost_j1(est, trial.truth.state[1:, :2]) if cost == "j1" else cost_j2(est, trial.measurement))
        single.append(total / len(data.trials))
    if name == "pf":
        np.testing.assert_array_equal(batched, single)  # common random numbers: exactly the same particles
    else:
        np.testing.assert_allclose(batched, single, rtol=1e-9)


def small_tuning(**changes):
    settings = dict(population=8, generations=4, holdout_seeds=0)
    settings.update(changes)
    return TuningConfig(**settings)


def test_fixed_seed_reproduces_the_best_candidate(data):
    starts = {"default": default_filter_params(CONFIG)}
    a = tune("ekf", "j1", data, small_tuning(), seed=3, starts=starts)
    b = tune("ekf", "j1", data, small_tuning(), seed=3, starts=starts)
    np.testing.assert_array_equal(a.best.Q, b.best.Q)
    np.testing.assert_array_equal(a.best.R, b.best.R)
    assert a.best_cost == b.best_cost and [t["best"] for t in a.trace] == [t["best"] for t in b.trace]


@pytest.mark.parametrize("name, preset", [("ekf", "paper_ekf_j1.yaml"), ("ukf", "paper_ukf_j1.yaml")])
def test_tuned_cost_never_above_default_or_preset(data, name, preset):
    defaults = default_filter_params(CONFIG)
    starts = {"default": defaults,
              "paper preset": load_filter_params(CONFIG_DIR / "filters" / preset).apply(defaults)}
    result = tune(name, "j1", data, small_tuning(generations=3), seed=0, starts=starts)
    start_costs = population_costs(name, list(starts.values()), data, "j1")
    assert result.best_cost <= start_costs.min()
    # and the reported best really scores what it claims, on the same data
    assert population_costs(name, [result.best], data, "j1")[0] == pytest.approx(result.best_cost, rel=1e-12)


def run_cli(*args):
    return run_command("quadsim.tune", *args, "--no-progress")


def test_cli_writes_a_params_file_that_run_loads(tmp_path):
    out = tmp_path / "ekf.yaml"
    tuning = tmp_path / "ga.yaml"
    tuning.write_text("holdout_seeds: 1\n")
    result = run_cli("--filter", "ekf", "--duration", "0.5", "--generations", "2", "--population", "6",
                     "--tuning", str(tuning), "--out", str(out))
    assert result.returncode == 0, result.stderr
    # the table: one row per candidate, its J1 on the tuning seed (0) and on the held-out seed (1)
    lines = result.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("candidate"))
    rows = {line[:14].strip(): [float(v) for v in line[14:].split()] for line in lines[header + 1:header + 4]}
    assert list(rows) == ["default", "paper preset", "tuned"] and all(len(v) == 2 for v in rows.values())
    assert rows["tuned"][0] <= min(rows["default"][0], rows["paper preset"][0])
    # the printed costs are what the written file and the starts really score (to the 6 digits printed)
    tuned = load_filter_params(out)
    assert tuned.filter == "ekf"
    defaults = default_filter_params(CONFIG)
    preset = load_filter_params(CONFIG_DIR / "filters" / "paper_ekf_j1.yaml").apply(defaults)
    candidates = [defaults, preset, tuned.apply(defaults)]
    for column, seeds in enumerate(([0], [1])):
        costs = population_costs("ekf", candidates, TuningData.make(CONFIG, seeds, 0.5), "j1")
        for name, cost in zip(rows, costs):
            assert rows[name][column] == pytest.approx(cost, rel=1e-5), (name, seeds)
    assert out.with_suffix(".trace.csv").read_text().startswith("generation,evaluations,best,mean")
    assert out.with_suffix(".trace.png").stat().st_size > 1000
    run = subprocess.run([sys.executable, "-m", "quadsim.run", "--filter", "ekf", "--params", str(out),
                          "--duration", "0.5", "--out", str(tmp_path / "r.rrd"), "--no-progress"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr


@pytest.mark.parametrize("args, tuning_text, fragment", [
    (["--cost", "j3"], None, "--cost"),
    (["--population", "0"], None, "--population"),
    (["--filter", "kf"], None, "--filter"),
    ([], "log10_q: [0.0, -20.0]\n", "log10_q"),
    ([], "population: 0\n", "population"),
    ([], "mutation: 0.2\n", "mutation"),
])
def test_bad_input_exits_2_in_one_line(tmp_path, args, tuning_text, fragment):
    full = ["--filter", "ekf", "--duration", "0.2", *args] if "--filter" not in args else ["--duration", "0.2", *args]
    if tuning_text is not None:
        path = tmp_path / "tuning.yaml"
        path.write_text(tuning_text)
        full += ["--tuning", str(path)]
    result = run_cli(*full, "--out", str(tmp_path / "x.yaml"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and fragment in result.stderr
    if tuning_text is not None:
        assert str(tmp_path / "tuning.yaml") in result.stderr
    assert not (tmp_path / "x.yaml").exists()


# --- closed loop: every candidate flies its own vehicle --------------------------------------------------------

HOLD = load_scenario(CONFIG_DIR / "hold_mil_severe.yaml")


@pytest.mark.parametrize("preset, names", [(None, ["ekf", "ukf", "oracle"]), ("px4_like", ["ukf", "ekf"])])
def test_a_population_flies_each_vehicle_as_it_flies_alone_bit_for_bit(preset, names):
    """The population's world and sensor moments are fly's: with the single filters as its estimators, every
    vehicle's truth, commands and delivered readings equal fly's bit for bit, with the paper's fix and with the
    px4_like sensors (an IMU sampled inside control steps, a GNSS fix delivered late and fused by re-propagation)."""
    config = with_sensor_preset(HOLD, preset)
    n = config.timing.n_control_steps(1.0)

    def runs():
        return [EstimatorRun(name, resolve(name), default_params_for(name, config), config, 4, n) for name in names]

    together = fly(population(config, 4, n, len(names)), [build_controller(config) for _ in names],
                   EstimatorRuns(runs(), shared=False), dt_s=config.timing.control_step_s)
    for name, run, (truth, sensors) in zip(names, runs(), together):
        alone, alone_sensors = fly_one(config, build_controller(config), seed=4, duration_s=1.0, estimator=run)
        for field in ("time_s", "state", "command", "gust", "wind_force"):
            np.testing.assert_array_equal(getattr(truth, field), getattr(alone, field), err_msg=f"{name} {field}")
        assert truth.status is alone.status
        assert sensors.keys() == alone_sensors.keys()
        for s in sensors:
            for field in ("step", "time_s", "z"):
                np.testing.assert_array_equal(getattr(sensors[s], field), getattr(alone_sensors[s], field))
    # the vehicles really flew apart: each filter's estimate steered its own
    assert not np.array_equal(together[0][0].state, together[1][0].state)


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_closed_loop_population_equals_the_single_closed_loop_trials(name):
    """Candidate i of the population (one MjModel, an MjData per candidate, one batched filter) flies as
    ``run_trial`` flies it alone with the same params: the same gusts and sensor noise, the same steps. Not bit for
    bit: the batched filter's products round differently from filterpy's at the last bit, and the loop carries
    that as it would a 1e-16 change of the start; over 2 s (200 steps) the states agree to 1e-11 m (m/s, rad) and
    the tracking RMSE to 1e-12 relative."""
    population = candidates(name)
    flights = closed_loop_flights(name, population, HOLD, 1, 2.0)
    costs = population_costs(name, population, TuningData.make(HOLD, [1], 2.0), "tracking")
    for i, params in enumerate(population):
        single = run_trial(HOLD, seed=1, duration_s=2.0, filters={name: params})
        truth, flight = flights[i]
        alone = single.flights[name].truth
        assert truth.status is alone.status is ExitStatus.COMPLETE
        np.testing.assert_array_equal(truth.time_s, alone.time_s)
        np.testing.assert_array_equal(truth.gust, alone.gust)  # the same wind
        np.testing.assert_allclose(truth.state, alone.state, rtol=0, atol=1e-11)
        np.testing.assert_allclose(truth.command, alone.command, rtol=0, atol=1e-9)
        expected = single.flights[name].score["tracking_rmse_position"]
        assert flight["tracking_rmse_position"] == pytest.approx(expected, rel=1e-12)
        assert costs[i] == pytest.approx(expected, rel=1e-12)
    # the candidates really differ: the test would see a population that flew one filter for all
    assert len({round(f["tracking_rmse_position"], 9) for _, f in flights}) == len(population)


def _truth(status: ExitStatus, end_s: float) -> TruthRecord:
    n = int(round(end_s / 0.01))
    return TruthRecord(time_s=np.arange(n + 1) * 0.01, state=np.zeros((n + 1, 6)), command=np.zeros((n, 2)),
                       status=status, gust=np.zeros((n + 1, 2)), wind_force=np.zeros((n, 2)),
                       event_time_s=None if status is ExitStatus.COMPLETE else end_s)


def test_a_crash_costs_more_than_any_survivor_and_ranks_by_its_time():
    survivor = tracking_cost(_truth(ExitStatus.COMPLETE, 60.0), {"tracking_rmse_position": 37.0}, 60.0)
    late = tracking_cost(_truth(ExitStatus.CRASHED, 50.0), {"tracking_rmse_position": 0.1}, 60.0)
    early = tracking_cost(_truth(ExitStatus.CRASHED, 5.0), {"tracking_rmse_position": 0.1}, 60.0)
    assert survivor == 37.0 and late == CRASH_COST + 10.0 and early == CRASH_COST + 55.0
    assert survivor < late < early
    assert tracking_cost(_truth(ExitStatus.UNSTABLE, 3.0), {}, 60.0) == np.inf


def test_cli_tunes_a_closed_loop_scenario_on_the_tracking_cost(tmp_path):
    out = tmp_path / "ekf_hold.yaml"
    tuning = tmp_path / "ga.yaml"
    tuning.write_text("holdout_seeds: 1\n")
    result = run_cli("--filter", "ekf", "--config", str(CONFIG_DIR / "hold_mil_severe.yaml"), "--duration", "0.5",
                     "--generations", "2", "--population", "4", "--tuning", str(tuning), "--out", str(out))
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("candidate"))
    rows = {line[:14].strip(): [float(v) for v in line[14:].split()] for line in lines[header + 1:header + 3]}
    assert list(rows) == ["default", "tuned"] and rows["tuned"][0] <= rows["default"][0]
    tuned = load_filter_params(out).apply(default_filter_params(HOLD))
    flown = run_trial(HOLD, seed=0, duration_s=0.5, filters={"ekf": tuned}).flights["ekf"].score
    assert rows["tuned"][0] == pytest.approx(flown["tracking_rmse_position"], rel=1e-5)  # 6 digits printed


HOLD_PATH = str(CONFIG_DIR / "hold_mil_severe.yaml")


@pytest.mark.parametrize("args, sensors_text, fragment", [
    (["--filter", "ekf", "--cost", "j1", "--config", HOLD_PATH], None, "--cost tracking"),
    (["--filter", "pf", "--config", HOLD_PATH], None, "ekf and ukf only"),
    (["--filter", "ekf", "--cost", "tracking"], None, "needs a closed-loop scenario"),
    (["--filter", "ukf", "--config", HOLD_PATH, "--sensors", "px4_like"], None, "sensors.names"),
    (["--filter", "ekf"], "  position:\n    latency_s: 0.05\n", "sensors.position.latency_s"),
    (["--filter", "ekf"], "  position:\n    rate_hz: 50\n", "sensors.position.rate_hz"),
])
def test_closed_loop_misuse_exits_2_in_one_line(tmp_path, capsys, args, sensors_text, fragment):
    if sensors_text is not None:  # the hold scenario with a position fix that is not the paper's
        scenario = tmp_path / "hold_late_fix.yaml"
        scenario.write_text((CONFIG_DIR / "hold_mil_severe.yaml").read_text() + f"sensors:\n{sensors_text}")
        args = [*args, "--config", str(scenario)]
    argv = [*args, "--duration", "0.2", "--out", str(tmp_path / "x.yaml"), "--no-progress"]
    if "px4_like" in args:  # one through a fresh interpreter: no traceback on the way out
        result = run_cli(*argv[:-1])
        code, stderr = result.returncode, result.stderr
        assert "Traceback" not in stderr
    else:  # the others in this process (an interpreter's start-up each would make the file slow)
        with pytest.raises(SystemExit) as exit_info:
            tune_main(argv)
        code, stderr = exit_info.value.code, capsys.readouterr().err
    assert code == 2
    assert len(stderr.strip().splitlines()) == 1 and fragment in stderr, stderr
    assert not (tmp_path / "x.yaml").exists()


# --- a result that is not a result: told, not written --------------------------------------------------------

TUNING_DATA = CONFIG_DIR.parent / "tests" / "data" / "tuning"
PLUGINS = "tests.data.plugins.tune_plugins"


def test_every_candidate_raising_writes_nothing_and_exits_3(tmp_path):
    out = tmp_path / "x.yaml"
    result = run_cli("--filter", f"{PLUGINS}:RaisingFilter", "--duration", "0.3", "--tuning",
                     TUNING_DATA / "one_generation.yaml", "--out", out)
    assert result.returncode == 3, result.stderr
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert "Traceback" not in result.stderr and len(errors) == 1 and "nothing written" in errors[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, fragments", [
    (["--population", "1"], ["--population 1", "at least 2", "paper preset"]),
    (["--tuning", TUNING_DATA / "population_one.yaml"], ["population", str(TUNING_DATA / "population_one.yaml"),
                                                        "at least 2"]),
])
def test_a_population_smaller_than_its_starting_points_is_refused(tmp_path, args, fragments):
    result = run_cli("--filter", "ekf", "--duration", "0.3", *args, "--out", tmp_path / "x.yaml")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert all(f in result.stderr for f in fragments), result.stderr
    assert list(tmp_path.iterdir()) == []


def test_bounds_that_exclude_the_default_say_so_and_label_it_clipped(tmp_path):
    from quadsim.tune import SearchSpace

    tuning_file = TUNING_DATA / "bounds_exclude_default_r.yaml"
    result = run_cli("--filter", "ekf", "--duration", "0.5", "--generations", "1", "--population", "4",
                     "--tuning", tuning_file, "--out", tmp_path / "x.yaml")
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "warning:" in line]
    assert len(warnings) == 1 and "log10_r1" in warnings[0] and str(tuning_file) in warnings[0], warnings
    label = "default (clipped to the bounds)"
    (row,) = [line for line in result.stdout.splitlines() if line.startswith(label)]
    assert not any(line.split()[0] == "default" and not line.startswith(label) for line in result.stdout.splitlines())
    # the cost on that row is the clipped default's, not the default's
    defaults = default_filter_params(CONFIG)
    space = SearchSpace(resolve("ekf"), TuningConfig(log10_r=(-1.0, 0.0)), defaults)
    data = TuningData.make(CONFIG, [0], 0.5)
    clipped, true = population_costs("ekf", [space.clipped(defaults), defaults], data, "j1")
    assert float(row[len(label):].split()[0]) == pytest.approx(clipped, rel=1e-5) and clipped != pytest.approx(true)


def test_a_tuned_filter_that_ends_lost_is_written_with_a_warning(tmp_path):
    out = tmp_path / "x.yaml"
    result = run_cli("--filter", f"{PLUGINS}:NotPositiveDefiniteKF", "--duration", "0.5", "--tuning",
                     TUNING_DATA / "one_generation.yaml", "--out", out)
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "warning:" in line]
    assert len(warnings) == 1 and "lost" in warnings[0] and "seed 0" in warnings[0], result.stderr
    assert out.exists()


@pytest.mark.parametrize("args, fragment", [
    (["--filter", "ekf", "--particles", "100"], "--particles"),
    (["--filter", "oracle"], "nothing to tune"),
    (["--filter", "ekf_strapdown"], "imu"),  # on the paper's sensors: no IMU to predict with
])
def test_options_that_do_not_apply_are_refused(tmp_path, args, fragment):
    result = run_cli(*args, "--duration", "0.3", "--out", tmp_path / "x.yaml")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and fragment in result.stderr, result.stderr
    assert list(tmp_path.iterdir()) == []


def test_help_offers_only_filters_it_tunes_and_names_every_default():
    import contextlib
    import io

    text = io.StringIO()
    with contextlib.redirect_stdout(text), pytest.raises(SystemExit):
        tune_main(["--help"])
    helptext = " ".join(text.getvalue().split())
    filters = helptext.split("one after another (required):")[1].split("--cost")[0]
    assert "ekf" in filters and "ekf_strapdown" in filters and "oracle" not in filters
    sections = helptext.split("options:")[1]
    for option in ("--config", "--tuning", "--generations", "--population", "--duration", "--seeds", "--seed",
                   "--particles", "--out", "--sensors", "--no-progress"):
        after = sections.split(f" {option} ", 1)[1]
        assert "default" in after.split(" --", 1)[0], option


def interrupt_on_call(monkeypatch, n: int, exception):
    """population_costs raises ``exception`` on its n-th call (the first scores the starts, then one per
    generation)."""
    import quadsim.tune.search

    real, calls = quadsim.tune.search.population_costs, [0]

    def costs(*args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            raise exception()
        return real(*args, **kwargs)

    monkeypatch.setattr(quadsim.tune.search, "population_costs", costs)


@pytest.mark.parametrize("exception, code", [("KeyboardInterrupt", 130), ("Terminated", 143)])
def test_an_interrupted_search_keeps_the_best_so_far_and_its_trace_marked(tmp_path, monkeypatch, exception, code):
    from quadsim.cli import Terminated

    interrupt_on_call(monkeypatch, 4, {"KeyboardInterrupt": KeyboardInterrupt, "Terminated": Terminated}[exception])
    out = tmp_path / "x.yaml"
    result = run_cli("--filter", "ekf", "--duration", "0.3", "--tuning", TUNING_DATA / "endless_search.yaml",
                     "--out", out)
    assert result.returncode == code, result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
    assert "Traceback" not in result.stderr and "generation 2" in lines[-1] and str(out) in lines[-1]
    assert str(out.with_suffix(".trace.csv")) in lines[-1]
    text = out.read_text()
    assert text.startswith("# INTERRUPTED" if code == 130 else "# TERMINATED")
    assert "generation 2" in text.splitlines()[0]
    assert load_filter_params(out).filter == "ekf"
    assert out.with_suffix(".trace.csv").read_text().count("\n") == 3  # the header and 2 generations
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.trace.csv", "x.trace.png", "x.yaml"]


def test_an_interrupt_before_any_generation_keeps_the_earlier_outputs(tmp_path, monkeypatch):
    interrupt_on_call(monkeypatch, 2, KeyboardInterrupt)  # in the first generation
    out = tmp_path / "x.yaml"
    earlier = {p: f"earlier {p.name}".encode() for p in (out, out.with_suffix(".trace.csv"),
                                                        out.with_suffix(".trace.png"))}
    for path, content in earlier.items():
        path.write_bytes(content)
    result = run_cli("--filter", "ekf", "--duration", "0.3", "--tuning", TUNING_DATA / "endless_search.yaml",
                     "--out", out)
    assert result.returncode == 130 and result.stderr.strip().endswith("nothing half-written was kept")
    assert {p: p.read_bytes() for p in earlier} == earlier and len(list(tmp_path.iterdir())) == 3


def test_filter_takes_a_list_and_tunes_each_in_turn_to_its_own_file():
    """``--filter ekf,ukf`` as run and campaign take it: each tuned as it would be alone, each its default file."""
    options = ("--duration", "0.5", "--generations", "1", "--population", "4")
    both = run_cli("--filter", "ekf,ukf", *options)
    assert both.returncode == 0, both.stderr
    written = {name: load_filter_params(Path("runs") / f"tuned_{name}_j1.yaml") for name in ("ekf", "ukf")}
    assert {name: params.filter for name, params in written.items()} == {"ekf": "ekf", "ukf": "ukf"}
    alone = run_cli("--filter", "ukf", *options, "--out", "alone.yaml")
    assert alone.returncode == 0, alone.stderr
    assert load_filter_params(Path("alone.yaml")) == written["ukf"]
    refused = run_cli("--filter", "ekf,ukf", *options, "--out", "one.yaml")
    assert refused.returncode == 2 and "--out one.yaml names one params file" in refused.stderr
