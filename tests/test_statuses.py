"""Every failure is a status: the truth's (complete, crashed, unstable, nonfinite) and each filter's (ok, lost,
collapsed), in the table, the metrics file (strict JSON) and the exit status."""

import dataclasses
import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from quadsim import run as run_command
from quadsim.experiment import trial, vehicles
from quadsim import filters
from quadsim.config import CONFIG_DIR
from quadsim.loading import load_scenario
from quadsim.experiment.metrics import LOST_AFTER_S, LOST_ERROR_SIGMAS, FilterStatus, filter_status, finite_or_none
from quadsim.experiment.loop import simulate_truth
from quadsim.experiment.records import ExitStatus
from tests.conftest import run_command as run_in_process


def strict_json(text: str):
    """json.loads that refuses NaN and Infinity, as strict parsers (JavaScript, Go, jq) do."""
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


def run_cli(*args):
    return run_in_process("quadsim.run", *args, "--no-progress")


def test_a_vehicle_that_cannot_hover_crashes_at_the_free_fall_time(tmp_path):
    # Calm air, 2 N per rotor against m g = 14.7 N: h(t) = 10 - (g - 4/m) t^2 / 2, touchdown at sqrt(20 / a).
    config = load_scenario(CONFIG_DIR / "paper_hover.yaml")
    weak = dataclasses.replace(config, vehicle=dataclasses.replace(config.vehicle, max_rotor_thrust_n=2.0))
    truth = simulate_truth(weak, seed=0, duration_s=10.0)
    a = weak.vehicle.gravity_mps2 - 4.0 / weak.vehicle.mass_kg
    assert truth.status is ExitStatus.CRASHED
    assert truth.event_time_s == pytest.approx(np.sqrt(2 * 10.0 / a), abs=2e-4)  # linear interpolation in a 10 ms step
    assert truth.state[-1, 1] <= 0.0 < truth.state[-2, 1]  # the run stops at the first step below ground
    assert "ground" in truth.status_detail


def test_the_paper_scenario_crashes_and_the_run_says_so(tmp_path):
    # seed 0 of the quick-start run drifts down through h = 0 at about 34 s: a result, exit 0, one warning line
    result = run_cli("--filter", "ekf", "--seed", "0", "--out", str(tmp_path / "r.rrd"),
                     "--metrics", str(tmp_path / "m.json"))
    assert result.returncode == 0, result.stderr
    data = strict_json((tmp_path / "m.json").read_text())
    assert data["status"] == "crashed" and 30.0 < data["crash_time_s"] < 40.0
    assert data["simulated_s"] < 40.0
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "crashed" in warnings[0]
    assert result.stdout.splitlines()[0].endswith("crashed")


class _HugeForce:
    """A wind hook gone wrong: a force MuJoCo cannot integrate."""

    def __init__(self, world, *args, **kwargs):
        self.body = world.body_id
        self.force_xz = np.zeros((len(args[0]) if args else 1, 2))

    def __call__(self, data, step):
        data.xfrc_applied[self.body, 0] = 1e300


