"""A campaign's batches: the filters of one (scenario, seed) run by one ``run_trial`` give each trial the row it gets
alone, for every kind of filter, open and closed loop; a filter that raises in a batch costs only its own row; the
tasks hold a seed's missing trials."""

import dataclasses
import hashlib
import math
import time

import pytest

import quadsim.campaign.trial as campaign_trial
from examples.cv_filter import ConstantVelocityKF
from quadsim.campaign import TIMING_COLUMNS, TrialSpec, plan_trials, run_spec
from quadsim.campaign.execute import SEEDS_PER_TASK, task_sizes, tasks
from quadsim.campaign.trial import batches, run_batch
from quadsim.config import CONFIG_DIR, with_sensor_preset
from quadsim.experiment.vehicles import gust_record
from quadsim.filters import default_params_for, refusal, resolve
from quadsim.experiment.metrics import finite_or_none
from quadsim.loading import load_scenario
from quadsim.registry import FILTERS

CV = "examples.cv_filter:ConstantVelocityKF"
OPEN, CLOSED = CONFIG_DIR / "hurricane_cat5.yaml", CONFIG_DIR / "hold_cat5.yaml"


class FailsToBuild:
    """A plug-in whose construction raises (at every seed)."""

    def __init__(self, params, model):
        raise RuntimeError("no parts")


class StopsAtStepTen(ConstantVelocityKF):
    """The plug-in filter of examples.cv_filter, raising in its tenth predict: lost inside the trial."""

    steps = 0

    def predict(self, u):
        self.steps += 1
        if self.steps == 10:
            raise FloatingPointError("tenth step")
        super().predict(u)


FAILS, STOPS = f"{__name__}:FailsToBuild", f"{__name__}:StopsAtStepTen"


def same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def assert_rows_equal(batch_row: dict, alone_row: dict) -> None:
    assert batch_row.keys() == alone_row.keys(), batch_row["filter"]
    differ = [k for k in alone_row if k not in TIMING_COLUMNS and not same(batch_row[k], alone_row[k])]
    assert not differ, (batch_row["filter"], {k: (batch_row[k], alone_row[k]) for k in differ})


def specs_of(path, filters, *, seeds=range(1), duration_s=0.5, sensors=None):
    """The trials of a plan (seed-major), the particle filters with 500 particles: what is compared does not
    depend on how many."""
    config = with_sensor_preset(load_scenario(path), sensors)
    specs = []
    for spec in plan_trials([(str(path), config)], filters, {}, seeds, duration_s):
        if resolve(spec.filter).particles:
            spec = dataclasses.replace(spec, params=dataclasses.replace(spec.params, n_particles=500),
                                       params_path="500 particles", params_hash="")
        specs.append(spec)
    return specs


def counted_run_trial(monkeypatch) -> list:
    """The calls of ``run_trial`` (the filters of one seed) and ``run_trials`` (of several: ``("seeds", seeds,
    filters)``) a campaign's worker makes from now on."""
    calls = []
    real, real_many = campaign_trial.run_trial, campaign_trial.run_trials

    def counting(config, **kwargs):
        calls.append(tuple(kwargs["filters"]))
        return real(config, **kwargs)

    def counting_many(config, filters, **kwargs):
        calls.append(("seeds", tuple(filters), tuple(next(iter(filters.values())))))
        return real_many(config, filters, **kwargs)

    monkeypatch.setattr(campaign_trial, "run_trial", counting)
    monkeypatch.setattr(campaign_trial, "run_trials", counting_many)
    return calls


