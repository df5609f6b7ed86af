"""``python -m quadsim.campaign``: the cluster gives the serial results, a killed campaign resumes without losing or
repeating a trial, Ctrl-C and SIGTERM stop it cleanly, a lost worker is reported, and bad input (a campaign too big
to plan, among others) or an unreachable scheduler ends in one line with exit status 2."""

import hashlib
import itertools
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quadsim.campaign import (MAX_TRIALS, TIMING_COLUMNS, TrialSpec, TrialStore, code_digest, dask_client,
                              digest_of_code, flatten_metrics, load_params, params_hash, plan_trials, run_campaign, run_spec,
                              scenario_hash)
from quadsim.config import CONFIG_DIR, MODEL_PATH
from quadsim.loading import load_scenario
from quadsim.run import metrics_dict
from quadsim.experiment.trial import run_trial
from quadsim.experiment.vehicles import gust_record
from quadsim.filters import default_filter_params
from tests.test_outputs import interruptible

CAT5 = CONFIG_DIR / "hurricane_cat5.yaml"


@pytest.fixture
def small_pf(tmp_path):
    path = tmp_path / "pf200.yaml"
    path.write_text("filter: pf\nn_particles: 200\n")
    return path


def campaign_cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "quadsim.campaign", *map(str, args), "--no-progress"],
                          capture_output=True, text=True, timeout=timeout)


def test_cluster_trials_equal_serial_trials(tmp_path, small_pf):
    config = load_scenario(CAT5)
    specs = plan_trials([(str(CAT5), config)], ["ukf", "pf"], load_params([str(small_pf)], ["ukf", "pf"]),
                        range(2), 2.0)
    assert len(specs) == 4
    store = TrialStore(tmp_path / "campaign")
    with dask_client(None, workers=2) as client:
        outcome = run_campaign(specs, store, client)
    assert (outcome.n_run, outcome.failures) == (4, {})
    table = store.table(specs)
    assert table.worker.nunique() == 2  # both worker processes took trials

    truths = {}
    for spec, row in zip(specs, table.to_dict("records")):
        serial = run_trial(config, seed=spec.seed, duration_s=2.0, filters={spec.filter: spec.params})
        expected = flatten_metrics(metrics_dict(serial, 2.0), spec.filter)
        for key, value in expected.items():
            if key not in TIMING_COLUMNS:
                assert row[key] == value, (spec.trial_id, key)
        if spec.filter == "pf":
            assert row["n_particles"] == 200
        else:
            assert pd.isna(row["n_particles"])
        truths.setdefault(spec.seed, []).append((serial.truth.state, serial.measurement, row["truth_digest"]))
    # The truth and measurements of a seed do not depend on the filter: the campaign's pairing is sound.
    for (state_a, meas_a, digest_a), (state_b, meas_b, digest_b) in truths.values():
        np.testing.assert_array_equal(state_a, state_b)
        np.testing.assert_array_equal(meas_a, meas_b)
        assert digest_a == digest_b
    assert truths[0][0][2] != truths[1][0][2]


