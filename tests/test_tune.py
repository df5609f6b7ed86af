"""GA tuning: batched scoring equals one-at-a-time runs, the result reproduces and never loses to its starts."""

import subprocess
import sys

import numpy as np
import pytest

from quadsim.config import CONFIG_DIR, load_filter_params, load_scenario
from quadsim.experiment.metrics import cost_j1, cost_j2
from quadsim.experiment.trial import default_filter_params, run_filter
from quadsim.tune import TuningConfig, TuningData, population_costs, tune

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
            record = run_filter(name, params, CONFIG, trial.truth, trial.measurement, seed=trial.seed)
            est = record.x[:, :2]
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
    return subprocess.run([sys.executable, "-m", "quadsim.tune", *args, "--no-progress"], capture_output=True,
                          text=True, timeout=300)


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