@pytest.mark.parametrize("path", [OPEN, CLOSED], ids=["open_loop", "closed_loop"])
@pytest.mark.parametrize("sensors, duration_s", [(None, 0.5), ("px4_like", 0.3)])
def test_every_filter_kind_gets_in_a_task_the_row_it_gets_alone(path, sensors, duration_s, monkeypatch):
    """One task of every registered filter (the strapdown ones where the vehicle carries an IMU) and two plug-ins,
    one of which breaks down inside the trial: each row equals that trial's own run, but the timing columns. The
    task holds two seeds, one ``run_trials``: each Kalman filter one population over both seeds (open loop replaying
    their flights, closed loop flying a vehicle in each seed's wind), and a row of the second seed equals its row in
    a task of that seed alone. With the px4_like sensors (an IMU
    between control steps, a GNSS fix 0.1 s late: each filter goes back to fuse it) three GNSS fixes arrive in
    0.3 s."""
    config = with_sensor_preset(load_scenario(path), sensors)
    names = [n for n in FILTERS.names() if FILTERS[n].needs_sensor in (None, *config.sensors.names)]
    assert {"ekf", "ukf", "pf", "rpf", "rbpf", "ekf_wind", "ukf_wind", "oracle"} <= set(names)
    assert ("ekf_strapdown" in names) == (sensors == "px4_like")
    # the bootstrap PF refuses the IMU: its trials are error rows with its line, and the task runs the others
    refused = {n for n in names if refusal(n, resolve(n), config) is not None}
    assert refused == ({"pf"} if sensors == "px4_like" else set())
    seeds = range(2)
    specs = specs_of(path, [*names, CV, STOPS], seeds=seeds, sensors=sensors, duration_s=duration_s)
    calls = counted_run_trial(monkeypatch)
    t0 = time.perf_counter()
    rows = run_batch(specs)
    elapsed = time.perf_counter() - t0
    filters = tuple(s.filter for s in specs if s.seed == 0 and s.filter not in refused)
    assert calls[0] == ("seeds", (0, 1), filters)  # one run for the whole task (closed loop: a seed's other filters
    # are its run_trial)
    first = [row for row in rows if row["seed"] == 0]
    for row, own in zip(first, [run_spec(spec) for spec in specs if spec.seed == 0]):
        assert_rows_equal(row, own)
    for row, own in zip([row for row in rows if row["seed"] == 1], run_batch([s for s in specs if s.seed == 1])):
        assert_rows_equal(row, own)  # the second seed's rows: those of a task of that seed alone
    assert all(row["closed_loop"] == (path == CLOSED) for row in rows if row["filter"] not in refused)
    for row in rows:
        if row["filter"] in refused:
            assert row["status"] == "error" and "cannot fuse the imu consistently" in row["error"]
        elif row["filter"] in names:
            assert row["status"] == "complete" and row["filter_status"] == "ok", row["filter"]
        elif row["filter"] == STOPS:
            assert row["filter_status"] == "lost" and "tenth step" in row["status_detail"]
    # the data every filter of a seed shares: the seed's whole gust record, as the wind generates it
    for seed in seeds:
        expected = hashlib.sha256(gust_record(config, seed, round(duration_s / 0.01)).tobytes()).hexdigest()[:16]
        assert {row["truth_digest"] for row in rows if row["seed"] == seed and row["filter"] not in refused} == {
            expected}
    # the task's wall time shared out: every row some, together no more than the call took
    walls = [row["wall_time_s"] for row in rows]
    assert all(w > 0 for w in walls) and sum(walls) <= elapsed


def test_a_filter_that_cannot_be_built_in_a_batch_costs_only_its_own_row(monkeypatch):
    specs = specs_of(OPEN, ["ekf", FAILS, "ukf"], seeds=range(2, 3))
    calls = counted_run_trial(monkeypatch)
    rows = run_batch(specs)
    # the batch raised, so each trial ran alone, as it would have been run alone
    assert calls == [("ekf", FAILS, "ukf"), ("ekf",), (FAILS,), ("ukf",)]
    assert [row["status"] for row in rows] == ["complete", "error", "complete"]
    assert "no parts" in rows[1]["error"] and rows[1]["truth_digest"] is None
    for row, spec in zip(rows, specs):
        assert_rows_equal(row, run_spec(spec))


def test_a_campaign_row_is_its_trial_alone_whatever_the_order_or_company():
    """A batch of a resumed campaign holds only the seed's missing filters: the rows do not depend on which."""
    specs = specs_of(CLOSED, ["oracle", "ekf", "ukf"], seeds=range(5, 6))
    full = run_batch(specs)
    for part in ([specs[2]], [specs[2], specs[0]], [specs[1], specs[2]]):
        for row in run_batch(part):
            assert_rows_equal(row, full[specs.index(next(s for s in specs if s.trial_id == row["trial_id"]))])


def _spec(config, name, seed, path="a.yaml", duration_s=1.0):
    return TrialSpec(config, path, name, default_params_for(name, config), "default", seed, duration_s)


