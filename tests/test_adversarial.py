"""The second adversarial pass, as regression tests on fixed inputs (tests/data/adversarial/): every command
refuses in one line what it cannot use, names the option or key, the value and the file, and never writes over
one of its inputs."""

import shutil
from pathlib import Path

import pytest

from quadsim.config import CONFIG_DIR
from tests.conftest import one_line_error, run_command

DATA = Path(__file__).parent / "data" / "adversarial"
PLUGINS = "tests.data.adversarial.plugins"



def files_in(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("written", ["trials.parquet", "report.md", "tradeoff.png", ".lock"])
def test_campaign_refuses_an_input_where_its_out_writes(tmp_path, written):
    # a scenario saved under a name the campaign writes inside --out would be replaced by the table or the report
    out = tmp_path / "out"
    out.mkdir()
    config = out / written
    shutil.copy(CONFIG_DIR / "paper_hover.yaml", config)
    before = files_in(tmp_path)
    result = run_command("quadsim.campaign", "--filter", "ekf", "--seeds", "1", "--duration", "0.1",
                         "--config", config, "--out", out, "--no-progress")
    one_line_error(result, "--out", str(config), "--config", "would replace the input")
    assert files_in(tmp_path) == before


def test_campaign_refuses_a_params_file_where_its_out_writes(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    params = out / "report.md"
    shutil.copy(CONFIG_DIR / "filters" / "paper_ekf_j1.yaml", params)
    before = files_in(tmp_path)
    result = run_command("quadsim.campaign", "--filter", "ekf", "--seeds", "1", "--duration", "0.1",
                         "--config", CONFIG_DIR / "paper_hover.yaml", "--params", f"ekf={params}", "--out", out,
                         "--no-progress")
    one_line_error(result, "--out", str(params), "--params", "would replace the input")
    assert files_in(tmp_path) == before


def test_campaign_out_may_be_the_folder_of_its_config(tmp_path):
    # the folder is not the file: only the names the campaign writes are refused, so the check passes here
    from quadsim.campaign import TrialStore
    from quadsim.cli import check_outputs
    from quadsim.report import REPORT_FILES

    config = tmp_path / "scenario.yaml"
    shutil.copy(CONFIG_DIR / "paper_hover.yaml", config)
    check_outputs("prog", {"--out": (tmp_path, "")}, inputs={"--config": [config]},
                  contents={"--out": TrialStore.WRITES + REPORT_FILES})


@pytest.mark.parametrize("module, option", [("quadsim.run", "--config"), ("quadsim.run", "--out"),
                                            ("quadsim.run", "--metrics"), ("quadsim.tune", "--tuning"),
                                            ("quadsim.campaign", "--out"), ("quadsim.report", "--out")])
def test_an_empty_path_is_refused_naming_its_option(module, option):
    # Path("") is the current folder, which the option did not mean
    extra = {"quadsim.tune": ["--filter", "ekf"], "quadsim.campaign": ["--seeds", "1"]}.get(module, [])
    one_line_error(run_command(module, *extra, option, ""), f"argument {option}", "an empty path")


def test_campaign_params_with_an_empty_path_is_refused():
    result = run_command("quadsim.campaign", "--filter", "ekf", "--seeds", "1", "--params", "ekf=", "--no-progress")
    one_line_error(result, "--params", "'ekf='", "names no file")


def test_an_output_name_too_long_for_the_system_is_refused_before_any_work(tmp_path):
    out = tmp_path / ("a" * 300 + ".rrd")
    result = run_command("quadsim.run", "--filter", "ekf", "--duration", "0.1", "--out", out, "--no-progress")
    one_line_error(result, "--out", "File name too long")
    assert list(tmp_path.iterdir()) == []


def test_an_output_whose_partial_file_name_is_too_long_is_refused_before_any_work(tmp_path):
    # the name itself fits (255 bytes) but the hidden partial file written beside it would not
    out = tmp_path / ("a" * 247 + ".rrd")
    result = run_command("quadsim.run", "--filter", "ekf", "--duration", "0.1", "--out", out, "--no-progress")
    one_line_error(result, "cannot write", "File name too long")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("module, fragment", [("import_raises", "RuntimeError: this module cannot be imported"),
                                              ("import_exits", "SystemExit: 0")])
def test_a_plugin_module_that_fails_while_importing_is_one_line(module, fragment):
    name = f"tests.data.adversarial.{module}:Filter"
    result = run_command("quadsim.run", "--filter", name, "--duration", "0.1", "--no-progress")
    one_line_error(result, "--filter", name, fragment)


def test_a_plugin_member_that_raises_when_read_is_refused_when_built(tmp_path):
    name = f"{PLUGINS}:MemberRaises"
    result = run_command("quadsim.run", "--filter", name, "--duration", "0.1", "--out", tmp_path / "o.rrd",
                         "--no-progress")
    one_line_error(result, "--filter", name, "RuntimeError: no P yet")


def test_a_plugin_exception_that_cannot_be_printed_is_its_lost_status(tmp_path):
    name = f"{PLUGINS}:MessageRaises"
    result = run_command("quadsim.run", "--filter", f"ekf,{name}", "--duration", "0.1", "--out", tmp_path / "o.rrd",
                         "--metrics", tmp_path / "o.json", "--no-progress")
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    assert f"{name} lost: it raised Unprintable at t = 0.01 s: (its message cannot be shown)" in result.stderr
    assert (tmp_path / "o.rrd").is_file() and (tmp_path / "o.json").is_file()


@pytest.mark.parametrize("name, key, reason", [
    ("imu_rate_tiny.yaml", "sensors.imu.rate_hz", "at least 1e-05"),
    ("airspeed_huge.yaml", "wind.airspeed_mps", "at most 120 m/s"),
    ("w20_tiny_default_airspeed.yaml", "wind.w20_mps", "airspeed_mps defaults to it"),
    ("altitude_tiny.yaml", "wind.altitude_m", "at least 1 and at most 304.8 m"),
    ("sigma_huge.yaml", "wind.sigma_u_mps", "at most 120 m/s"),
    ("length_tiny.yaml", "wind.length_u_m", "at least 1 and at most 1000 m"),
    ("initial_speed_huge.yaml", "initial_state.u", "at most 120 m/s"),
    ("initial_pitch_rate_huge.yaml", "initial_state.q", "at most 100 rad/s"),
])
def test_physical_keys_without_a_bound_before_are_bounded(tmp_path, name, key, reason):
    result = run_command("quadsim.run", "--filter", "ekf", "--config", DATA / name, "--duration", "0.1",
                         "--out", tmp_path / "o.rrd", "--no-progress")
    one_line_error(result, str(DATA / name), key, reason)
    assert list(tmp_path.iterdir()) == []


def test_tune_refuses_a_position_fix_that_does_not_read_every_step(tmp_path):
    # the batched candidates read one bare fix a step: a slower or late fix made every candidate cost inf
    result = run_command("quadsim.tune", "--filter", "ekf", "--sensors", "px4_like", "--duration", "0.5",
                         "--generations", "1", "--population", "4", "--out", tmp_path / "o.yaml", "--no-progress")
    one_line_error(result, "sensors.gnss.rate_hz = 10.0", "once every control step")
    assert list(tmp_path.iterdir()) == []


def test_tune_names_seeds_whose_trajectories_do_not_fit_in_memory(tmp_path):
    result = run_command("quadsim.tune", "--filter", "ekf", "--seeds", "100000000", "--duration", "0.5",
                         "--generations", "1", "--population", "4", "--out", tmp_path / "o.yaml", "--no-progress")
    one_line_error(result, "--seeds = 100000000", "held for the whole search", "of memory")
    assert list(tmp_path.iterdir()) == []


def test_tune_names_a_population_that_does_not_fit_in_memory(tmp_path):
    result = run_command("quadsim.tune", "--filter", "ekf", "--population", str(10**20), "--duration", "0.5",
                         "--generations", "1", "--out", tmp_path / "o.yaml", "--no-progress")
    one_line_error(result, f"--population = {10**20}", "its candidates at once", "of memory")
    assert "run shorter" not in result.stderr
    assert list(tmp_path.iterdir()) == []