def test_killed_campaign_resumes_without_losing_or_repeating_a_trial(tmp_path):
    out = tmp_path / "campaign"
    # tasks hold several seeds (four tasks of two here, two per worker), so that the kill lands between them
    args = ["--filter", "ekf,ukf", "--seeds", "8", "--duration", "2", "--config", CAT5, "--out", out]
    trials = out / "trials"
    proc = subprocess.Popen([sys.executable, "-m", "quadsim.campaign", *map(str, args), "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while len(list(trials.glob("*.json"))) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the command and its worker processes, as a crash would
        proc.wait()
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in trials.glob("*.json")}
    assert 2 <= len(before) < 16, "the campaign should have been killed part-way"
    assert not (out / "trials.parquet").exists()

    # resumed in this process (the kill needed a process of its own; the resumption needs only the command)
    resumed = run_command("quadsim.campaign", *args, "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    assert f"16 trials: {len(before)} done before, {16 - len(before)} run now, 0 failed" in resumed.stdout
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in trials.glob("*.json")}
    assert len(after) == 16
    assert all(after[name] == stamp for name, stamp in before.items())  # finished trials were not run again
    table = pd.read_parquet(out / "trials.parquet")
    assert len(table) == 16 and table.trial_id.is_unique
    assert sorted(zip(table.seed, table["filter"])) == sorted((s, f) for s in range(8) for f in ("ekf", "ukf"))
    assert (out / "report.md").is_file() and (out / "rmse_position.png").is_file()

    # A lost trial file (or a temporary file left by a crash mid-write) costs exactly that trial.
    lost = sorted(after)[3]
    (trials / lost).unlink()
    (trials / f".{lost}.partial").write_text("{ half a fi")
    again = run_command("quadsim.campaign", *args, "--workers", "1", "--no-progress")
    assert again.returncode == 0, again.stderr
    assert "16 trials: 15 done before, 1 run now, 0 failed" in again.stdout
    final = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in trials.glob("*.json")}
    assert final.keys() == after.keys()
    assert all(final[name] == after[name] for name in after if name != lost)
    assert json.loads(final[lost][1])["trial_id"] == lost.removesuffix(".json")


def test_scheduler_address_sends_the_trials_to_that_cluster(tmp_path):
    # The command must pickle its tasks as quadsim.campaign.*, importable on a scheduler that is not its own.
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, processes=True, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        result = campaign_cli("--filter", "ekf", "--seeds", "2", "--duration", "1", "--config", CAT5,
                              "--scheduler", cluster.scheduler_address, "--out", tmp_path / "c")
        worker_pids = set(client.run(os.getpid).values())
    assert result.returncode == 0, result.stderr
    assert "2 trials: 0 done before, 2 run now, 0 failed" in result.stdout
    table = pd.read_parquet(tmp_path / "c" / "trials.parquet")
    assert {int(w.rsplit(":", 1)[1]) for w in table.worker} == worker_pids
    assert (table.status == "complete").all()


def test_unreachable_scheduler_is_one_line_and_exit_2(tmp_path):
    t0 = time.monotonic()
    result = campaign_cli("--filter", "ekf", "--seeds", "1", "--duration", "1", "--scheduler", "tcp://127.0.0.1:1",
                          "--out", tmp_path / "c", timeout=60)
    assert time.monotonic() - t0 < 30
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "tcp://127.0.0.1:1" in lines[0] and "scheduler" in lines[0]
    assert not (tmp_path / "c" / "trials").exists()


@pytest.mark.parametrize("args, words", [
    (["--filter", "ekf,kalman", "--seeds", "2"], ["kalman"]),
    (["--filter", "ekf", "--seeds", "0"], ["--seeds", "0"]),
    (["--filter", "ekf", "--seeds", "2", "--params", f"ukf={CONFIG_DIR / 'filters/paper_ukf_j1.yaml'}"],
     ["ukf", "--filter"]),
    (["--filter", "ekf", "--seeds", "2", "--config", "configs/no_such.yaml"], ["no_such.yaml"]),
])
def test_bad_input_is_one_line_and_exit_2(args, words, tmp_path):
    result = campaign_cli(*args, "--out", tmp_path / "c")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert all(w in lines[0] for w in words), lines[0]
    assert re.match(r"python -m quadsim\.campaign: error: ", lines[0])


# --- planning ------------------------------------------------------------------------------------------------


def test_a_plan_is_lazy_and_its_trial_ids_are_those_of_hand_built_trials():
    config = load_scenario(CAT5)
    t0 = time.perf_counter()
    plan = plan_trials([(str(CAT5), config)], ["ekf", "ukf"], {}, range(10**8), 1.0)
    assert len(plan) == 2 * 10**8
    first = list(itertools.islice(plan, 3))
    assert time.perf_counter() - t0 < 5  # nothing proportional to the number of seeds
    assert [(s.seed, s.filter) for s in first] == [(0, "ekf"), (0, "ukf"), (1, "ekf")]
    # The plan hashes each scenario and parameter set once; the ids are those a hand-built spec computes (and
    # those of earlier versions: the formula is unchanged, so existing stores resume).
    spec = first[2]
    by_hand = TrialSpec(config=config, config_path=str(CAT5), filter="ekf", params=spec.params,
                        params_path="default", seed=1, duration_s=1.0)
    assert by_hand.trial_id == spec.trial_id and by_hand.describe() == spec.describe()
    key = hashlib.sha256(json.dumps([scenario_hash(config), params_hash(spec.params), "ekf", 1, "1.0"],
                                    sort_keys=True).encode()).hexdigest()[:12]
    assert spec.trial_id == f"{config.name}_ekf_seed1_{key}"


