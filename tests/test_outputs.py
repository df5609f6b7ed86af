"""Outputs are safe: suffixes checked, no two outputs on one file, nothing written into the shipped configs/,
sizes refused before any work, and Ctrl-C / SIGTERM leave one line, exit 130 / 143 and no partial file."""

import errno
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadsim.cli import PACKAGE_CONFIGS
from tests.conftest import one_line_error, run_command


def run_cli(*args, module="quadsim.run"):
    return run_command(module, *args, "--no-progress")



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
    from quadsim.config import ConfigError
    from quadsim.loading import load_scenario
    from quadsim.experiment.memory import check_memory
    from quadsim.filters import default_filter_params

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


def test_tune_interrupted_keeps_the_best_so_far_marked_in_one_line_130(tmp_path):
    out = tmp_path / "tuned.yaml"
    proc = subprocess.Popen([sys.executable, "-m", "quadsim.tune", "--filter", "ekf", "--duration", "1",
                             "--tuning", str(DATA / "tuning" / "endless_search.yaml"), "--out", str(out),
                             "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=interruptible)
    busy_for(proc.pid, 6.0)  # past the imports and the tuning trajectory's truth, into the GA's generations
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    assert "Traceback" not in stderr and "interrupted during the search" in lines[-1] and str(out) in lines[-1]
    assert out.read_text().startswith("# INTERRUPTED during the search, after generation")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tuned.trace.csv", "tuned.trace.png", "tuned.yaml"]


def test_sigterm_while_importing_is_one_line_and_143(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "quadsim.run", "--help"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    busy_for(proc.pid, 0.6)  # into the imports (the command's own module loads its stack for seconds of CPU)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, (proc.returncode, stderr)
    assert stdout == "" and stderr.strip() == "python -m quadsim.run: terminated"


# --- an output never replaces an input ------------------------------------------------------------------------

IO = DATA / "io"


@pytest.mark.parametrize("module, given, output", [
    ("quadsim.run", ["--out", "{dir}/r.rrd", "--config", "{dir}/hover_scenario.json"],
     ["--metrics", "{dir}/hover_scenario.json"]),
    ("quadsim.run", ["--out", "{dir}/r.rrd", "--filter", "ekf", "--params", "{dir}/ekf_params.json"],
     ["--metrics", "{dir}/ekf_params.json"]),
    ("quadsim.tune", ["--filter", "ekf", "--config", "{dir}/hover.yaml"], ["--out", "{dir}/hover.yaml"]),
    ("quadsim.tune", ["--filter", "ekf", "--tuning", "{dir}/one_generation.yaml"],
     ["--out", "{dir}/one_generation.yaml"]),
])
def test_an_output_that_is_an_input_is_refused(tmp_path, module, given, output):
    for source, name in ((IO / "hover_scenario.json", "hover_scenario.json"), (IO / "ekf_params.json",
                         "ekf_params.json"), (IO / "hover_scenario.json", "hover.yaml"),
                         (DATA / "tuning" / "one_generation.yaml", "one_generation.yaml")):
        (tmp_path / name).write_bytes(source.read_bytes())
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    args = [a.format(dir=tmp_path) for a in [*given, *output]]
    one_line_error(run_cli(*args, "--duration", "0.3", module=module), given[-2], output[0], args[-1])
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # nothing written, nothing changed


@pytest.mark.parametrize("link", [os.link, os.symlink])
def test_a_link_to_an_input_is_the_input(tmp_path, link):
    from quadsim.cli import check_outputs

    scenario = tmp_path / "s.json"
    scenario.write_bytes((IO / "hover_scenario.json").read_bytes())
    link(scenario, tmp_path / "m.json")
    with pytest.raises(SystemExit) as exit_info:
        check_outputs("prog", {"--metrics": (tmp_path / "m.json", ".json")}, inputs={"--config": scenario})
    assert exit_info.value.code == 2
    check_outputs("prog", {"--metrics": (tmp_path / "other.json", ".json")}, inputs={"--config": scenario})


# --- outputs of one command are replaced together ----------------------------------------------------------------

def full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_run_a_full_disk_between_its_outputs_keeps_both_earlier_ones(tmp_path, monkeypatch):
    import quadsim.cli

    out, metrics = tmp_path / "r.rrd", tmp_path / "m.json"
    out.write_bytes(b"earlier recording")
    metrics.write_bytes(b"{}\n")
    real = quadsim.cli.OutputGroup.write_text

    def half_then_full(self, path, text):  # the metrics' partial begun, then the disk is full
        real(self, path, text[:10])
        full_disk()

    monkeypatch.setattr(quadsim.cli.OutputGroup, "write_text", half_then_full)
    result = run_cli("--filter", "ekf", "--duration", "0.3", "--out", out, "--metrics", metrics)
    assert result.returncode == 4 and "Traceback" not in result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert str(metrics) in line and os.strerror(errno.ENOSPC) in line
    assert out.read_bytes() == b"earlier recording" and metrics.read_bytes() == b"{}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "r.rrd"]  # no partial left


def test_run_a_full_disk_in_the_recording_is_one_line_naming_it(tmp_path, monkeypatch):
    from quadsim.experiment import record

    out = tmp_path / "r.rrd"
    out.write_bytes(b"earlier recording")
    monkeypatch.setattr(record.Recording, "close", lambda self, blueprint=None: full_disk())
    result = run_cli("--filter", "ekf", "--duration", "0.3", "--out", out)
    assert result.returncode == 4 and "Traceback" not in result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert str(out) in line and os.strerror(errno.ENOSPC) in line
    assert out.read_bytes() == b"earlier recording" and [p.name for p in tmp_path.iterdir()] == ["r.rrd"]


def test_tune_a_full_disk_at_its_last_output_keeps_all_three_earlier_ones(tmp_path, monkeypatch):
    import quadsim.tune.outputs

    out = tmp_path / "x.yaml"
    earlier = {p: f"earlier {p.name}".encode() for p in (out, out.with_suffix(".trace.csv"),
                                                        out.with_suffix(".trace.png"))}
    for path, content in earlier.items():
        path.write_bytes(content)
    monkeypatch.setattr(quadsim.tune.outputs, "plot_trace", full_disk)  # the YAML and CSV partials are written first
    result = run_cli("--filter", "ekf", "--duration", "0.3", "--tuning", DATA / "tuning" / "one_generation.yaml",
                     "--out", out, module="quadsim.tune")
    assert result.returncode == 4, result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if "error:" in line]
    assert "Traceback" not in result.stderr and len(lines) == 1
    assert str(out.with_suffix(".trace.png")) in lines[0] and os.strerror(errno.ENOSPC) in lines[0]
    assert {p: p.read_bytes() for p in earlier} == earlier and len(list(tmp_path.iterdir())) == 3
