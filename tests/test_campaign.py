"""``python -m quadsim.campaign``: the cluster gives the serial results, a killed campaign resumes without losing or
repeating a trial, and bad input or an unreachable scheduler ends in one line with exit status 2."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from quadsim.campaign import (TIMING_COLUMNS, TrialStore, dask_client, flatten_metrics, load_params, plan_trials,
                              run_campaign)
from quadsim.config import CONFIG_DIR, load_scenario
from quadsim.run import metrics_dict
from quadsim.trial import run_trial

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
    args = ["--filters", "ekf,ukf", "--seeds", "4", "--duration", "20", "--config", CAT5, "--out", out]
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
    assert 2 <= len(before) < 8, "the campaign should have been killed part-way"
    assert not (out / "trials.parquet").exists()

    resumed = campaign_cli(*args)
    assert resumed.returncode == 0, resumed.stderr
    assert f"8 trials: {len(before)} done before, {8 - len(before)} run now, 0 failed" in resumed.stdout
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in trials.glob("*.json")}
    assert len(after) == 8
    assert all(after[name] == stamp for name, stamp in before.items())  # finished trials were not run again
    table = pd.read_parquet(out / "trials.parquet")
    assert len(table) == 8 and table.trial_id.is_unique
    assert sorted(zip(table.seed, table["filter"])) == sorted((s, f) for s in range(4) for f in ("ekf", "ukf"))
    assert (out / "report.md").is_file() and (out / "rmse_position.png").is_file()

    # A lost trial file (or a temporary file left by a crash mid-write) costs exactly that trial.
    lost = sorted(after)[3]
    (trials / lost).unlink()
    (trials / f".{lost}.partial").write_text("{ half a fi")
    again = campaign_cli(*args)
    assert again.returncode == 0, again.stderr
    assert "8 trials: 7 done before, 1 run now, 0 failed" in again.stdout
    final = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in trials.glob("*.json")}
    assert final.keys() == after.keys()
    assert all(final[name] == after[name] for name in after if name != lost)
    assert json.loads(final[lost][1])["trial_id"] == lost.removesuffix(".json")


def test_scheduler_address_sends_the_trials_to_that_cluster(tmp_path):
    # The command must pickle its tasks as quadsim.campaign.*, importable on a scheduler that is not its own.
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, processes=True, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        result = campaign_cli("--filters", "ekf", "--seeds", "2", "--duration", "1", "--config", CAT5,
                              "--scheduler", cluster.scheduler_address, "--out", tmp_path / "c")
        worker_pids = set(client.run(os.getpid).values())
    assert result.returncode == 0, result.stderr
    assert "2 trials: 0 done before, 2 run now, 0 failed" in result.stdout
    table = pd.read_parquet(tmp_path / "c" / "trials.parquet")
    assert {int(w.rsplit(":", 1)[1]) for w in table.worker} == worker_pids
    assert (table.status == "complete").all()


def test_unreachable_scheduler_is_one_line_and_exit_2(tmp_path):
    t0 = time.monotonic()
    result = campaign_cli("--filters", "ekf", "--seeds", "1", "--duration", "1", "--scheduler", "tcp://127.0.0.1:1",
                          "--out", tmp_path / "c", timeout=60)
    assert time.monotonic() - t0 < 30
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "tcp://127.0.0.1:1" in lines[0] and "scheduler" in lines[0]
    assert not (tmp_path / "c" / "trials").exists()


@pytest.mark.parametrize("args, words", [
    (["--filters", "ekf,kalman", "--seeds", "2"], ["kalman"]),
    (["--filters", "ekf", "--seeds", "0"], ["--seeds", "0"]),
    (["--filters", "ekf", "--seeds", "2", "--params", f"ukf={CONFIG_DIR / 'filters/paper_ukf_j1.yaml'}"],
     ["ukf", "--filters"]),
    (["--filters", "ekf", "--seeds", "2", "--config", "configs/no_such.yaml"], ["no_such.yaml"]),
])
def test_bad_input_is_one_line_and_exit_2(args, words, tmp_path):
    result = campaign_cli(*args, "--out", tmp_path / "c")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert all(w in lines[0] for w in words), lines[0]
    assert re.match(r"python -m quadsim\.campaign: error: ", lines[0])