def test_tasks_hold_ten_seeds_of_a_scenario_or_fewer_to_keep_every_worker_busy():
    # the last round, one task per worker thread, in halves: a worker still busy when the others are done holds
    # at most half a task
    assert task_sizes(1000, 1, 4) == [SEEDS_PER_TASK] * 96 + [5] * 8 and SEEDS_PER_TASK == 10
    assert task_sizes(100, 1, 2) == [10] * 8 + [5] * 4
    many = task_sizes(1000, 3, 4)  # a seed-major plan interleaves the scenarios' seeds: up to 30 keys, 10 of each
    assert sum(many) == 1000 and len(many) == 40 and set(many[:-8]) == {27, 28} and set(many[-8:]) == {13, 14}
    assert task_sizes(40, 1, 4) == [5] * 8  # two tasks per worker thread
    assert task_sizes(10, 1, 2) == [3, 3, 2, 2]  # as many tasks on each worker, of sizes within one
    assert task_sizes(3, 1, 8) == [1, 1, 1] and task_sizes(0, 0, 2) == [1]
    fit = task_sizes(1000, 1, 4, most_seeds=4)  # what fits in memory
    assert sum(fit) == 1000 and max(fit) == 4 and len(fit) % 4 == 0
    config = load_scenario(OPEN)
    plan = list(plan_trials([(str(OPEN), config)], ["ekf", "ukf"], {}, range(10), 1.0))
    assert [len(task) // 2 for task in tasks(plan, keys_per_task=task_sizes(10, 1, 2))] == [3, 3, 2, 2]


def test_tasks_are_a_seeds_missing_filters():
    config = load_scenario(OPEN)
    plan = list(plan_trials([(str(OPEN), config)], ["ekf", "ukf", "pf"], {}, range(4), 1.0))
    done = {plan[0].trial_id, plan[4].trial_id, plan[6].trial_id, plan[7].trial_id, plan[8].trial_id}
    missing = [s for s in plan if s.trial_id not in done]
    got = [[(s.seed, s.filter) for s in task] for task in tasks(missing)]
    assert got == [[(0, "ukf"), (0, "pf")], [(1, "ekf"), (1, "pf")], [(3, "ekf"), (3, "ukf"), (3, "pf")]]
    two = [[(s.seed, s.filter) for s in task] for task in tasks(missing, keys_per_task=2)]
    assert two == [got[0] + got[1], got[2]]
    assert [len(t) for t in tasks(missing, unbatched={str(OPEN)})] == [1] * len(missing)
    # a filter named twice for a seed, or another duration, is another batch (run_trial takes each filter once)
    other = load_scenario(CLOSED)
    odd = [_spec(config, "ekf", 0), _spec(config, "ekf", 0), _spec(config, "ukf", 0, duration_s=2.0),
           _spec(other, "ekf", 0, path="b.yaml"), _spec(other, "ukf", 0, path="b.yaml")]
    assert [len(t) for t in tasks(odd)] == [1, 1, 1, 2]
    assert [[odd.index(s) for s in b] for b in batches(odd)] == [[0], [1], [2], [3, 4]]
    assert [len(t) for t in tasks(odd, unbatched={"a.yaml"})] == [1, 1, 1, 2]


def test_each_trial_of_a_task_is_stored_as_its_own_file(tmp_path):
    """Through a cluster: the rows of a task of two seeds go to the store one file per trial, and the rows are the
    trials' own (a campaign resumed with part of a seed stored runs only the missing filters of that seed)."""
    from distributed import Client, LocalCluster

    from quadsim.campaign import TrialStore, run_campaign

    specs = specs_of(OPEN, ["ekf", "ukf", CV], seeds=range(2), duration_s=0.5)
    store = TrialStore(tmp_path / "c")
    store.save(run_spec(specs[1]))  # seed 0's ukf was stored by an earlier run
    before = store.path(specs[1].trial_id).read_bytes()
    with LocalCluster(n_workers=1, processes=False, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        outcome = run_campaign(specs, store, client, keys_per_task=2)  # one task of both seeds
    assert (outcome.n_done_before, outcome.n_run, outcome.failures) == (1, 5, {})
    assert store.finished() == {s.trial_id for s in specs}
    assert store.path(specs[1].trial_id).read_bytes() == before
    for spec in specs:
        assert store.load(spec.trial_id).keys() == (own := finite_or_none(run_spec(spec))).keys()
        stored = store.load(spec.trial_id)
        assert {k: v for k, v in stored.items() if k not in TIMING_COLUMNS} == {
            k: v for k, v in own.items() if k not in TIMING_COLUMNS}, spec.filter


def test_a_task_holds_the_seeds_whose_trials_fit_in_memory_together():
    from quadsim.experiment.memory import MEMORY_SHARE, check_memory, seeds_that_fit

    config = load_scenario(OPEN)
    params = {name: default_params_for(name, config) for name in ("ekf", "ukf", "pf")}
    one = check_memory(config, 6000, params, available_bytes=2**62)  # a seed's trials, one truth
    available = int(3.5 * one / MEMORY_SHARE)
    assert seeds_that_fit(config, 6000, params, 10, available_bytes=available) == 3
    assert seeds_that_fit(config, 6000, params, 2, available_bytes=available) == 2
    assert seeds_that_fit(config, 6000, params, 10, available_bytes=int(0.5 * one / MEMORY_SHARE)) == 1


def test_a_scenario_whose_batch_would_not_fit_in_memory_runs_its_trials_one_by_one(monkeypatch):
    import quadsim.experiment.memory as memory
    from quadsim.campaign.command import batch_fits
    from quadsim.experiment.memory import MEMORY_SHARE, check_memory

    config = load_scenario(OPEN)
    params = {name: default_params_for(name, config) for name in ("ekf", "ukf", "pf")}
    n = 500_000
    single = max(check_memory(config, n, {name: p}, available_bytes=2**62) for name, p in params.items())
    batch = check_memory(config, n, params, available_bytes=2**62)
    assert single < batch
    monkeypatch.setattr(memory, "available_memory_bytes", lambda: int((single + batch) / 2 / MEMORY_SHARE))
    assert not batch_fits(config, n, params)
    assert all(batch_fits(config, n, {name: p}) for name, p in params.items())
    monkeypatch.setattr(memory, "available_memory_bytes", lambda: int(2 * batch / MEMORY_SHARE))
    assert batch_fits(config, n, params)
