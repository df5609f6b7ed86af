"""``python -m quadsim.campaign``: Monte Carlo over scenarios, seeds and filters, on local processes or a Dask cluster.

Examples::

    python -m quadsim.campaign --filter ekf,ukf,pf --seeds 20
    python -m quadsim.campaign --filter ekf,ukf,pf --seeds 20 --duration 30 --out runs/campaign \\
        --config configs/mil_light.yaml configs/mil_moderate.yaml configs/mil_severe.yaml configs/hurricane_cat5.yaml
    python -m quadsim.campaign --filter ukf,pf --seeds 100 --params ukf=configs/filters/paper_ukf_j1.yaml \\
        --scheduler tcp://scheduler:8786

A trial is one (scenario, seed, filter): ``run_trial`` with that one filter. Its truth and measurements depend only
on the scenario and the seed (``quadsim.seeding`` names each stream), so every filter at a seed sees the same data
and the filters can be compared seed by seed; each row carries a digest of that data to prove it.

The store is ``OUT/trials/<trial id>.json``, one file per finished trial, written by the client the moment the
trial's result arrives (temporary file, fsync, ``os.replace``). The trial id hashes everything the trial computes
with: the resolved scenario, the resolved filter parameters, the filter, the seed and the duration. Running the same
command again therefore skips the finished trials and runs only the rest; a killed campaign loses at most the
trials in flight and never duplicates one; Ctrl-C (exit status 130) and SIGTERM (143) stop it the same way,
keeping every finished trial. A filter that breaks down inside a trial is "lost" (its filter status) and the
trial is a result; a filter that cannot be built at all is refused while loading (exit status 2), and a trial
that raises before it can run (a filter whose build fails at one seed) is stored with status "error".
A worker that dies is reported, one line per trial it had, and the scheduler runs those trials again on another
worker; a trial that keeps killing workers is left out and runs again next time. Each row records the trial's
truth and filter statuses and a digest of the code that computed it. ``OUT/trials.parquet`` (one row per trial of
this campaign) and ``OUT/report.md`` with its plots are rebuilt from the store at the end of every run.

The plan is lazy (its size is arithmetic), and a campaign of more than ``MAX_TRIALS`` trials is refused before
any work, since the store holds one file per trial.

Trials always go through a ``dask.distributed`` Client: a LocalCluster of ``--workers`` single-threaded processes
when no ``--scheduler`` is given, the scheduler at that address otherwise (``dask scheduler`` + ``dask worker``,
or dask-jobqueue). Workers need this package installed; they receive the loaded configuration, not file paths.
"""

from __future__ import annotations

if __name__ == "__mp_main__":
    # A worker process of the command's local cluster: multiprocessing's spawn imports the command's module first
    # thing. Ctrl-C reaches the whole process group and is the command's to handle (it stops the trials and closes
    # the cluster); ignored from here, before any other import, a worker cannot print a KeyboardInterrupt
    # traceback while it starts.
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
import quadsim.cli  # noqa: F401,E402  (first: an interrupt during the slower imports below is one line)

import dataclasses
import functools
import hashlib
import itertools
import json
import logging
import os
import re
import shlex
import signal
import socket
import sys
import threading
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimators import FilterParams
from quadsim.cli import (EXIT_FAILED_RUN, MAX_SEED, ArgumentParser, Terminated, check_outputs, duration_option,
                         fail, filter_list_option, handled_signals, path_option, progress_bar, reported_errors, seed_option,
                         written_atomically)
from quadsim.config import CONFIG_DIR, MODEL_PATH, SENSOR_PRESETS, ConfigError, ScenarioConfig, with_sensor_preset
from quadsim.loading import load_filter_params, load_scenario
from quadsim.experiment.metrics import finite_or_none, metrics_dict  # metrics_dict: the one schema of a trial's results
from quadsim.experiment.estimator_run import check_filter
from quadsim.experiment.memory import check_memory
from quadsim.experiment.trial import run_trial
from quadsim.experiment.vehicles import gust_record
from quadsim.filters import default_params_for, estimator_names, resolve
from quadsim.registry import FILTERS
from quadsim.wind import turbulence_params
from quadsim.world.sensors import warn_silent_sensors

PROG = "python -m quadsim.campaign"
DEFAULT_CONFIG = CONFIG_DIR / "hurricane_cat5.yaml"
DEFAULT_OUT = Path("runs/campaign")
CONNECT_TIMEOUT_S = 5.0
#: One BLAS/OpenMP thread per worker process: two workers on two cores, and numpy's threads would only fight.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Columns whose values depend on the machine's load, not on the trial's inputs.
TIMING_COLUMNS = ("step_time_us_median", "step_time_us_p95", "wall_time_s", "worker")


# --- what a trial is -------------------------------------------------------------------------------------------


def _digest(*parts: object) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def scenario_hash(config: ScenarioConfig) -> str:
    """Hash of the resolved scenario (every field, defaults included; not the file's comments or path)."""
    return _digest(dataclasses.asdict(config) | {"source": None})[:16]


