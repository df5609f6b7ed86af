"""The main job, ``python -m quadsim.run``: filters against MuJoCo truth, the table, the metrics file, the recording."""

import json
from pathlib import Path

import numpy as np
import pytest

from quadsim.config import CONFIG_DIR
from quadsim.loading import load_filter_params, load_scenario
from quadsim.experiment.metrics import metrics_dict
from quadsim.experiment.record import read_scalars
from quadsim.experiment.trial import run_trial
from quadsim.filters import default_filter_params, default_params_for
from quadsim.filters import estimator_names
from tests.conftest import run_command

STATES = ("p_n", "h", "u", "w", "theta", "q")


def run_cli(*args):
    return run_command("quadsim.run", *args, "--no-progress")


@pytest.fixture(scope="module")
def all_filters_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    result = run_cli("--filter", "all", "--duration", "5", "--seed", "3", "--out", str(out / "all.rrd"),
                     "--metrics", str(out / "metrics.json"))
    assert result.returncode == 0, result.stderr
    return out, result


def test_paper_scenario_defaults_beat_the_raw_measurements():
    # 60 s of the paper's Category 5 case, seed 0: the filters must do better than the sensor they filter.
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    params = default_filter_params(config)
    result = run_trial(config, seed=0, duration_s=60.0, filters={"ekf": params, "ukf": params})
    raw = result.measurement_rmse
    for name in ("ekf", "ukf"):
        rmse = result.scores[name].rmse
        assert rmse[0] < raw[0] and rmse[1] < raw[1], (name, rmse[:2], raw)


def test_same_seed_same_result_other_seed_differs():
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    params = default_filter_params(config).replace(n_particles=500)
    filters = {"ekf": params, "pf": params}
    a = run_trial(config, seed=11, duration_s=2.0, filters=filters)
    b = run_trial(config, seed=11, duration_s=2.0, filters=filters)
    c = run_trial(config, seed=12, duration_s=2.0, filters=filters)
    for name in filters:
        np.testing.assert_array_equal(a.filters[name].x, b.filters[name].x)
        np.testing.assert_array_equal(a.filters[name].P, b.filters[name].P)
        assert a.scores[name].cost_j1 == b.scores[name].cost_j1
        assert not np.array_equal(a.filters[name].x, c.filters[name].x)
    np.testing.assert_array_equal(a.measurement, b.measurement)


def test_recording_is_deterministic(tmp_path):
    paths = []
    for i in range(2):
        path = tmp_path / f"r{i}.rrd"
        assert run_cli("--filter", "ekf", "--duration", "1", "--seed", "5", "--out", str(path)).returncode == 0
        paths.append(path)
    a, b = (read_scalars(p) for p in paths)
    assert a.keys() == b.keys()
    for entity in a:
        np.testing.assert_array_equal(a[entity][1], b[entity][1])


def test_recording_holds_every_spec_entity(all_filters_run):
    out, _ = all_filters_run
    series = read_scalars(out / "all.rrd")
    expected = [f"/truth/{s}" for s in STATES] + ["/measurement/p_n", "/measurement/h"]
    expected += ["/wind/u_g", "/wind/w_g", "/wind/force/x", "/wind/force/z"]
    for f in ("ekf", "ukf", "pf", "rpf"):
        expected += [f"/estimate/{f}/{s}" for s in STATES] + [f"/estimate/{f}/std/{s}" for s in STATES]
        expected += [f"/error/{f}/p_n", f"/error/{f}/h", f"/consistency/{f}/nees", f"/consistency/{f}/nis"]
    missing = [e for e in expected if e not in series]
    assert not missing
    assert len(series["/estimate/ukf/h"][0]) == 500
    assert np.all(series["/estimate/ekf/std/p_n"][1] > 0)
    # the error series is estimate minus truth, sample by sample
    np.testing.assert_allclose(series["/error/ukf/h"][1],
                               series["/estimate/ukf/h"][1] - series["/truth/h"][1][1:], atol=1e-12)
    import rerun as rr

    entities = {chunk.entity_path for chunk in rr.chunk.RrdReader(str(out / "all.rrd")).stream()}
    assert {"/world/truth/body", "/world/estimate/ukf/body", "/world/wind/gust"} <= entities