def test_a_huge_campaign_is_refused_at_once_naming_the_option(tmp_path):
    t0 = time.monotonic()
    result = campaign_cli("--filter", "ekf,ukf,pf", "--seeds", "100000000", "--out", tmp_path / "c", timeout=60)
    assert time.monotonic() - t0 < 15  # interpreter start-up only: no planning, no cluster
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert "--seeds 100000000" in lines[0] and "300000000 trials" in lines[0] and str(MAX_TRIALS) in lines[0]
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("make_out, words", [
    (lambda tmp: (tmp / "afile").write_text("x") and tmp / "afile", ["--out", "afile", "is a file"]),
    (lambda tmp: CONFIG_DIR / "campaign_out", ["--out", "configs"]),
])
def test_out_must_be_a_directory_outside_the_shipped_configs(tmp_path, make_out, words):
    out = make_out(tmp_path)
    result = campaign_cli("--filter", "ekf", "--seeds", "1", "--duration", "1", "--out", out)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), result.stderr
    assert not (CONFIG_DIR / "campaign_out").exists()


# --- rows ----------------------------------------------------------------------------------------------------


def _metrics(**top) -> dict:
    f = {"rmse": {"p_n": 0.1}, "rmse_position": 0.2, "nees_mean": 6.0, "nees_bounds_95": [5.0, 7.0],
         "nis_mean": 2.0, "nis_bounds_95": [1.5, 2.5], "cost_j1": 1.0, "cost_j2": 2.0,
         "step_time_us": {"median": 10.0, "p95": 12.0}, "degenerate_updates": 0, "underflow_updates": 0}
    f |= top.pop("filter", {})
    return {"measurement_rmse": {"p_n": 0.3, "h": 0.4}, "filters": {"ekf": f}} | top


def test_flatten_metrics_reads_the_statuses_when_present_and_defaults_otherwise():
    before = flatten_metrics(_metrics(status="complete"), "ekf")
    assert (before["status"], before["crash_time_s"], before["filter_status"], before["status_detail"]) == (
        "complete", None, "ok", None)
    assert flatten_metrics(_metrics(status="non-finite state"), "ekf")["status"] == "nonfinite"
    after = flatten_metrics(_metrics(status="crashed", crash_time_s=4.5,
                                     filter={"status": "lost", "status_detail": "error above 37 sigma"}), "ekf")
    assert (after["status"], after["crash_time_s"], after["filter_status"], after["status_detail"]) == (
        "crashed", 4.5, "lost", "error above 37 sigma")


def test_flatten_metrics_gives_the_flight_of_a_closed_loop_trial():
    assert flatten_metrics(_metrics(status="complete"), "ekf")["closed_loop"] is False
    flight = {"status": "crashed", "status_detail": "ground", "simulated_s": 12.001, "crash_time_s": 12.0004,
              "saturation_fraction": 0.25, "pitch_min_rad": -0.5, "pitch_max_rad": 0.4, "effort_thrust_rms_n": 3.0,
              "effort_torque_rms_nm": 0.2, "tracking_rmse": {"p_n": 0.3, "h": 0.4}, "tracking_rmse_position": 0.5,
              "tracking_p95": 0.8, "tracking_max": 1.1}
    row = flatten_metrics(_metrics(status="crashed", crash_time_s=12.0004, filter={"flight": flight}), "ekf")
    assert row["closed_loop"] is True
    assert (row["tracking_rmse_position"], row["tracking_rmse_p_n"], row["tracking_rmse_h"], row["tracking_p95"],
            row["tracking_max"]) == (0.5, 0.3, 0.4, 0.8, 1.1)
    assert row["flight_time_s"] == 12.0004  # a crash: aloft until the touchdown
    assert (row["saturation_fraction"], row["pitch_min_rad"], row["pitch_max_rad"]) == (0.25, -0.5, 0.4)
    flight |= {"status": "complete", "simulated_s": 60.0, "crash_time_s": None}
    assert flatten_metrics(_metrics(filter={"flight": flight}), "ekf")["flight_time_s"] == 60.0