def params_hash(params: FilterParams) -> str:
    """Hash of the resolved filter parameters (defaults included)."""
    fields = {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    return _digest({k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in fields.items()})[:16]


@dataclass(frozen=True)
class TrialSpec:
    """One (scenario, seed, filter) with everything a worker needs to run it.

    ``config_path`` and ``params_path`` ("default" for the filter's defaults, ``default_params_for``) are labels for
    the table; the worker uses the loaded ``config`` and ``params``. ``config_hash`` and ``params_hash`` are computed
    when not given; a plan passes them in, so that hashing a scenario costs once per campaign, not once per trial.
    """

    config: ScenarioConfig
    config_path: str
    filter: str
    params: FilterParams
    params_path: str
    seed: int
    duration_s: float
    config_hash: str = field(default="", repr=False, compare=False)
    params_hash: str = field(default="", repr=False, compare=False)

    def __post_init__(self):
        if not self.config_hash:
            object.__setattr__(self, "config_hash", scenario_hash(self.config))
        if not self.params_hash:
            object.__setattr__(self, "params_hash", params_hash(self.params))

    @property
    def trial_id(self) -> str:
        key = _digest(self.config_hash, self.params_hash, self.filter, self.seed, repr(float(self.duration_s)))[:12]
        name = re.sub(r"[^A-Za-z0-9_.-]", "_", self.config.name)
        return f"{name}_{self.filter}_seed{self.seed}_{key}"

    def describe(self) -> dict:
        """The configuration columns of the trial's row."""
        wind = self.config.wind
        turbulence = turbulence_params(wind) if wind.model != "none" else None
        is_pf = resolve(self.filter).particles
        return {
            "trial_id": self.trial_id, "scenario": self.config.name, "config_path": self.config_path,
            "config_hash": self.config_hash, "filter": self.filter, "params_path": self.params_path,
            "params_hash": self.params_hash, "seed": self.seed, "duration_s": float(self.duration_s),
            "n_steps": self.config.timing.n_control_steps(self.duration_s),
            "control_step_s": self.config.timing.control_step_s, "controller": self.config.control.controller,
            "wind_model": wind.model,
            "w20_mps": wind.w20_mps,
            "sigma_u_mps": turbulence.sigma_u_mps if turbulence else 0.0,
            "sigma_w_mps": turbulence.sigma_w_mps if turbulence else 0.0,
            "n_particles": self.params.n_particles if is_pf else None,
            "resampling": self.params.resampling if is_pf else None,
        }


#: The most trials one campaign may plan. The store keeps one file per trial in a single folder (about 1.4 KB of
#: JSON, so one 4 KB block and one inode each), the client fsyncs each as it arrives (about 4 ms here), and every
#: run rebuilds trials.parquet by reading every file (about 0.1 ms each). At a million trials that is 4 GB, an hour
#: of fsyncs spread over the campaign and a minute and a half per rebuild; ten times more would take more inodes
#: than an ordinary disk has (a default ext4 file system has one per 16 KB: 6.5 million on 100 GB), and is far
#: beyond one cluster anyway (a 60 s trial takes seconds of CPU). Larger studies are several campaigns over
#: disjoint seeds (--seed) in separate --out folders.
MAX_TRIALS = 1_000_000


class CampaignPlan:
    """Every (scenario, seed, filter) of a campaign, seed-major so that a partial campaign holds whole seeds
    (paired data). Lazy: its size is arithmetic and its trials are made one at a time as it is iterated, so
    planning costs nothing whatever the number of seeds; each scenario and parameter set is hashed once."""

    def __init__(self, configs: list[tuple[str, ScenarioConfig]], filters: list[str],
                 params: dict[str, tuple[str, object]], seeds: range, duration_s: float | None):
        self.configs, self.filters, self.seeds, self.duration_s = list(configs), list(filters), seeds, duration_s
        self._resolved, self._config_hashes = {}, {}
        for path, config in self.configs:
            c_hash = self._config_hashes[path] = scenario_hash(config)
            for name in self.filters:
                defaults = default_params_for(name, config)
                label, preset = params.get(name, ("default", None))
                resolved = preset.apply(defaults) if preset is not None else defaults
                self._resolved[path, name] = label, resolved, c_hash, params_hash(resolved)

    def config_hash(self, path: str) -> str:
        """The ``scenario_hash`` of the scenario read from ``path``."""
        return self._config_hashes[path]

    def __len__(self) -> int:
        return len(self.seeds) * len(self.configs) * len(self.filters)

    def __iter__(self):
        for seed in self.seeds:
            for path, config in self.configs:
                duration = config.timing.duration_s if self.duration_s is None else self.duration_s
                for name in self.filters:
                    label, params, c_hash, p_hash = self._resolved[path, name]
                    yield TrialSpec(config=config, config_path=path, filter=name, params=params, params_path=label,
                                    seed=seed, duration_s=duration, config_hash=c_hash, params_hash=p_hash)


def plan_trials(configs: list[tuple[str, ScenarioConfig]], filters: list[str],
                params: dict[str, tuple[str, object]], seeds: range, duration_s: float | None) -> CampaignPlan:
    """Every (scenario, seed, filter) as a lazy ``CampaignPlan``.

    ``params[filter] = (label, FilterParamsFile or None)``; None means the scenario's defaults.
    """
    return CampaignPlan(configs, filters, params, seeds, duration_s)


def flatten_metrics(metrics: dict, name: str) -> dict:
    """The metrics of one filter (as ``metrics_dict`` gives them) as flat columns, with the trial's statuses.

    ``status`` is the truth status (complete, unstable, crashed, nonfinite, aborted), ``crash_time_s`` the time of a crash
    (None otherwise), ``filter_status`` ok, lost or collapsed and ``status_detail`` why; metrics written before
    these existed read as a complete trial with filter status ok."""
    f = metrics["filters"][name]
    row = {f"rmse_{state}": v for state, v in f["rmse"].items()}
    row |= {"rmse_position": f["rmse_position"], "nees_mean": f["nees_mean"],
            "nees_lo_95": f["nees_bounds_95"][0], "nees_hi_95": f["nees_bounds_95"][1],
            "nis_mean": f["nis_mean"], "nis_lo_95": f["nis_bounds_95"][0], "nis_hi_95": f["nis_bounds_95"][1],
            "cost_j1": f["cost_j1"], "cost_j2": f["cost_j2"],
            "step_time_us_median": f["step_time_us"]["median"], "step_time_us_p95": f["step_time_us"]["p95"],
            "measurement_rmse_p_n": metrics["measurement_rmse"]["p_n"],
            "measurement_rmse_h": metrics["measurement_rmse"]["h"],
            "degenerate_updates": f["degenerate_updates"], "underflow_updates": f["underflow_updates"]}
    row |= {f"nis_mean_{sensor}": v["mean"] for sensor, v in f.get("nis_by_sensor", {}).items()}
    # a filter with gust states: its wind RMSE per axis, and the true gusts' RMS (None for the others)
    wind, gust = f.get("wind_rmse") or {}, metrics.get("gust_rms") or {}
    row |= {f"wind_rmse_{axis}": wind.get(axis) for axis in ("u_g", "w_g")}
    row |= {f"gust_rms_{axis}": gust.get(axis) for axis in ("u_g", "w_g")}
    status = metrics.get("status", "complete")
    row |= {"status": _LEGACY_STATUS.get(status, status), "crash_time_s": metrics.get("crash_time_s"),
            "filter_status": f.get("status", "ok"), "status_detail": f.get("status_detail")}
    row["closed_loop"] = "flight" in f
    if "flight" in f:  # closed loop: how the filter's own vehicle flew (the flight envelope of the report)
        flight = f["flight"]
        tracking = flight.get("tracking_rmse") or {}
        crashed = flight["status"] == "crashed"
        row |= {"tracking_rmse_position": flight.get("tracking_rmse_position"),
                "tracking_rmse_p_n": tracking.get("p_n"), "tracking_rmse_h": tracking.get("h"),
                "tracking_p95": flight.get("tracking_p95"), "tracking_max": flight.get("tracking_max"),
                # time aloft: until the (interpolated) touchdown, else the whole flight
                "flight_time_s": flight["crash_time_s"] if crashed else flight["simulated_s"],
                **{key: flight.get(key) for key in ("saturation_fraction", "pitch_min_rad", "pitch_max_rad",
                                                    "effort_thrust_rms_n", "effort_torque_rms_nm")}}
    return row


#: Truth status names of older metrics, read as today's.
_LEGACY_STATUS = {"non-finite state": "nonfinite"}


#: Modules that never change a trial's numbers: editing them does not mark trials as computed by other code.
_NOT_IN_TRIALS = {"quadsim/report/", "quadsim/experiment/statistics.py", "quadsim/tune.py",
                  "quadsim/experiment/record.py",
                  "estimators/batched.py"}


def digest_of_code(root: Path, model_path: Path, *, packages=("quadsim", "estimators"),
                   excluded=frozenset(_NOT_IN_TRIALS)) -> str:
    """Hash of every ``.py`` file of ``packages`` under ``root`` (subpackages included) but ``excluded``
    (paths relative to ``root``; one ending in ``/`` a whole folder), and of the model file."""
    def kept(path: Path) -> bool:
        name = path.relative_to(root).as_posix()
        return not any(name == e or e.endswith("/") and name.startswith(e) for e in excluded)

    files = sorted(p for package in packages for p in (root / package).rglob("*.py") if kept(p))
    digest = hashlib.sha256()
    for path in [*files, model_path]:
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:12]


