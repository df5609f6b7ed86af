"""Outputs are safe: suffixes checked, no two outputs on one file, nothing written into the shipped configs/,
sizes refused before any work, and Ctrl-C / SIGTERM leave one line, exit 130 / 143 and no partial file."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadsim.cli import PACKAGE_CONFIGS
from tests.conftest import run_command


def run_cli(*args, module="quadsim.run"):
    return run_command(module, *args, "--no-progress")


def one_line_error(result, *fragments):
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


@pytest.mark.parametrize("args, fragments", [
    (["--out", "{tmp}/x.rrd", "--metrics", "{tmp}/x.rrd"], ["--metrics", ".json"]),
    (["--out", "{tmp}/x.rrd", "--metrics", "{tmp}/x.txt"], ["--metrics", ".json"]),
    (["--out", "{tmp}/x.json"], ["--out", ".rrd"]),
    (["--out", "{tmp}/dir.rrd"], ["--out", "is a directory"]),
    (["--out", "{tmp}/x.rrd", "--metrics", "{tmp}/dir.json"], ["--metrics", "is a directory"]),
    (["--out", "{configs}/x.rrd"], ["--out", "configs"]),
    (["--out", "{tmp}/x.rrd", "--metrics", "{configs}/filters/paper_pf.json"], ["--metrics", "configs"]),
    (["--duration", "inf"], ["--duration", "inf"]),
    (["--duration", "nan"], ["--duration", "nan"]),
    (["--duration", "1e12", "--out", "{tmp}/x.rrd"], ["--duration", "1e12", "at most 86400 s", "timing.duration_s"]),
    (["--duration", "0.015", "--out", "{tmp}/x.rrd"], ["--duration", "0.015", "whole number of control steps of 0.01 s"]),
    (["--duration", "0.004", "--out", "{tmp}/x.rrd"], ["--duration", "0.004", "whole number of control steps of 0.01 s"]),
    (["--seed", str(2**63), "--out", "{tmp}/x.rrd"], ["--seed", str(2**63), "2^63-1"]),
])
def test_outputs_and_sizes_are_checked_before_any_work(tmp_path, args, fragments):
    (tmp_path / "dir.rrd").mkdir()
    (tmp_path / "dir.json").mkdir()
    args = [a.format(tmp=tmp_path, configs=PACKAGE_CONFIGS) for a in args]
    one_line_error(run_cli("--filter", "ekf", *args), *fragments)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.json", "dir.rrd"]  # nothing written, no .partial


def test_two_outputs_on_one_file_are_refused(tmp_path):
    from quadsim.cli import check_outputs

    with pytest.raises(SystemExit) as exit_info:
        check_outputs("prog", {"--a": (tmp_path / "x.json", ".json"), "--b": (tmp_path / "x.json", ".json")})
    assert exit_info.value.code == 2


DATA = Path(__file__).parent / "data"


def test_too_many_particles_names_the_key_and_the_file(tmp_path):
    params = DATA / "bad_params" / "too_many_particles.yaml"
    one_line_error(run_cli("--filter", "pf", "--params", str(params), "--out", str(tmp_path / "x.rrd")),
                   "n_particles", str(params))


@pytest.mark.parametrize("args, fragments", [
    (["--out", "{configs}/filters/paper_ekf_j1.yaml"], ["--out", "configs"]),
    (["--out", "{tmp}/tuned.txt"], ["--out", ".yaml"]),
    (["--duration", "inf"], ["--duration"]),
])
def test_tune_refuses_outputs_and_durations_before_any_work(tmp_path, args, fragments):
    args = [a.format(tmp=tmp_path, configs=PACKAGE_CONFIGS) for a in args]
    before = (PACKAGE_CONFIGS / "filters" / "paper_ekf_j1.yaml").read_bytes()
    one_line_error(run_cli("--filter", "ekf", *args, module="quadsim.tune"), *fragments)
    assert (PACKAGE_CONFIGS / "filters" / "paper_ekf_j1.yaml").read_bytes() == before  # the shipped preset is intact


@pytest.mark.parametrize("duration, fragment", [("0.001", "whole number of control steps of 0.01 s"),
                                                ("2.005", "whole number of control steps of 0.01 s"),
                                                ("1e9", "at most 86400 s")])
def test_campaign_refuses_durations_before_any_trial(tmp_path, duration, fragment):
    one_line_error(run_cli("--filter", "ekf", "--seeds", "2", "--duration", duration, "--out", str(tmp_path / "c"),
                           module="quadsim.campaign"), "--duration", fragment)
    assert not (tmp_path / "c" / "trials").exists() or not any((tmp_path / "c" / "trials").iterdir())


def test_the_memory_estimate_names_what_makes_a_run_too_big():
    from quadsim.config import ConfigError, load_scenario
    from quadsim.experiment.trial import check_memory, default_filter_params

    config = load_scenario(PACKAGE_CONFIGS / "hurricane_cat5.yaml")
    params = default_filter_params(config)
    need = check_memory(config, 6000, {"ekf": params, "pf": params}, available_bytes=2**40)
    assert 5000 * 800 < need < 10 * (6000 * 10 * 160 + 2 * 6000 * 1000 + 5000 * 800)
    with pytest.raises(ConfigError) as err:  # long: the steps dominate
        check_memory(config, 10**8, {"ekf": params}, available_bytes=2**30, duration_option="--duration")
    assert err.value.key == "--duration" and "memory" in str(err.value)
    # the refusal names the budget it compares with, and where the budget comes from
    assert re.search(r"needs about [\d.]+ GB of memory, more than the 0\.8 GB budget \(80% of the 1 GB this "
                     r"machine has available\)", str(err.value)), str(err.value)
    with pytest.raises(ConfigError) as err:  # short but a huge cloud: the particles dominate
        check_memory(config, 100, {"pf": params.replace(n_particles=10**7)}, available_bytes=2**30,
                     params_source="p.yaml")
    assert err.value.key == "n_particles" and str(err.value).startswith("p.yaml")


def test_a_rerun_over_an_earlier_output_replaces_it(tmp_path):
    out = tmp_path / "r.rrd"
    for _ in range(2):
        result = run_cli("--filter", "ekf", "--duration", "0.5", "--out", str(out))
        assert result.returncode == 0, result.stderr
    assert out.stat().st_size > 0 and [p.name for p in tmp_path.iterdir()] == ["r.rrd"]


def interruptible() -> None:
    """``preexec_fn`` of a command a test interrupts: SIGINT back to its default, as a terminal gives it. A shell
    running the suite in the background (``cmd &``) hands its children SIGINT ignored, and Python then installs no
    KeyboardInterrupt for it: the command would not see the test's Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def busy_for(pid: int, cpu_s: float, *, timeout_s: float = 120.0) -> None:
    """Wait until process ``pid`` has run ``cpu_s`` seconds of CPU: a point in its work that a fixed sleep would
    miss on a busy machine (the signal would land in its imports)."""
    tick = os.sysconf("SC_CLK_TCK")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return  # it has ended: the test's assertions say how
        if (int(fields[11]) + int(fields[12])) / tick >= cpu_s:  # utime + stime
            return
        time.sleep(0.05)
    raise AssertionError(f"process {pid} did not reach {cpu_s} s of CPU in {timeout_s} s")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_gives_one_line_its_exit_status_and_keeps_earlier_outputs(tmp_path, sig, code):
    out, metrics = tmp_path / "r.rrd", tmp_path / "m.json"
    out.write_bytes(b"earlier recording")
    metrics.write_text("{}\n")
    proc = subprocess.Popen([sys.executable, "-m", "quadsim.run", "--filter", "ukf", "--duration", "600",
                             "--out", str(out), "--metrics", str(metrics), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=interruptible)
    busy_for(proc.pid, 4.0)  # past the imports (about 2 s of CPU) and into the trial, however loaded the machine
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1
    assert out.read_bytes() == b"earlier recording" and metrics.read_text() == "{}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "r.rrd"]  # no hidden .partial left


def test_tune_interrupted_is_one_line_130_and_writes_nothing(tmp_path):
    out = tmp_path / "tuned.yaml"
    proc = subprocess.Popen([sys.executable, "-m", "quadsim.tune", "--filter", "ekf", "--duration", "20",
                             "--out", str(out), "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=interruptible)
    busy_for(proc.pid, 5.0)  # past the imports and the tuning trajectory's truth, into the GA
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    assert "Traceback" not in stderr and lines[-1].endswith("interrupted; nothing half-written was kept")
    assert list(tmp_path.iterdir()) == []
