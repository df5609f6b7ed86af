import contextlib
import dataclasses
import functools
import importlib
import io
import os
import subprocess
import sys
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from quadsim.config import CONFIG_DIR, ScenarioConfig
from quadsim.loading import load_scenario


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _outputs_in_the_tests_own_directory(tmp_path, monkeypatch):
    """Nothing a test runs writes into the checkout: each test (and every command it starts, which inherits the
    working directory) runs in its own temporary directory, MuJoCo's log file included. The checkout stays
    importable from there (``examples``, ``tests``) through PYTHONPATH."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    log = mujoco.MjLogConfig.get()
    previous = log.logfile
    log.logfile = str(tmp_path / "MUJOCO_LOG.TXT")
    log.set()
    yield
    log.logfile = previous
    log.set()


def run_command(module: str, *args: str) -> subprocess.CompletedProcess:
    """``python -m <module> *args`` run in this process through the command's ``main()``: its exit status and what
    it printed, as ``subprocess.run`` gives them (warnings as Python would print them, on stderr).

    A started interpreter spends seconds importing the stack before it reads its options; tests about what a
    command says and writes need none of that. Tests about the process itself (signals, the interpreter's own
    exit path) start a real one; each command keeps at least one such test."""
    main = importlib.import_module(module).main
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        warnings.simplefilter("default")
        try:
            code = main([str(a) for a in args])
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    for w in caught:
        err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno))
    return subprocess.CompletedProcess([sys.executable, "-m", module, *map(str, args)], code or 0, out.getvalue(),
                                       err.getvalue())


def one_line_error(result: subprocess.CompletedProcess, *fragments: str) -> None:
    """Bad input as every command must refuse it: exit status 2, one line on stderr holding each of ``fragments``,
    no traceback."""
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


@pytest.fixture
def hover_config() -> ScenarioConfig:
    return load_scenario(CONFIG_DIR / "paper_hover.yaml")


def with_timing(config: ScenarioConfig, **timing) -> ScenarioConfig:
    return dataclasses.replace(config, timing=dataclasses.replace(config.timing, **timing))


def build_filter(name, params, model, rng=None):
    """A filter by its registry name (quadsim.filters), as the commands build it; ``rng`` defaults to a fixed one."""
    from quadsim.filters import resolve

    return resolve(name.lower()).build(params, model, np.random.default_rng(0) if rng is None else rng)


@functools.cache
def _hurricane_wind() -> dict:
    from quadsim.filters import unmodelled_wind

    return unmodelled_wind(load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"))


def paper_params(dt_s=0.01, **options):
    """``estimators.default_params`` sized to the paper's Category 5 scenario (Q from its wind, R = 0.01 m^2), as
    ``quadsim.filters.default_filter_params`` sizes it: estimators itself knows no scenario."""
    from estimators import default_params

    options.setdefault("measurement_var_m2", 0.01)
    return default_params(dt_s, **{**_hurricane_wind(), **options})