@functools.cache
def code_digest() -> str:
    """Hash of the code a trial runs (``quadsim``, ``estimators`` and their subpackages, the MJCF), read once
    per process.

    Not part of the trial id, so that a campaign survives edits elsewhere; the report warns when the trials of a
    campaign were computed by more than one version."""
    return digest_of_code(MODEL_PATH.parents[1], MODEL_PATH)


@functools.cache
def plugin_digest(filter_name: str) -> str | None:
    """Hash of the source file of a ``module:attribute`` filter (None for the package's own filters, which
    ``code_digest`` covers), so that editing a plug-in between resumed runs is seen as a change of code."""
    if ":" not in filter_name:
        return None
    import importlib.util

    spec = importlib.util.find_spec(filter_name.partition(":")[0])
    origin = Path(spec.origin) if spec is not None and spec.origin else None
    return hashlib.sha256(origin.read_bytes()).hexdigest()[:12] if origin and origin.is_file() else None


def run_spec(spec: TrialSpec) -> dict:
    """Run one trial (in a worker) and return its row: configuration, metrics, data digest, wall time.

    An exception out of the trial (a filter whose build fails at this seed, say; a filter breaking down is "lost" inside
    the trial, not an exception) is the trial's outcome: the row has status "error", the message in ``error`` and
    no metrics, and it is stored like any other, because the same inputs would fail the same way again. The row's
    ``code_digest`` covers the package and, for a ``module:attribute`` filter, that module's file. Failures
    outside the trial (a lost worker) are not rows: the scheduler
    runs the trial again, or the next run of the campaign does.
    """
    t0 = time.perf_counter()
    try:
        result = run_trial(spec.config, seed=spec.seed, duration_s=spec.duration_s,
                           filters={spec.filter: spec.params})
        # What every filter at this seed must share, open or closed loop: the gusts its vehicle flies in (the
        # sensor noise comes from the seed's streams too), the whole record: a vehicle that crashes early has
        # flown only part of it
        gust = gust_record(spec.config, spec.seed, spec.config.timing.n_control_steps(spec.duration_s))
        data = b"" if gust is None else gust.tobytes()
        outcome = flatten_metrics(metrics_dict(result, spec.duration_s), spec.filter) | {
            "error": None, "truth_digest": hashlib.sha256(data).hexdigest()[:16]}
    except Exception as err:
        outcome = {"status": "error", "error": _one_line(err), "truth_digest": None, "crash_time_s": None,
                   "filter_status": None, "status_detail": None}
    wall = time.perf_counter() - t0
    plugin = plugin_digest(spec.filter)
    digest = code_digest() if plugin is None else f"{code_digest()}+{plugin}"
    return spec.describe() | outcome | {"code_digest": digest, "wall_time_s": wall,
                                        "worker": f"{socket.gethostname()}:{os.getpid()}"}