def test_closed_loop_rows_pair_by_the_whole_gust_record_whenever_a_vehicle_lands():
    """Closed loop each filter flies its own vehicle: the data they share is the seed's gust record, digested whole
    (a vehicle that crashes has flown only part of it, and its own truth's gusts stop there)."""
    config = load_scenario(CONFIG_DIR / "hold_cat5.yaml")
    params = default_filter_params(config)
    rows = [run_spec(TrialSpec(config, "hold_cat5.yaml", name, params, "default", 3, 2.0)) for name in ("oracle", "ekf")]
    expected = hashlib.sha256(gust_record(config, 3, 200).tobytes()).hexdigest()[:16]
    assert rows[0]["truth_digest"] == rows[1]["truth_digest"] == expected
    other = run_spec(TrialSpec(config, "hold_cat5.yaml", "oracle", params, "default", 4, 2.0))
    assert other["truth_digest"] != expected


def test_a_closed_loop_campaign_reports_its_flight_envelope(tmp_path):
    out = tmp_path / "envelope"
    config = CONFIG_DIR / "hold_cat5.yaml"
    result = campaign_cli("--filter", "oracle,ekf", "--seeds", "2", "--duration", "2", "--config", config,
                          "--workers", "1", "--out", out)
    assert result.returncode == 0, result.stderr
    table = pd.read_parquet(out / "trials.parquet")
    assert table.closed_loop.all() and (table.controller == "cascade").all()
    scenario = load_scenario(config)
    for row in table.itertuples():
        serial = run_trial(scenario, seed=int(row.seed), duration_s=2.0,
                           filters={row.filter: default_filter_params(scenario)})
        assert row.tracking_rmse_position == serial.flights[row.filter].score["tracking_rmse_position"]
        assert row.flight_time_s == serial.flights[row.filter].truth.time_s[-1] == 2.0
    text = (out / "report.md").read_text()
    assert "## The flight envelope" in text and (out / "envelope.png").is_file()
    assert "| hold_cat5 | 70 | oracle | 2 / 2 | 100% [34%, 100%] |" in text  # Wilson, 2 of 2