def test_unstable_physics_is_a_failed_run_with_files_written(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(vehicles, "WindForce", _HugeForce)
    out, metrics = tmp_path / "u.rrd", tmp_path / "u.json"
    code = run_command.main(["--filter", "ekf", "--duration", "2", "--out", str(out), "--metrics", str(metrics),
                             "--no-progress"])
    assert code == 3
    data = strict_json(metrics.read_text())
    assert data["status"] == "unstable" and "BADQACC" in data["status_detail"]
    assert data["simulated_s"] == pytest.approx(0.01)  # it stops at the first control step
    assert out.exists()
    err = capsys.readouterr().err
    assert [line for line in err.splitlines() if "error" in line] == [
        line for line in err.splitlines() if "unstable" in line]
    assert "WARNING: Nan" not in err  # MuJoCo's own message is captured, not printed


def test_a_non_finite_truth_state_is_its_own_status():
    status, time_s, detail = vehicles._truth_check(
        type("W", (), {"warnings": lambda self: {}})(), np.ones(6), np.array([0, 1, np.nan, 0, 0, 0]), 1.0, 0.01, 1)
    assert status is ExitStatus.NONFINITE and time_s == pytest.approx(1.01) and "not finite" in detail
    assert status.failed and not ExitStatus.CRASHED.failed


# --- filter statuses -------------------------------------------------------------------------------------------

DT = 0.01


def _run(n=1000, error_m=0.0, k_bad=None, bad_len=0):
    error = np.zeros((n, 6))
    if k_bad is not None:
        error[k_bad:k_bad + bad_len, 0] = error_m
    P = np.broadcast_to(np.diag([1e-2, 1e-2, 1e-2, 1e-2, 1e-4, 1e-4]), (n, 6, 6)).copy()
    return error, P


def test_a_position_error_beyond_the_threshold_for_long_enough_is_lost():
    threshold = LOST_ERROR_SIGMAS * 0.1
    n_long = int(round(LOST_AFTER_S / DT))
    error, P = _run(error_m=1.01 * threshold, k_bad=300, bad_len=n_long)
    status, detail, t = filter_status(error, P, position_std_m=0.1, dt_s=DT)
    assert status is FilterStatus.LOST and t == pytest.approx(3.01) and "position error" in detail
    error, P = _run(error_m=1.01 * threshold, k_bad=300, bad_len=n_long - 1)  # one step short: not lost
    assert filter_status(error, P, position_std_m=0.1, dt_s=DT)[0] is FilterStatus.OK
    error, P = _run(error_m=0.99 * threshold, k_bad=300, bad_len=500)  # below the threshold: not lost
    assert filter_status(error, P, position_std_m=0.1, dt_s=DT)[0] is FilterStatus.OK


@pytest.mark.parametrize("spoil", ["nan", "indefinite"])
def test_a_covariance_that_is_not_finite_and_positive_definite_is_lost(spoil):
    error, P = _run()
    P[500] = np.nan if spoil == "nan" else np.diag([1e-2, 1e-2, -1e-3, 1e-2, 1e-4, 1e-4])
    status, detail, t = filter_status(error, P, position_std_m=0.1, dt_s=DT)
    assert status is FilterStatus.LOST and t == pytest.approx(5.01)
    assert ("not finite" if spoil == "nan" else "not positive definite") in detail


def test_a_particle_cloud_that_lost_rank_is_collapsed():
    error, P = _run()
    ess = np.full(len(P), 3000.0)
    assert filter_status(error, P, position_std_m=0.1, dt_s=DT, ess=ess)[0] is FilterStatus.OK
    ess[200] = 6.5  # fewer than n + 1 = 7 effective particles cannot span 6 dimensions
    status, _, t = filter_status(error, P, position_std_m=0.1, dt_s=DT, ess=ess)
    assert status is FilterStatus.COLLAPSED and t == pytest.approx(2.01)
    ess[200] = 3000.0
    P[700] = 0.0  # every particle identical
    assert filter_status(error, P, position_std_m=0.1, dt_s=DT, ess=ess)[0] is FilterStatus.COLLAPSED
    v = np.array([1.0, 2.0, 0.0, 0.0, 0.0, 0.0])
    P[700] = np.outer(v, v) + np.diag([0, 0, 1e-2, 1e-2, 1e-4, 1e-4])  # p_n and h perfectly correlated: rank 5
    assert filter_status(error, P, position_std_m=0.1, dt_s=DT, ess=ess)[0] is FilterStatus.COLLAPSED


def test_a_one_particle_filter_collapses_and_the_metrics_file_stays_strict_json(tmp_path):
    params = tmp_path / "one.yaml"
    params.write_text("n_particles: 1\n")
    result = run_cli("--filter", "pf", "--params", str(params), "--duration", "1", "--out", str(tmp_path / "r.rrd"),
                     "--metrics", str(tmp_path / "m.json"))
    assert result.returncode == 0, result.stderr
    assert "RuntimeWarning" not in result.stderr
    data = strict_json((tmp_path / "m.json").read_text())
    pf = data["filters"]["pf"]
    assert pf["status"] == "collapsed" and pf["nees_mean"] is None  # a zero covariance has no finite NEES
    assert pf["rmse_position"] is not None and pf["rmse_position"] > 0
    row = next(line for line in result.stdout.splitlines() if line.startswith("pf "))
    assert row.split()[-1] == "collapsed"


def test_the_paper_pf_preset_is_reported_lost(tmp_path):
    result = run_cli("--filter", "pf", "--params", str(CONFIG_DIR / "filters" / "paper_pf.yaml"), "--duration", "20",
                     "--seed", "5", "--out", str(tmp_path / "r.rrd"), "--metrics", str(tmp_path / "m.json"))
    assert result.returncode == 0, result.stderr
    data = strict_json((tmp_path / "m.json").read_text())
    assert data["status"] == "complete" and data["filters"]["pf"]["status"] == "lost"
    assert any("pf lost" in line for line in result.stderr.splitlines())


def test_finite_or_none_replaces_every_non_finite_number():
    value = {"a": [1.0, np.inf, {"b": np.float64(np.nan)}], "c": np.int64(3), "d": -np.inf, "e": "text"}
    assert finite_or_none(value) == {"a": [1.0, None, {"b": None}], "c": 3, "d": None, "e": "text"}
    json.dumps(finite_or_none(value), allow_nan=False)


class Explodes:
    """A user's filter with a fault: it raises at its 50th update."""

    state_names = ("p_n", "h")

    def __init__(self, params, model):
        self.x, self.P, self.k = params.x0[:2].copy(), np.eye(2), 0
        self.y, self.S = np.zeros(2), np.eye(2)

    def predict(self, u):
        pass

    def update(self, measurement):
        self.k += 1
        if self.k == 50:
            raise RuntimeError("index out of range in my filter")
        self.x = measurement.z.copy()


def test_a_filter_that_raises_is_lost_with_its_error_and_the_others_carry_on():
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    params = filters.default_filter_params(config)
    result = trial.run_trial(config, seed=5, duration_s=1.0, filters={"tests.test_statuses:Explodes": params,
                                                                      "ekf": params})
    status, detail, _ = result.statuses["tests.test_statuses:Explodes"]
    assert status is FilterStatus.LOST and "RuntimeError at t = 0.50 s: index out of range" in detail
    assert np.isnan(result.filters["tests.test_statuses:Explodes"].x[49:, :2]).all()
    assert result.statuses["ekf"][0] is FilterStatus.OK
    json.dumps(run_command.metrics_dict(result, 1.0), allow_nan=False)  # strict JSON all the same


# --- plug-ins that misbehave during a trial (tests/data/plugins/misbehaving.py) ---------------------------------

BAD = "tests.data.plugins.misbehaving"
SEVERE = CONFIG_DIR / "hold_mil_severe.yaml"


@pytest.mark.parametrize("attribute, detail", [
    ("ExitsInPredict", "it raised SystemExit(0) at t = 0.05 s"),
    ("InterruptsInUpdate", "it raised KeyboardInterrupt() at t = 0.03 s"),
    ("ShrinksMidRun", "it raised ValueError at t = 0.20 s: x has 3 entries, state_names names 4"),
])
def test_whatever_a_plug_in_raises_is_its_status_and_the_run_writes_its_outputs(tmp_path, attribute, detail):
    name = f"{BAD}:{attribute}"
    out, metrics = tmp_path / "r.rrd", tmp_path / "m.json"
    result = run_cli("--filter", name, "--duration", "0.5", "--out", out, "--metrics", metrics)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    data = strict_json(metrics.read_text())
    assert data["status"] == "complete" and data["simulated_s"] == pytest.approx(0.5)  # open loop: the truth flies on
    assert data["filters"][name]["status"] == "lost" and data["filters"][name]["status_detail"] == detail
    assert out.exists()
    assert result.stderr.splitlines() == [f"python -m quadsim.run: warning: {name} lost: {detail}"]
    row = next(line for line in result.stdout.splitlines() if line.startswith(name))
    assert row.split()[-1] == "lost"


def test_a_plug_in_that_raises_system_exit_is_lost_and_the_other_filters_carry_on():
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    params = filters.default_filter_params(config)
    name = f"{BAD}:ExitsInPredict"
    result = trial.run_trial(config, seed=0, duration_s=0.5, filters={name: params, "ekf": params})
    assert result.statuses[name][:2] == (FilterStatus.LOST, "it raised SystemExit(0) at t = 0.05 s")
    assert result.statuses[name][2] == pytest.approx(0.05)
    assert np.isnan(result.filters[name].x[4:, :2]).all() and np.isfinite(result.filters[name].x[:4, :2]).all()
    assert result.statuses["ekf"][0] is FilterStatus.OK and np.isfinite(result.filters["ekf"].x).all()


def test_a_ctrl_c_while_a_plug_in_runs_still_stops_the_command(tmp_path):
    # the same KeyboardInterrupt as above, but behind it a SIGINT the command received: the user's, exit 130
    # A real process, started as a terminal starts one: a test runner's worker ignores SIGINT, and a command
    # started ignoring it leaves it ignored (as a background job's).
    out, metrics = tmp_path / "r.rrd", tmp_path / "m.json"
    result = subprocess.run([sys.executable, "-m", "quadsim.run", "--filter", f"{BAD}:CtrlCInPredict", "--duration",
                             "0.5", "--out", str(out), "--metrics", str(metrics), "--no-progress"],
                            capture_output=True, text=True, timeout=120,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert result.returncode == 130
    assert result.stderr.strip().splitlines() == ["python -m quadsim.run: interrupted; nothing half-written was kept"]
    assert not out.exists() and not metrics.exists()


def test_a_non_finite_estimate_in_closed_loop_aborts_that_flight_and_the_others_fly_on(tmp_path):
    name = f"{BAD}:NaNEstimate"
    out, metrics = tmp_path / "r.rrd", tmp_path / "m.json"
    result = run_in_process("quadsim.run", "--config", SEVERE, "--filter", name, "--duration", "1", "--out", out,
                            "--metrics", metrics, "--no-progress")
    assert result.returncode == 0, result.stderr
    data = strict_json(metrics.read_text())
    f = data["filters"][name]
    assert (f["status"], f["status_detail"]) == ("lost", "non-finite estimate at t = 0.10 s")
    assert f["flight"]["status"] == "aborted" and f["flight"]["simulated_s"] == pytest.approx(0.1)
    assert f["flight"]["status_detail"] == (f"the controller had no usable estimate: {name} gave a non-finite "
                                            "estimate at t = 0.10 s")
    assert data["status"] == "aborted" and f["flight"]["saturation_fraction"] == 0.0  # it never flew on the NaN
    assert out.exists()
    assert sorted(result.stderr.splitlines()) == sorted([
        f"python -m quadsim.run: warning: {name}'s vehicle aborted: {f['flight']['status_detail']}",
        f"python -m quadsim.run: warning: {name} lost: non-finite estimate at t = 0.10 s"])
    # beside it, the EKF's vehicle flies the whole second on its own estimate
    config = load_scenario(SEVERE)
    params = filters.default_filter_params(config)
    both = trial.run_trial(config, seed=0, duration_s=1.0, filters={name: params, "ekf": params})
    assert both.flights[name].truth.status is ExitStatus.ABORTED and both.flights["ekf"].truth.status is ExitStatus.COMPLETE
    assert both.statuses["ekf"][0] is FilterStatus.OK and both.flights["ekf"].truth.time_s[-1] == pytest.approx(1.0)


def test_a_filter_that_raises_in_closed_loop_aborts_its_flight():
    # without an estimate the controller would fly on blind (hover) and the flight read as complete
    config = load_scenario(SEVERE)
    name = f"{BAD}:ExitsInPredict"
    result = trial.run_trial(config, seed=0, duration_s=0.5, filters={name: filters.default_filter_params(config)})
    truth = result.flights[name].truth
    assert truth.status is ExitStatus.ABORTED and truth.event_time_s == pytest.approx(0.05)
    assert truth.status_detail == f"the controller had no usable estimate: {name} raised SystemExit(0) at t = 0.05 s"
    assert truth.n_steps == 5 and len(result.filters[name].x) == 5
    assert not ExitStatus.ABORTED.failed


def test_a_non_finite_estimate_open_loop_is_lost_and_the_truth_flies_on():
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    name = f"{BAD}:NaNEstimate"
    result = trial.run_trial(config, seed=0, duration_s=0.5, filters={name: filters.default_filter_params(config)})
    assert result.truth.status is ExitStatus.COMPLETE and result.truth.n_steps == 50
    assert result.statuses[name][:2] == (FilterStatus.LOST, "its estimate is not finite from t = 0.10 s")


def test_an_aborted_flight_is_counted_by_the_report_as_flown_and_not_survived():
    from quadsim.report import envelope_table, status_counts
    from tests.test_report import closed_loop_trials

    frame = closed_loop_trials()
    before = envelope_table(frame).set_index(["scenario", "filter"]).loc[("hold_mil_light", "ekf")]
    row = (frame.scenario == "hold_mil_light") & (frame["filter"] == "ekf") & (frame.seed == 0)
    assert frame.loc[row, "status"].item() == "complete"
    frame.loc[row, ["status", "filter_status", "flight_time_s"]] = ["aborted", "lost", 0.1]
    after = envelope_table(frame).set_index(["scenario", "filter"]).loc[("hold_mil_light", "ekf")]
    assert (after.flown, after.survived, after.crashes) == (before.flown, before.survived - 1, before.crashes)
    counts = status_counts(frame).set_index(["scenario", "filter"]).loc[("hold_mil_light", "ekf")]
    assert (counts["aborted"], counts["complete"], counts["filter lost"]) == (1, 9, 1)


def test_a_plug_in_whose_estimate_turns_complex_is_lost_without_a_warning(tmp_path):
    name = f"{BAD}:TurnsComplex"
    result = run_cli("--filter", name, "--duration", "0.5", "--out", tmp_path / "r.rrd", "--metrics",
                     tmp_path / "m.json")
    assert result.returncode == 0, result.stderr
    assert "ComplexWarning" not in result.stderr and "Traceback" not in result.stderr, result.stderr
    status = json.loads((tmp_path / "m.json").read_text())["filters"][name]
    assert status["status"] == "lost" and "complex" in status["status_detail"], status