# --- the store: one file per finished trial, and the table ----------------------------------------------------


class TrialStore:
    """``DIR/trials/<trial id>.json`` per finished trial; ``DIR/trials.parquet`` assembled from them."""

    #: what the store writes in ``DIR`` (besides the trial files in ``trials/``)
    WRITES = ("trials", "trials.parquet", ".lock")

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self.trials_dir = self.directory / "trials"

    def path(self, trial_id: str) -> Path:
        return self.trials_dir / f"{trial_id}.json"

    @contextmanager
    def locked(self, prog: str):
        """Hold ``DIR/.lock`` (an exclusive ``flock``) while a campaign writes the store; a second campaign into
        the same ``DIR`` is refused in one line. Two at once would run the same missing trials twice and each
        rebuild the table and the report from its own plan, the last silently replacing the other's. The lock
        goes with the process that holds it, however that process ends."""
        import fcntl

        self.directory.mkdir(parents=True, exist_ok=True)
        lock_path = self.directory / ".lock"
        with open(lock_path, "a+") as f:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                f.seek(0)
                holder = f.read().strip() or "another process"
                fail(prog, f"--out {self.directory} is in use by another campaign ({holder}); wait for it to "
                           "finish or give another --out")
            f.seek(0)
            f.truncate()
            f.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
            f.flush()
            try:
                yield
            finally:
                f.seek(0)
                f.truncate()
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)

    def finished(self) -> set[str]:
        """Ids of the trials stored so far (a crash mid-write leaves only a hidden ``.partial``, ignored)."""
        if not self.trials_dir.is_dir():
            return set()
        return {p.stem for p in self.trials_dir.glob("*.json")}

    def save(self, row: dict) -> Path:
        """Write one trial durably: temporary file, fsync, atomic rename."""
        self.trials_dir.mkdir(parents=True, exist_ok=True)
        path = self.path(row["trial_id"])
        with written_atomically(path) as partial, open(partial, "w") as f:
            f.write(json.dumps(finite_or_none(row), indent=1, allow_nan=False) + "\n")
            f.flush()
            os.fsync(f.fileno())
        return path

    def load(self, trial_id: str) -> dict:
        """The stored row of ``trial_id``; ValueError naming the file when it is not one."""
        path = self.path(trial_id)
        try:
            row = json.loads(path.read_text())
        except ValueError as err:
            raise ValueError(f"{path.name} is not a stored trial ({_one_line(err)})") from None
        if not isinstance(row, dict):
            raise ValueError(f"{path.name} is not a stored trial (not a JSON object)")
        return row

    def table(self, specs):
        """One row per finished trial among ``specs`` (any iterable of TrialSpec), in campaign order (a DataFrame)."""
        import pandas as pd

        done = self.finished()
        rows = [self.load(s.trial_id) for s in specs if s.trial_id in done]
        frame = pd.DataFrame(rows)
        for column in ("status", "filter_status", "status_detail", "crash_time_s", "error"):
            if len(frame) and column not in frame:  # stores written before these columns existed
                frame[column] = None
        for column in ("n_particles", "degenerate_updates", "underflow_updates"):
            if column in frame:
                frame[column] = frame[column].astype("Int64")
        return frame

    def write_table(self, specs, frame=None) -> Path:
        """Write ``DIR/trials.parquet`` from ``frame``, or from the store when ``frame`` is None."""
        frame = self.table(specs) if frame is None else frame
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / "trials.parquet"
        with written_atomically(path) as partial:
            frame.to_parquet(partial, index=False)
        return path