def test_code_digest_covers_subpackages_and_skips_the_excluded_modules(tmp_path):
    for rel in ("quadsim/__init__.py", "quadsim/sim.py", "quadsim/report.py", "quadsim/world/terrain.py",
                "quadsim/pages/plots.py", "estimators/ekf.py", "model/quad.xml"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(f"# {rel}\n")
    model = tmp_path / "model/quad.xml"

    def digest():
        return digest_of_code(tmp_path, model, excluded={"quadsim/report.py", "quadsim/pages/"})

    first = digest()
    (tmp_path / "quadsim/report.py").write_text("# edited\n")
    assert digest() == first  # an excluded module
    (tmp_path / "quadsim/pages/plots.py").write_text("# edited\n")
    assert digest() == first  # a module of an excluded folder
    (tmp_path / "quadsim/world/terrain.py").write_text("# edited\n")
    assert digest() != first  # a subpackage's module counts
    second = digest()
    (tmp_path / "quadsim/world/__pycache__").mkdir()
    (tmp_path / "quadsim/world/__pycache__/terrain.cpython-311.pyc").write_bytes(b"\0")
    assert digest() == second
    assert code_digest() == digest_of_code(MODEL_PATH.parents[1], MODEL_PATH)


# --- interruptions and lost workers --------------------------------------------------------------------------


def _live_processes_in_group(pgid: int) -> list[int]:
    """Processes of a process group that are still running (zombies waiting to be reaped do not count)."""
    live = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            live.append(int(stat.parent.name))
    return live


def _start_campaign(out):
    args = ["--filter", "ekf", "--seeds", "40", "--duration", "1", "--config", CAT5, "--out", out, "--no-progress"]
    return subprocess.Popen([sys.executable, "-m", "quadsim.campaign", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=interruptible)


def _finish(proc, timeout=60):
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise


def _wait_gone(pgid: int, timeout=10.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while (live := _live_processes_in_group(pgid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return live


def test_ctrl_c_stops_with_one_line_and_130_keeping_the_finished_trials(tmp_path):
    out = tmp_path / "c"
    proc = _start_campaign(out)
    # a seed's filters finish together, as one batch: on a loaded machine the first may take a while
    deadline = time.monotonic() + 180
    while not list((out / "trials").glob("*.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the command and its worker processes
    stdout, stderr = _finish(proc)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "Error" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert lines[-1] == "python -m quadsim.campaign: interrupted; nothing half-written was kept", stderr
    assert len([line for line in lines if line.strip()]) == 2  # the start-up summary and that line
    files = sorted((out / "trials").iterdir())
    assert files and all(f.suffix == ".json" for f in files)  # no partial file left behind
    rows = [json.loads(f.read_text()) for f in files]
    assert all(row["status"] == "complete" for row in rows)
    assert f"{len(files)} of 40 trials are in {out / 'trials'}" in stdout
    assert not _wait_gone(proc.pid)  # no worker process outlives the command


@pytest.mark.parametrize("signum, to_group, status, word", [
    (signal.SIGINT, True, 130, "interrupted"),  # Ctrl-C: the command and its worker processes
    (signal.SIGTERM, False, 143, "terminated"),  # `kill`: the command only
])
def test_a_signal_while_the_cluster_starts_stops_cleanly(tmp_path, signum, to_group, status, word):
    proc = _start_campaign(tmp_path / "c")
    # The start-up line is written before the cluster starts: signal while it starts (workers being spawned).
    assert "running 40 on 2 local worker processes" in proc.stderr.readline()
    time.sleep(1.5)
    (os.killpg if to_group else os.kill)(proc.pid, signum)
    stdout, stderr = _finish(proc)
    assert proc.returncode == status, stderr
    assert "Traceback" not in stderr and stderr.strip().splitlines() == [
        f"python -m quadsim.campaign: {word}; nothing half-written was kept"], stderr
    assert not _wait_gone(proc.pid)


def test_a_lost_worker_is_reported_and_its_trial_run_again(tmp_path, capsys):
    config = load_scenario(CAT5)
    specs = plan_trials([(str(CAT5), config)], ["ekf"], {}, range(4), 3.0)
    store = TrialStore(tmp_path / "c")
    with dask_client(None, workers=2) as client:
        pids = client.run(os.getpid)

        def kill_a_busy_worker():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                busy = sorted(w for w, keys in client.processing().items() if keys)
                if busy:
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    return
                time.sleep(0.02)

        killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
        killer.start()
        outcome = run_campaign(specs, store, client)
        killer.join()
        client.wait_for_workers(2, timeout=60)
        # The replacement worker, too, ignores Ctrl-C (the campaign handles it).
        masks = client.run(lambda: int(next(line for line in open(f"/proc/{os.getpid()}/status")
                                            if line.startswith("SigIgn")).split()[1], 16))
    assert (outcome.n_run, outcome.failures) == (4, {})
    assert len(outcome.lost_workers) == 1 and outcome.retried
    assert set(outcome.retried) <= store.finished()
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"python -m quadsim.campaign: worker {outcome.lost_workers[0]} was lost; trial {t}, running or "
                     "queued there, runs again" for t in outcome.retried]
    assert len(masks) == 2 and all(mask & (1 << (signal.SIGINT - 1)) for mask in masks.values())


# --- defaults, shared options, one campaign per --out ----------------------------------------------------------

from quadsim.campaign import campaign_filters, plugin_digest  # noqa: E402
from quadsim.cli import MAX_SEED  # noqa: E402
from quadsim.config import with_sensor_preset  # noqa: E402
from quadsim.filters import estimator_names  # noqa: E402
from quadsim.report import code_versions, earlier_scenario_versions  # noqa: E402
from tests.conftest import run_command  # noqa: E402


def one_line(result, *words):
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert re.match(r"python -m quadsim\.campaign: error: ", lines[0]), lines[0]
    assert all(w in lines[0] for w in words), lines[0]
    return lines[0]


def test_the_default_filters_are_those_every_scenario_can_run():
    paper = load_scenario(CAT5)
    px4 = with_sensor_preset(paper, "px4_like")
    default = campaign_filters(None, [(str(CAT5), paper)])
    assert default == list(estimator_names(paper)) and "ekf" in default
    assert not any("strapdown" in name for name in default)  # the strapdown filters predict with an IMU
    with_imu = campaign_filters(None, [("px4", px4)])
    assert {"ekf_strapdown", "ukf_strapdown"} <= set(with_imu) and "oracle" not in with_imu
    assert "pf" in default and "pf" not in with_imu  # the bootstrap PF refuses the IMU (quadsim.filters.refusal)
    both = [name for name in default if name != "pf"]
    assert campaign_filters(None, [(str(CAT5), paper), ("px4", px4)]) == both  # what both can run


def test_the_default_campaign_plans_on_its_default_scenario(tmp_path):
    # Everything up to the cluster runs (scenario, default filters, their parameters, the memory check); the
    # file given as --out then stops it, so no trial runs.
    (tmp_path / "afile").write_text("x")
    one_line(run_command("quadsim.campaign", "--seeds", "1", "--out", tmp_path / "afile"), "--out", "is a file")


def test_a_filter_the_scenario_cannot_run_is_named_with_the_option(tmp_path):
    line = one_line(run_command("quadsim.campaign", "--filter", "ekf,ukf_strapdown", "--seeds", "1",
                                "--out", tmp_path / "c"),
                    "--filter", "'ukf_strapdown'", "needs an imu", "hurricane_cat5.yaml", "--sensors px4_like")
    assert "'strapdown'" not in line
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("module, extra", [("quadsim.run", []), ("quadsim.tune", ["--filter", "ekf"]),
                                           ("quadsim.campaign", ["--seeds", "1"])])
@pytest.mark.parametrize("seed", [str(2**63), "-1", str(10**30)])
def test_every_command_bounds_its_seed_the_same(tmp_path, module, extra, seed):
    result = run_command(module, *extra, "--seed", seed, "--no-progress")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert "--seed" in line and seed in line and f"2^63-1 = {MAX_SEED}" in line


def test_the_last_seeds_of_a_campaign_stay_within_the_bound(tmp_path):
    one_line(run_command("quadsim.campaign", "--seeds", "2", "--seed", str(MAX_SEED), "--out", tmp_path / "c"),
             "--seed", "--seeds 2", str(MAX_SEED + 1), "2^63-1")


@pytest.mark.parametrize("old, new", [("--filters", "--filter"), ("--first-seed", "--seed")])
def test_campaign_options_are_named_as_in_run_and_tune(tmp_path, old, new):
    value = "ekf" if new == "--filter" else "3"
    one_line(run_command("quadsim.campaign", "--seeds", "1", old, value, "--out", tmp_path / "c"), old)
    assert new in run_command("quadsim.campaign", "--help").stdout


def test_campaign_help_names_every_default_and_explains_every_option():
    from quadsim.campaign import build_parser

    text = run_command("quadsim.campaign", "--help").stdout
    assert "runs/campaign" in text and "hurricane_cat5.yaml" in text
    for action in build_parser()._actions:
        if action.dest != "help":
            assert action.help and ("default" in action.help or action.required), action.dest


def test_a_second_campaign_into_the_same_out_is_refused_in_one_line(tmp_path):
    out = tmp_path / "c"
    store = TrialStore(out)
    with store.locked("test"):
        result = run_command("quadsim.campaign", "--filter", "ekf", "--seeds", "1", "--duration", "0.1",
                             "--config", CAT5, "--out", out, "--workers", "1000", "--no-progress")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    warning, error = result.stderr.strip().splitlines()
    # more workers than cores: one line, and the campaign runs on as many workers as there are cores
    assert re.fullmatch(r"python -m quadsim\.campaign: warning: --workers 1000 is more than the \d+ cores? this "
                        r"process may use; running \d+ workers?", warning), warning
    assert f"--out {out} is in use by another campaign (pid {os.getpid()} on " in error
    assert not (out / "trials").exists()
    with store.locked("test"):  # released: the next campaign takes it
        pass


def _row(trial_id, **fields):
    return {"trial_id": trial_id, "scenario": "hurricane_cat5", "filter": "ekf", "seed": 0, "status": "complete",
            "duration_s": 1.0, "w20_mps": 70.0, "config_hash": "new", "code_digest": "abc"} | fields


def test_plug_in_rows_are_one_version_of_the_code_until_either_changes():
    frame = pd.DataFrame([_row("a"), _row("b", seed=1), _row("c", filter="m:F", code_digest="abc+p1"),
                          _row("d", filter="m:F", seed=1, code_digest="abc+p1")])
    assert code_versions(frame) == 1
    frame.loc[3, "code_digest"] = "abc+p2"  # the plug-in's module was edited between the runs
    assert code_versions(frame) == 2
    frame.loc[3, "code_digest"], frame.loc[1, "code_digest"] = "abc+p1", "xyz"  # the package was
    assert code_versions(frame) == 2
    # a plug-in is fingerprinted by its module's source, the same in every process
    cv = "examples.cv_filter:ConstantVelocityKF"
    source = (Path(__file__).resolve().parents[1] / "examples" / "cv_filter.py").read_bytes()
    assert plugin_digest(cv) == hashlib.sha256(source).hexdigest()[:12]


def test_trials_of_an_earlier_version_of_a_scenario_are_noted(tmp_path):
    store = TrialStore(tmp_path / "c")
    for row in (_row("hurricane_cat5_ekf_seed0_aaa"), _row("hurricane_cat5_ekf_seed0_old", config_hash="old"),
                _row("hurricane_cat5_ekf_seed1_old", seed=1, config_hash="old"),
                _row("other_ekf_seed0_old", scenario="other", config_hash="old")):
        store.save(row)
    counts = earlier_scenario_versions(store.trials_dir, {"hurricane_cat5": "new"}, {"hurricane_cat5_ekf_seed0_aaa"})
    assert counts == {"hurricane_cat5": 2}
    frame = pd.DataFrame([_row("hurricane_cat5_ekf_seed0_aaa")])
    frame.to_parquet(tmp_path / "c" / "trials.parquet")
    result = run_command("quadsim.report", "--out", tmp_path / "c")
    assert result.returncode == 0, result.stderr
    assert ("2 trials were computed with an earlier version of scenario hurricane_cat5"
            in (tmp_path / "c" / "report.md").read_text())


def test_a_stored_trial_beyond_the_seed_bound_does_not_break_a_later_table(tmp_path):
    config = load_scenario(CAT5)
    specs = plan_trials([(str(CAT5), config)], ["ekf"], {}, range(1), 1.0)
    store = TrialStore(tmp_path / "c")
    # a seed beyond the bound, as a file from elsewhere may hold
    store.save(_row("hurricane_cat5_ekf_seed18446744073709551616_abc", seed=2**64))
    (spec,) = specs
    store.save(_row(spec.trial_id))
    frame = store.table(specs)
    assert list(frame.trial_id) == [spec.trial_id]
    assert pd.read_parquet(store.write_table(specs, frame)).seed.tolist() == [0]
    # a stored file that is not a trial is named in one message, not a JSON traceback
    store.path(spec.trial_id).write_text("{not json")
    with pytest.raises(ValueError, match=re.escape(f"{spec.trial_id}.json is not a stored trial")):
        store.table(specs)
