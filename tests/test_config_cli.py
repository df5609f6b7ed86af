"""Configuration and command-line errors: one clear line, exit status 2, no traceback."""


import numpy as np
import pytest

from quadsim.config import CONFIG_DIR, ConfigError
from quadsim.loading import load_filter_params, load_scenario
from quadsim.experiment.record import read_scalars
from tests.conftest import run_command


def run_cli(*args):
    return run_command("quadsim.run", *args)


def write(tmp_path, text, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, key, value", [
    ("timing:\n  control_stepp_s: 0.01\n", "timing.control_stepp_s", "0.01"),
    ("timing:\n  physics_step_s: -0.001\n", "timing.physics_step_s", "-0.001"),
    ("timing:\n  control_step_s: 0.0105\n", "timing.control_step_s", "0.0105"),
    ("timing:\n  duration_s: 0.0\n", "timing.duration_s", "0.0"),
    ("vehicle:\n  mass_kg: heavy\n", "vehicle.mass_kg", "heavy"),
    ("vehicle:\n  mass_kg: 1e-3\n", "vehicle.mass_kg", "0.001"),  # a number now; 1 g is below the range
    ("vehicle: [1, 2]\n", "vehicle", "[1, 2]"),
    ("colour: red\n", "colour", "red"),
])
def test_bad_config_names_key_value_and_file(tmp_path, text, key, value):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    message = str(err.value)
    assert str(path) in message and key in message and value in message


def test_shipped_configs_load():
    scenarios, presets = sorted(CONFIG_DIR.glob("*.yaml")), sorted((CONFIG_DIR / "filters").glob("*.yaml"))
    assert len(scenarios) >= 5 and len(presets) >= 4
    for path in scenarios:
        assert load_scenario(path).source == str(path)
    for path in presets:
        assert load_filter_params(path).source == str(path)


def test_the_realistic_family_turns_on_what_todays_configs_leave_off():
    """configs/realistic/ flies a real multirotor (rotor drag, inflow, motor lag, px4_like, gusts drawn as the
    flight goes); every other shipped scenario has none of it, so its results are those it always had."""
    realistic = sorted((CONFIG_DIR / "realistic").glob("*.yaml"))
    names = {p.stem for p in realistic}
    assert {"hold_mil_light", "hold_mil_moderate", "hold_mil_severe", "figure8_mil_moderate", "eyewall",
            "hurricane_cat5"} | {f"hold_cat{k}" for k in range(1, 6)} <= names
    for path in realistic:
        c = load_scenario(path)
        v = c.vehicle
        assert v.rotor_drag_per_s > 0 and v.rotor_inflow and v.rotor_height_m > 0 and v.motor_time_constant_s > 0, path
        assert set(c.sensors.names) == {"imu", "barometer", "gnss"}, path
        assert c.wind.streamed, path
    for path in sorted(CONFIG_DIR.glob("*.yaml")):
        c = load_scenario(path)
        v = c.vehicle
        assert (v.rotor_drag_per_s, v.rotor_inflow, v.rotor_height_m, v.motor_time_constant_s,
                v.motor_rate_limit_nps) == (0.0, False, 0.0, 0.0, 0.0), path
        assert "torque_priority" not in c.control.gains, path  # their cascades keep the collective


@pytest.mark.parametrize("args, fragment", [
    (["--filter", "kalman"], "--filter"),
    (["--duration", "-5"], "--duration"),
    (["--bogus"], "--bogus"),
    (["--config", "does/not/exist.yaml"], "does/not/exist.yaml"),
    (["--seed", "-1"], "--seed"),
    (["--duration", "0.001"], "--duration"),
    (["--out", "/proc/no/such/dir/run.rrd"], "/proc/no/such/dir/run.rrd"),
])
def test_cli_bad_input_exits_2_in_one_line(args, fragment):
    result = run_cli(*args, "--no-progress")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0]


def test_cli_bad_config_value_exits_2_and_keeps_earlier_recording(tmp_path):
    out = tmp_path / "run.rrd"
    out.write_bytes(b"earlier recording")
    path = write(tmp_path, "timing:\n  physics_step_s: -0.001\n")
    result = run_cli("--config", str(path), "--out", str(out), "--no-progress")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "timing.physics_step_s" in result.stderr and str(path) in result.stderr
    assert out.read_bytes() == b"earlier recording"


def test_help_lists_the_options():
    result = run_cli("--help")
    assert result.returncode == 0
    for option in ("--filter", "--config", "--params", "--duration", "--seed", "--out", "--metrics", "--no-progress"):
        assert option in result.stdout


def test_recording_holds_one_truth_sample_per_control_step(tmp_path):
    out = tmp_path / "hover.rrd"
    result = run_cli("--filter", "none", "--config", str(CONFIG_DIR / "paper_hover.yaml"), "--duration", "3",
                     "--out", str(out), "--no-progress")
    assert result.returncode == 0, result.stderr
    series = read_scalars(out)
    t, h = series["/truth/h"]
    assert len(t) == 301  # the initial state and one sample after each of the 300 control steps
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-9)
    np.testing.assert_allclose(h, 10.0, atol=1e-9)
    for name in ("p_n", "h", "u", "w", "theta", "q"):
        assert f"/truth/{name}" in series
    assert not list(tmp_path.glob(".*partial"))