# --- the scheduler ---------------------------------------------------------------------------------------------


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached or lost its connection (one line)."""


def _ignore_interrupts_plugin():
    """A worker plug-in by which a worker ignores SIGINT, as the command's workers do from their start (see the
    top of this module): the same for a cluster started by another program, and for the workers that replace lost
    ones. (Defined here so that importing this module does not import distributed; the class travels to the
    workers by value.)"""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreInterrupts(WorkerPlugin):
        name = "quadsim-ignore-interrupts"
        idempotent = True

        def setup(self, worker):
            import signal

            signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreInterrupts()


@contextmanager
def _signals_deferred():
    """While a LocalCluster starts or stops: SIGINT and SIGTERM are held and acted on at the end of the block, so
    that a half-started or half-closed cluster never meets an exception (it would leave tracebacks at exit).
    Does nothing outside the main thread, where signals cannot be handled."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = {signum: signal.signal(signum, lambda number, frame: received.append(number))
                for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for signum in dict.fromkeys(received):  # now, as it would have been then
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


@contextmanager
def _workers_spawned_ignoring_sigint():
    """While a LocalCluster starts: its worker processes are spawned with SIGINT ignored from the moment they
    exist (through a two-line shell wrapper of this interpreter, ``trap '' INT``), so that a Ctrl-C to the process
    group in that window cannot print a KeyboardInterrupt traceback from a worker still importing
    ``multiprocessing``, before the top of this module can ignore it. An ignored SIGINT survives ``exec``, and
    Python then installs no handler of its own."""
    import multiprocessing
    import tempfile

    with tempfile.TemporaryDirectory(prefix="quadsim-worker-") as directory:
        wrapper = Path(directory) / "python"
        wrapper.write_text(f"#!/bin/sh\ntrap '' INT\nexec {shlex.quote(sys.executable)} \"$@\"\n")
        wrapper.chmod(0o755)
        multiprocessing.set_executable(str(wrapper))
        try:
            yield
        finally:
            multiprocessing.set_executable(sys.executable)


@contextmanager
def dask_client(scheduler: str | None, *, workers: int = 2, connect_timeout_s: float = CONNECT_TIMEOUT_S):
    """A ``distributed.Client``: a LocalCluster of ``workers`` single-threaded processes, or ``scheduler``."""
    import dask
    from distributed import Client, LocalCluster

    # Connection failures are reported by us in one line; distributed's own logs would add tracebacks.
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {})) | WORKER_ENV
    cluster = client = None
    try:
        with dask.config.set({"distributed.nanny.pre-spawn-environ": environ,
                              "distributed.comm.timeouts.connect": f"{connect_timeout_s}s"}):
            if scheduler is None:
                with _signals_deferred(), _workers_spawned_ignoring_sigint():
                    # No dashboard, and the scheduler's small HTTP server on a free port: no clash with another
                    # cluster.
                    cluster = LocalCluster(n_workers=workers, processes=True, threads_per_worker=1,
                                           host="127.0.0.1", dashboard_address=None, silence_logs=logging.CRITICAL,
                                           scheduler_kwargs={"dashboard": False,
                                                             "dashboard_address": "127.0.0.1:0"})
                    client = Client(cluster)
                    client.register_plugin(_ignore_interrupts_plugin())
            else:
                try:
                    client = Client(scheduler, timeout=connect_timeout_s)
                except (OSError, TimeoutError) as err:
                    raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler} within "
                                         f"{connect_timeout_s:g} s ({_one_line(err)})") from None
                except Exception as err:  # a bad address, or something that does not speak Dask's protocol
                    raise SchedulerError(f"cannot connect to a Dask scheduler at {scheduler} "
                                         f"({_one_line(err)})") from None
        yield client
    finally:
        with _signals_deferred():
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()


def _one_line(err: BaseException) -> str:
    text = str(err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0]}" if text else type(err).__name__


@dataclass(frozen=True)
class CampaignOutcome:
    n_total: int
    n_done_before: int
    n_run: int
    failures: dict[str, str]  # trial id -> one-line error
    lost_workers: tuple[str, ...] = ()  # addresses of the workers that died during the run
    retried: tuple[str, ...] = ()  # trial ids that were running on them and were run again


class _WorkerLosses:
    """Listens to the scheduler for workers that leave unexpectedly and says so: one line per trial that was
    running or queued on one (the scheduler runs it again), or one for a lost worker that had none of ours."""

    def __init__(self, client, trial_of_key: dict, *, write=None):
        self.client, self.trial_of_key = client, trial_of_key
        self.write = write or (lambda line: print(line, file=sys.stderr))
        self.workers: list[str] = []
        self.retried: list[str] = []
        self._lock = threading.Lock()

    def __enter__(self):
        self.client.subscribe_topic("all", self.handle)
        return self

    def __exit__(self, *exc):
        self.client.unsubscribe_topic("all")
        return False

    def handle(self, event) -> None:
        _, message = event
        if not isinstance(message, dict) or message.get("action") != "remove-worker" or message.get("expected"):
            return
        worker = str(message.get("worker", "?"))
        trials = sorted(self.trial_of_key[k] for k in message.get("processing-tasks", ()) if k in self.trial_of_key)
        with self._lock:
            self.workers.append(worker)
            self.retried += trials
        if not trials:
            self.write(f"{PROG}: worker {worker} was lost (it was running no trial of this campaign)")
        for trial in trials:
            self.write(f"{PROG}: worker {worker} was lost; trial {trial}, running or queued there, runs again")


