"""The particle filters refuse an IMU they cannot fuse consistently: declared on their registry entries (``refuses``,
``needs_model_pitch``), refused when they are built with one line naming the filter, the sensor and why (exit status
2, no traceback, nothing written), left out of "all", and in a campaign a trial with status error while the campaign
goes on. The paper's sensors and the paper's vehicle refuse nothing but the bootstrap PF's IMU."""

import dataclasses

import pytest

from quadsim.campaign import plan_trials, run_spec
from quadsim.config import CONFIG_DIR, with_sensor_preset
from quadsim.filters import estimator_names, refusal, resolve, unmodelled_pitch
from quadsim.loading import load_scenario
from tests.conftest import run_command

PAPER_PATH, REALISTIC_PATH = CONFIG_DIR / "hold_mil_severe.yaml", CONFIG_DIR / "realistic" / "hold_mil_severe.yaml"
PAPER, REALISTIC = load_scenario(PAPER_PATH), load_scenario(REALISTIC_PATH)
PARTICLES = ("pf", "rpf", "rbpf")


def test_the_refusals_are_declared_on_the_registry_entries():
    assert [sensor for sensor, _ in resolve("pf").refuses] == ["imu"]
    for name in PARTICLES:
        assert resolve(name).needs_model_pitch == ("imu",)
    for name in ("ekf", "ukf", "ekf_wind", "ukf_wind", "ekf_strapdown", "ukf_strapdown", "oracle"):
        assert resolve(name).refuses == () and resolve(name).needs_model_pitch == ()


def test_the_pitch_equation_misses_the_lag_the_inflow_and_drag_off_the_centre_of_mass():
    assert unmodelled_pitch(PAPER) == ()
    assert unmodelled_pitch(REALISTIC) == ("30 ms motor lag", "rotor inflow", "rotor drag 3 cm off the centre of mass")
    # rotor drag at the centre of mass pushes the vehicle but does not turn it
    drag = dataclasses.replace(PAPER, vehicle=dataclasses.replace(PAPER.vehicle, rotor_drag_per_s=0.25))
    assert unmodelled_pitch(drag) == ()


@pytest.mark.parametrize("config, sensors, refused", [
    (PAPER, None, set()),  # the paper's case: nothing changes
    (PAPER, "px4_like", {"pf"}),  # the paper's vehicle: its pitch is the model's, only the bootstrap PF refuses
    (REALISTIC, None, set(PARTICLES)),  # its own px4_like sensors on a vehicle with a motor lag and inflow
    (REALISTIC, "paper", set()),  # no IMU
], ids=["paper", "paper+px4_like", "realistic", "realistic+paper"])
def test_which_scenarios_each_filter_refuses_and_all_leaves_out(config, sensors, refused):
    config = with_sensor_preset(config, sensors)
    assert {n for n in estimator_names() if refusal(n, resolve(n), config) is not None} == refused
    runnable = set(estimator_names(config))
    assert not runnable & refused and set(PARTICLES) - refused <= runnable


@pytest.mark.parametrize("path, sensors, name, words", [
    (REALISTIC_PATH, None, "rbpf", ("imu's gyro", "30 ms motor lag", "rotor inflow", "collapses")),
    (PAPER_PATH, "px4_like", "pf", ("imu consistently", "over-confident", "--filter rpf")),
])
def test_quadsim_run_refuses_in_one_line_and_writes_nothing(tmp_path, path, sensors, name, words):
    args = ["--config", path, "--filter", name, "--duration", "0.1", "--out", tmp_path / "r.rrd", "--metrics",
            tmp_path / "m.json", "--no-progress"] + (["--sensors", sensors] if sensors else [])
    result = run_command("quadsim.run", *args)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert lines[0].startswith("python -m quadsim.run: error: ") and f"--filter = '{name}'" in lines[0]
    assert all(w in lines[0] for w in words), lines[0]
    assert not (tmp_path / "r.rrd").exists() and not (tmp_path / "m.json").exists()


def test_all_says_which_filters_it_leaves_out(tmp_path):
    result = run_command("quadsim.run", "--config", REALISTIC_PATH, "--filter", "all", "--duration", "0.05",
                         "--out", tmp_path / "r.rrd", "--no-progress")
    assert result.returncode == 0, result.stderr
    assert "note: --filter all leaves out pf, rpf, rbpf" in result.stderr
    assert not any(line.split()[:1] in (["pf"], ["rpf"], ["rbpf"]) for line in result.stdout.splitlines())


def test_a_campaign_loads_a_refused_filter_and_stores_its_trial_as_an_error(tmp_path):
    # loading goes on to the cluster (the file given as --out then stops it: no trial runs) ...
    (tmp_path / "afile").write_text("x")
    loaded = run_command("quadsim.campaign", "--config", REALISTIC_PATH, "--filter", "ekf,rbpf", "--seeds", "1",
                         "--duration", "0.1", "--out", tmp_path / "afile")
    assert loaded.returncode == 2 and "is a file" in loaded.stderr and "rbpf" not in loaded.stderr, loaded.stderr
    # ... and the trial is a row with status error and the refusal's line, with no flight flown
    spec = next(iter(plan_trials([(str(REALISTIC_PATH), REALISTIC)], ["rbpf"], {}, range(1), 0.1)))
    row = run_spec(spec)
    assert row["status"] == "error" and row["truth_digest"] is None
    assert "--filter = 'rbpf': cannot fuse the imu's gyro on this vehicle" in row["error"]