def test_metrics_file_table_and_trial_agree(all_filters_run):
    out, result = all_filters_run
    data = json.loads((out / "metrics.json").read_text())
    assert data["seed"] == 3 and data["duration_s"] == 5.0 and "hurricane_cat5" in data["config"]
    assert data["status"] == "complete" and data["crash_time_s"] is None and data["simulated_s"] == 5.0
    assert set(data["filters"]) == set(estimator_names(load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")))
    # the file holds what the trial computed (the same seed gives the same numbers, timings apart)
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    filters = {n: default_params_for(n, config) for n in data["filters"]}
    trial = metrics_dict(run_trial(config, seed=3, duration_s=5.0, filters=filters), 5.0)
    for name, f in data["filters"].items():
        assert set(f["rmse"]) == set(STATES) and f["status"] == "ok"
        timing = f.pop("step_time_us")
        assert 0 < timing["median"] <= timing["p95"]
        del trial["filters"][name]["step_time_us"]
        assert f == trial["filters"][name], name
    assert data["measurement_rmse"] == trial["measurement_rmse"]
    # every table row prints the file's numbers (to the table's precision)
    rows = {line.split()[0]: line.split() for line in result.stdout.splitlines()[2:] if line.split()}
    assert [float(v) for v in rows["meas."][1:3]] == pytest.approx(
        [data["measurement_rmse"]["p_n"], data["measurement_rmse"]["h"]], abs=5e-5)
    for name, f in data["filters"].items():
        row = rows[name]
        assert [float(v) for v in row[1:4]] == pytest.approx(
            [f["rmse"]["p_n"], f["rmse"]["h"], f["nees_mean"]], rel=5e-3, abs=5e-5)
        assert float(row[7]) == pytest.approx(f["cost_j1"], rel=1e-3) and row[-1] == f["status"]


@pytest.mark.parametrize("args, fragment", [
    (["--filter", "kalman"], "--filter"),
    (["--params", "configs/filters/missing.yaml"], "missing.yaml"),
])
def test_bad_filter_input_exits_2(args, fragment):
    result = run_cli(*args)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and fragment in result.stderr


@pytest.mark.parametrize("text, key", [
    ("q: [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]\nr: [0.01, 0.01]\n", "q"),
    ("q: [1.0, 1.0, 1.0]\n", "q"),
    ("r: [0.01, 0.0]\n", "r"),
    ("q: [.nan, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3]\n", "q[0]"),
    ("alpha: -0.4\n", "alpha"),
    ("resampling: roulette\n", "resampling"),
    ("q: [1.0, 1.0\n", "line"),
    ("gain: 3.0\n", "gain"),
])
def test_bad_params_file_exits_2_naming_key_and_file(tmp_path, text, key):
    path = tmp_path / "params.yaml"
    path.write_text(text)
    result = run_cli("--filter", "pf", "--params", str(path), "--duration", "0.1", "--out", str(tmp_path / "x.rrd"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    line = result.stderr.strip()
    assert len(line.splitlines()) == 1 and key in line and str(path) in line
    assert not (tmp_path / "x.rrd").exists()


def test_paper_presets_load_and_run(tmp_path):
    # each preset really reaches its filter: the run equals a trial with the preset applied, and differs from the
    # defaults' run
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    defaults = default_filter_params(config)
    for preset in sorted((CONFIG_DIR / "filters").glob("paper_*.yaml")):
        name = preset.stem.split("_")[1]
        metrics = tmp_path / f"{preset.stem}.json"
        result = run_cli("--filter", name, "--params", str(preset), "--duration", "0.5",
                         "--out", str(tmp_path / f"{preset.stem}.rrd"), "--metrics", str(metrics))
        assert result.returncode == 0, (preset, result.stderr)
        got = json.loads(metrics.read_text())["filters"][name]
        applied = load_filter_params(preset).apply(defaults)
        want = metrics_dict(run_trial(config, seed=0, duration_s=0.5, filters={name: applied}), 0.5)["filters"][name]
        default = metrics_dict(run_trial(config, seed=0, duration_s=0.5, filters={name: defaults}), 0.5)
        assert got["cost_j1"] == want["cost_j1"] != default["filters"][name]["cost_j1"], preset


def _flatten(tree, prefix=""):
    """{"rmse": {"p_n": 1.0}} -> {"rmse.p_n": 1.0}."""
    flat = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[prefix + key] = value
    return flat


# The stored reference was written on another machine with other library builds: SIMD width, BLAS kernels and
# numba's vectorisation change the last bits of a 2000-step flight (seen: the 14th significant digit), so equality
# with it is to a relative tolerance far below any effect a change of the model or the filters could have.
REFERENCE_RTOL = 1e-9


def test_open_loop_ekf_and_ukf_agree_with_the_stored_reference():
    # The numbers of the paper's open-loop case before the stepped loop and the plug-in registry (commit
    # 8e52dfb): restructuring must not change them.
    reference = json.loads((Path(__file__).parent / "data" / "open_loop_seed5_reference.json").read_text())
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    params = default_filter_params(config)
    result = run_trial(config, seed=5, duration_s=20.0, filters={"ekf": params, "ukf": params})
    metrics = metrics_dict(result, 20.0)
    for name, expected in reference["filters"].items():
        want = _flatten(expected)
        got = {key: value for key, value in _flatten(metrics["filters"][name]).items() if key in want}
        assert got.keys() == want.keys(), name
        assert got == pytest.approx(want, rel=REFERENCE_RTOL, abs=0), name


def test_a_comma_separated_filter_list_runs_those_filters_in_order(tmp_path):
    metrics = tmp_path / "m.json"
    result = run_cli("--filter", "ukf,ekf", "--duration", "0.5", "--out", tmp_path / "r.rrd", "--metrics", metrics)
    assert result.returncode == 0, result.stderr
    assert list(json.loads(metrics.read_text())["filters"]) == ["ukf", "ekf"]
    single = tmp_path / "one.json"
    assert run_cli("--filter", "ukf", "--duration", "0.5", "--out", tmp_path / "one.rrd",
                   "--metrics", single).returncode == 0
    listed, alone = (json.loads(p.read_text())["filters"]["ukf"] for p in (metrics, single))
    assert listed["rmse"] == alone["rmse"] and listed["nees_mean"] == alone["nees_mean"]  # the same UKF


@pytest.mark.parametrize("value, fragment", [("ekf,ekf", "twice"), ("ekf,all", "stands alone"), ("ekf,,ukf", "empty"),
                                             ("ekf,nope", "nope")])
def test_a_bad_filter_list_is_one_line(value, fragment):
    from quadsim.cli import filter_list_option

    result = run_cli("--filter", value, "--duration", "0.5")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "--filter" in result.stderr and fragment in result.stderr
    assert filter_list_option("pf, rpf") == ("pf", "rpf") and filter_list_option("all") == "all"


def test_help_gives_every_option_a_text_and_its_default():
    import contextlib
    import io

    from quadsim.run import main

    text = io.StringIO()
    with contextlib.redirect_stdout(text), pytest.raises(SystemExit):
        main(["--help"])
    options = " ".join(text.getvalue().split()).split("options:")[1]
    for option in ("--filter", "--config", "--params", "--duration", "--seed", "--out", "--metrics", "--controller",
                   "--reference", "--sensors", "--no-progress"):
        described = options.split(f" {option} ", 1)[1].split(" --", 1)[0]
        assert "default" in described.lower(), (option, described)


def test_a_command_collects_garbage_again_once_its_imports_are_done(monkeypatch):
    """A command's process imports with the cyclic collector off and turns it on when its main starts
    (``handled_signals``); a program that imports the package keeps its collector on throughout."""
    import gc
    import subprocess
    import sys

    from quadsim import cli

    monkeypatch.setattr(cli, "_COLLECTS_AFTER_IMPORTS", True)
    gc.disable()
    try:
        with cli.handled_signals("test"):
            assert gc.isenabled() and not cli._COLLECTS_AFTER_IMPORTS
    finally:
        gc.unfreeze()
        gc.enable()
    imported = subprocess.run([sys.executable, "-c", "import gc, quadsim.cli; print(gc.isenabled())"],
                              capture_output=True, text=True, check=True)
    assert imported.stdout.strip() == "True"