def _cluster_threads(client) -> int:
    try:
        return sum(client.nthreads().values())
    except Exception:  # a scheduler that went away: the loop below finds out and reports it
        return 0


def count_finished(specs, store: TrialStore) -> int:
    """How many trials of ``specs`` are in ``store`` (one pass over the plan)."""
    done = store.finished()
    return sum(1 for s in specs if s.trial_id in done) if done else 0


def run_campaign(specs, store: TrialStore, client, *, progress: bool = False,
                 min_in_flight: int = 64) -> CampaignOutcome:
    """Run the trials of ``specs`` (a plan, or any re-iterable of TrialSpec) not yet in ``store`` on ``client``;
    store each as it finishes.

    Trials are submitted as the plan is walked, keeping about four per worker thread (at least
    ``min_in_flight``) queued on the cluster: memory stays bounded whatever the campaign's size, and an
    interrupted campaign has little to cancel. A worker that dies is reported; the scheduler runs its trial
    again, and a trial that kills several workers ends as a failure (``failures``), retried on the next run."""
    from distributed import as_completed

    done = store.finished()
    n_total = len(specs) if hasattr(specs, "__len__") else sum(1 for _ in specs)
    n_done = sum(1 for s in specs if s.trial_id in done) if done else 0
    failures: dict[str, str] = {}
    n_run = 0
    todo = (s for s in specs if s.trial_id not in done)
    # Keys name the trials (readable on a dashboard) plus a token: a key reused from an earlier, cancelled
    # submission to the same scheduler could be mistaken for it.
    token = uuid.uuid4().hex[:8]
    trial_of_key: dict[str, str] = {}
    in_flight = set()
    queue = as_completed()

    def submit(n: int) -> None:
        for spec in itertools.islice(todo, n):
            future = client.submit(run_spec, spec, key=f"{spec.trial_id}-{token}", pure=False)
            trial_of_key[future.key] = spec.trial_id
            in_flight.add(future)
            queue.add(future)

    window, checked = max(min_in_flight, 4 * _cluster_threads(client)), time.monotonic()
    with progress_bar(n_total - n_done, "campaign", enabled=progress, unit="trial") as bar, \
            _WorkerLosses(client, trial_of_key, write=lambda line: bar.write(line, file=sys.stderr)) as losses:
        try:
            submit(window)
            for future in queue:
                in_flight.discard(future)
                trial = trial_of_key.pop(future.key)
                if future.status == "finished":
                    store.save(future.result())
                    n_run += 1
                else:
                    failures[trial] = _one_line(future.exception())
                bar.update(1)
                future.release()
                if time.monotonic() - checked > 10:  # workers may join (an adaptive cluster) or leave
                    window, checked = max(min_in_flight, 4 * _cluster_threads(client)), time.monotonic()
                submit(window - len(in_flight))
        finally:
            client.cancel(list(in_flight))
    return CampaignOutcome(n_total=n_total, n_done_before=n_done, n_run=n_run, failures=failures,
                           lost_workers=tuple(losses.workers), retried=tuple(losses.retried))


# --- the command -----------------------------------------------------------------------------------------------


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def build_parser() -> ArgumentParser:
    """The command's options (``--help`` names each default)."""
    p = ArgumentParser(prog=PROG, description="Run every (scenario, seed, filter) trial in worker processes or on a "
                       "Dask cluster, keep each finished trial, and write OUT/trials.parquet and OUT/report.md. "
                       "Run the same command again to resume.")
    p.add_argument("--filter", type=filter_list_option, default="all", metavar="NAME[,NAME...]",
                   help=f"comma-separated filters: registered ({', '.join(FILTERS.names())}) or module:attribute, "
                        "as run takes them; all: every registered estimator, the oracle aside, that every --config "
                        "scenario can run with its sensors (default: all)")
    p.add_argument("--seeds", type=int, required=True, metavar="N", help="number of seeds per scenario (required)")
    p.add_argument("--seed", type=seed_option, default=0, metavar="S",
                   help="first seed: the trials run seeds S .. S+N-1 (default: 0)")
    p.add_argument("--config", type=path_option, nargs="+", default=[DEFAULT_CONFIG], metavar="PATH",
                   help=f"scenario YAMLs (default: {DEFAULT_CONFIG.relative_to(CONFIG_DIR.parent)})")
    p.add_argument("--params", nargs="+", default=[], metavar="[FILTER=]PATH",
                   help="filter parameter YAMLs, one per filter: FILTER=PATH, or PATH for the filter its `filter:` "
                        "key names (default: none; filters without one use the scenario's defaults)")
    p.add_argument("--duration", type=duration_option, default=None, metavar="SECONDS",
                   help="simulated time per trial, a whole number of control steps (default: each config's "
                        "timing.duration_s)")
    p.add_argument("--workers", type=int, default=2, metavar="N",
                   help="local worker processes, one thread each, at most one per core (default: 2; ignored with "
                        "--scheduler)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (e.g. tcp://host:8786) instead of local processes (default: none, "
                        "local processes)")
    p.add_argument("--out", type=path_option, default=DEFAULT_OUT, metavar="DIR",
                   help=f"output directory (default: {DEFAULT_OUT}); one campaign at a time may write it")
    p.add_argument("--sensors", default=None, choices=tuple(SENSOR_PRESETS), metavar="PRESET",
                   help=f"the sensors the vehicle carries, a preset: {', '.join(SENSOR_PRESETS)} (default: each "
                        "scenario's sensors: section, else paper, the position fix every control step)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: a bar on stderr)")
    return p


def parse_args(argv: list[str] | None):
    p = build_parser()
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error(f"--seeds must be at least 1, got {args.seeds}")
    if args.seed + args.seeds - 1 > MAX_SEED:
        p.error(f"--seed {args.seed} --seeds {args.seeds} reach seed {args.seed + args.seeds - 1}, beyond 2^63-1 = "
                f"{MAX_SEED}")
    if args.workers < 1:
        p.error(f"--workers must be at least 1, got {args.workers}")
    if len(set(map(str, args.config))) != len(args.config):
        p.error("--config lists a file twice")
    # Refused now, from the sizes alone: the plan is lazy, but the store is one file per trial (see MAX_TRIALS).
    if args.filter == "none":
        p.error("--filter none: a campaign needs at least one filter")
    args.filter = None if args.filter == "all" else list(args.filter)  # None: what every scenario can run
    n_filters = len(args.filter) if args.filter is not None else len(estimator_names())
    n_trials = args.seeds * len(args.config) * n_filters
    if n_trials > MAX_TRIALS:
        p.error(f"--seeds {args.seeds} makes {n_trials} trials ({len(args.config)} scenarios x {args.seeds} seeds x "
                f"{n_filters} filters), more than the {MAX_TRIALS} one campaign may hold (one file per trial); "
                "split it into campaigns over disjoint seeds (--seed) with separate --out folders")
    return args


def campaign_filters(requested: list[str] | None, configs: list[tuple[str, ScenarioConfig]]) -> list[str]:
    """The filters of the campaign: ``requested`` (``--filter``), each checked against every scenario's sensors
    (a ConfigError naming the filter, the option and the file), or by default every estimator all of ``configs``
    can run (``estimator_names``), in registration order."""
    if requested is None:
        runnable = [set(estimator_names(config)) for _, config in configs]
        return [name for name in estimator_names() if all(name in r for r in runnable)]
    for name in requested:
        needs = resolve(name).needs_sensor
        for path, config in configs:
            if needs is not None and needs not in config.sensors.names:
                raise ConfigError("--filter", name, f"needs a{'n' * (needs[0] in 'aeiou')} {needs}, which scenario "
                                  f"{config.name} does not carry (its sensors: {', '.join(config.sensors.names)}); "
                                  f"give it one: --sensors px4_like, or a sensors.{needs} section", path)
    return list(requested)


def load_params(entries: list[str], filters: list[str]) -> dict[str, tuple[str, object]]:
    """``--params`` entries -> {filter: (path, FilterParamsFile)}; ConfigError on any misuse."""
    out: dict[str, tuple[str, object]] = {}
    for entry in entries:
        head, sep, tail = entry.partition("=")
        named = sep and re.fullmatch(r"[A-Za-z0-9_.:]+", head)  # a registered name or module:attribute
        path = tail if named else entry
        if not path.strip():  # an empty path would be read as the current folder
            raise ConfigError("--params", entry, "names no file: give FILTER=PATH or PATH")
        preset = load_filter_params(path)
        name = head if named else preset.filter
        if name is None:
            raise ConfigError("--params", entry, "names no filter (no `filter:` key): give it as FILTER=PATH")
        if name not in filters:
            raise ConfigError("--params", entry, f"is for {name}, which --filter does not run")
        if name in out:
            raise ConfigError("--params", entry, f"a second file for {name} (first: {out[name][0]})")
        if preset.filter is not None and preset.filter != name:
            print(f"{PROG}: note: {path} was tuned for {preset.filter}; using it for {name}", file=sys.stderr)
        out[name] = (path, preset)
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with handled_signals(PROG):  # loading and planning too: a Ctrl-C there is one line and 130 as well
        return _main(args)


def _main(args) -> int:
    with reported_errors(PROG):
        configs = [(str(path), with_sensor_preset(load_scenario(path), args.sensors)) for path in args.config]
        names = [c.name for _, c in configs]
        if len(set(names)) != len(names):
            raise ConfigError("--config", [str(p) for p in args.config], "two scenarios share a name")
        args.filters = campaign_filters(args.filter, configs)
        if not args.filters:
            raise ConfigError("--config", [str(p) for p in args.config], "no registered estimator can run in every "
                              "one of these scenarios: give --filter")
        params = load_params(args.params, args.filters)
        seeds = range(args.seed, args.seed + args.seeds)
        specs = plan_trials(configs, args.filters, params, seeds, args.duration)
        # Each trial must hold whole control steps and fit in a worker's memory: refused now, not stored as errors.
        for path, config in configs:
            duration = config.timing.duration_s if args.duration is None else args.duration
            n_steps = config.timing.check_duration(duration, "--duration" if args.duration else "timing.duration_s",
                                                   path if args.duration is None else None)
            warn_silent_sensors(PROG, config, duration)
            for name in args.filters:
                defaults = default_params_for(name, config)
                label, preset = params.get(name, ("default", None))
                check_filter(name, preset.apply(defaults) if preset else defaults, config)  # a plug-in's faults
                check_memory(config, n_steps, {name: preset.apply(defaults) if preset else defaults},
                             duration_option="--duration" if args.duration else f"{path}: timing.duration_s",
                             params_source=None if preset is None else label)
    from quadsim.report import REPORT_FILES

    check_outputs(PROG, {"--out": (args.out, "")},
                  inputs={"--config": args.config, "--params": [path for path, _ in params.values()]},
                  contents={"--out": TrialStore.WRITES + REPORT_FILES})
    cores = usable_cores()
    if args.scheduler is None and args.workers > cores:
        # Single-threaded trials: workers beyond the cores only take turns on them, and each holds its own memory.
        print(f"{PROG}: warning: --workers {args.workers} is more than the {cores} core{'s' * (cores > 1)} this "
              f"process may use; running {cores} worker{'s' * (cores > 1)}", file=sys.stderr)
        args.workers = cores
    store = TrialStore(args.out)
    with handled_signals(PROG), store.locked(PROG):
        try:
            return _run(args, specs, store, n_scenarios=len(configs))
        except (KeyboardInterrupt, Terminated):
            # Every finished trial is already its own complete file; the trials in flight are simply not there.
            print(f"{count_finished(specs, store)} of {len(specs)} trials are in {store.trials_dir}; run the same "
                  "command to run the rest")
            raise


def _run(args, specs: CampaignPlan, store: TrialStore, *, n_scenarios: int) -> int:
    n_done = count_finished(specs, store)
    where = args.scheduler or f"{args.workers} local worker process{'es' * (args.workers > 1)}"
    summary = (f"{len(specs)} trials ({n_scenarios} scenarios x {args.seeds} seeds x {len(args.filters)} filters), "
               f"{n_done} already in {store.trials_dir}")
    try:
        if n_done < len(specs):
            # Said before a local cluster starts (seconds), but only once a remote scheduler has answered.
            if args.scheduler is None:
                print(f"{summary}; running {len(specs) - n_done} on {where}", file=sys.stderr)
            with dask_client(args.scheduler, workers=args.workers) as client:
                if args.scheduler is not None:
                    print(f"{summary}; running {len(specs) - n_done} on {where}", file=sys.stderr)
                outcome = run_campaign(specs, store, client, progress=not args.no_progress)
        else:
            outcome = CampaignOutcome(n_total=len(specs), n_done_before=n_done, n_run=0, failures={})
    except SchedulerError as err:
        fail(PROG, str(err))
    except OSError as err:
        fail(PROG, f"{err.filename or args.out}: {err.strerror or err}")
    except Exception as err:  # a lost scheduler or worker comm error: one line, the store stays consistent
        fail(PROG, f"campaign stopped ({_one_line(err)}); the finished trials are kept in {store.trials_dir}; "
                   "run the same command to resume")

    from quadsim.report import (code_versions, earlier_scenario_versions, earlier_version_lines, status_text,
                                write_report)

    try:
        frame = store.table(specs)
        table_path = store.write_table(specs, frame)
        current = {config.name: specs.config_hash(path) for path, config in specs.configs}
        earlier = earlier_version_lines(earlier_scenario_versions(store.trials_dir, current,
                                                                  set(frame.trial_id) if len(frame) else set()))
        report = write_report(frame, args.out, filters=args.filters, notes=earlier) if len(frame) else None
    except OSError as err:
        fail(PROG, f"{err.filename or args.out}: {err.strerror or err}")
    except ValueError as err:  # a stored trial that cannot be read or tabled (edited, or from a foreign program)
        fail(PROG, f"{store.trials_dir}: {_one_line(err)}; move the file it names out of the store to go on")
    print(f"{outcome.n_total} trials: {outcome.n_done_before} done before, {outcome.n_run} run now, "
          f"{len(outcome.failures)} failed")
    if len(frame):
        print(status_text(frame))
    print(f"table: {table_path}")
    if report is not None:
        print(f"report: {report}")
    if outcome.lost_workers:
        print(f"{PROG}: note: {len(outcome.lost_workers)} worker{'s' * (len(outcome.lost_workers) > 1)} lost during "
              f"this run; {len(outcome.retried)} trial{'s' * (len(outcome.retried) != 1)} were run again elsewhere",
              file=sys.stderr)
    if code_versions(frame) > 1:
        print(f"{PROG}: note: the trials in {store.trials_dir} were computed by {code_versions(frame)} "
              "versions of the code (column code_digest); use a new --out to recompute them all", file=sys.stderr)
    for line in earlier:
        print(f"{PROG}: note: {line} (in {store.trials_dir})", file=sys.stderr)
    errors = frame[frame.status == "error"] if len(frame) else frame
    if len(errors):
        print(f"{PROG}: note: {len(errors)} trials raised an error inside the trial and are stored with status "
              f"'error' (first: {errors.trial_id.iloc[0]}: {errors.error.iloc[0]}); delete their files in "
              f"{store.trials_dir} to run them again", file=sys.stderr)
    for trial_id, message in list(outcome.failures.items())[:5]:
        print(f"{PROG}: trial {trial_id} was lost ({message}); run the same command to retry it", file=sys.stderr)
    return EXIT_FAILED_RUN if outcome.failures else 0


if __name__ == "__main__":
    # Run the module under its import name: the tasks (run_spec, TrialSpec) must pickle as quadsim.campaign.*,
    # which a scheduler and its workers can import, not as this process's __main__.
    from quadsim import campaign

    sys.exit(campaign.main())
