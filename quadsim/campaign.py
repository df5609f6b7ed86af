"""``python -m quadsim.campaign``: Monte Carlo over scenarios, seeds and filters, on local processes or a Dask cluster.

Examples::

    python -m quadsim.campaign --filters ekf,ukf,pf --seeds 20
    python -m quadsim.campaign --filters ekf,ukf,pf --seeds 20 --duration 30 --out runs/campaign \\
        --config configs/mil_light.yaml configs/mil_moderate.yaml configs/mil_severe.yaml configs/hurricane_cat5.yaml
    python -m quadsim.campaign --filters ukf,pf --seeds 100 --params ukf=configs/filters/paper_ukf_j1.yaml \\
        --scheduler tcp://scheduler:8786

A trial is one (scenario, seed, filter): ``run_trial`` with that one filter. Its truth and measurements depend only
on the scenario and the seed (``quadsim.seeding`` names each stream), so every filter at a seed sees the same data
and the filters can be compared seed by seed; each row carries a digest of that data to prove it.

The store is ``OUT/trials/<trial id>.json``, one file per finished trial, written by the client the moment the
trial's result arrives (temporary file, fsync, ``os.replace``). The trial id hashes everything the trial computes
with: the resolved scenario, the resolved filter parameters, the filter, the seed and the duration. Running the same
command again therefore skips the finished trials and runs only the rest; a killed campaign loses at most the
trials in flight and never duplicates one. A trial that raises inside (a filter breaking down) is stored with
status "error"; a lost worker is not, and its trial runs again next time. Each row also records a digest of the
code that computed it. ``OUT/trials.parquet`` (one row per trial of this campaign) and ``OUT/report.md`` with
its plots are rebuilt from the store at the end of every run.

Trials always go through a ``dask.distributed`` Client: a LocalCluster of ``--workers`` single-threaded processes
when no ``--scheduler`` is given, the scheduler at that address otherwise (``dask scheduler`` + ``dask worker``,
or dask-jobqueue). Workers need this package installed; they receive the loaded configuration, not file paths.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import os
import re
import socket
import sys
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimators import FilterParams
from quadsim.cli import ArgumentParser, check_writable, fail, progress_bar, reported_errors, written_atomically
from quadsim.config import (CONFIG_DIR, FILTER_NAMES, MODEL_PATH, ConfigError, ScenarioConfig, load_filter_params,
                            load_scenario)
from quadsim.trial import default_filter_params, run_trial
from quadsim.wind import turbulence_params

PROG = "python -m quadsim.campaign"
DEFAULT_CONFIG = CONFIG_DIR / "hurricane_cat5.yaml"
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

    ``config_path`` and ``params_path`` ("default" for ``default_filter_params``) are labels for the table; the
    worker uses the loaded ``config`` and ``params``.
    """

    config: ScenarioConfig
    config_path: str
    filter: str
    params: FilterParams
    params_path: str
    seed: int
    duration_s: float

    @property
    def trial_id(self) -> str:
        key = _digest(scenario_hash(self.config), params_hash(self.params), self.filter, self.seed,
                      repr(float(self.duration_s)))[:12]
        name = re.sub(r"[^A-Za-z0-9_.-]", "_", self.config.name)
        return f"{name}_{self.filter}_seed{self.seed}_{key}"

    def describe(self) -> dict:
        """The configuration columns of the trial's row."""
        wind = self.config.wind
        turbulence = turbulence_params(wind) if wind.model != "none" else None
        is_pf = self.filter == "pf"
        return {
            "trial_id": self.trial_id, "scenario": self.config.name, "config_path": self.config_path,
            "config_hash": scenario_hash(self.config), "filter": self.filter, "params_path": self.params_path,
            "params_hash": params_hash(self.params), "seed": self.seed, "duration_s": float(self.duration_s),
            "n_steps": self.config.timing.n_control_steps(self.duration_s),
            "control_step_s": self.config.timing.control_step_s, "wind_model": wind.model,
            "w20_mps": wind.w20_mps,
            "sigma_u_mps": turbulence.sigma_u_mps if turbulence else 0.0,
            "sigma_w_mps": turbulence.sigma_w_mps if turbulence else 0.0,
            "n_particles": self.params.n_particles if is_pf else None,
            "resampling": self.params.resampling if is_pf else None,
        }


def plan_trials(configs: list[tuple[str, ScenarioConfig]], filters: list[str],
                params: dict[str, tuple[str, object]], seeds: range, duration_s: float | None) -> list[TrialSpec]:
    """Every (scenario, seed, filter), seed-major so that a partial campaign holds whole seeds (paired data).

    ``params[filter] = (label, FilterParamsFile or None)``; None means the scenario's defaults.
    """
    resolved = {}
    for path, config in configs:
        defaults = default_filter_params(config)
        for name in filters:
            label, preset = params.get(name, ("default", None))
            resolved[path, name] = label, preset.apply(defaults) if preset is not None else defaults
    return [TrialSpec(config=config, config_path=path, filter=name, params=resolved[path, name][1],
                      params_path=resolved[path, name][0], seed=seed,
                      duration_s=config.timing.duration_s if duration_s is None else duration_s)
            for seed in seeds for path, config in configs for name in filters]


def flatten_metrics(metrics: dict, name: str) -> dict:
    """SPEC section 8 fields of one filter as flat columns."""
    f = metrics["filters"][name]
    row = {f"rmse_{state}": v for state, v in f["rmse"].items()}
    row |= {"rmse_position": f["rmse_position"], "nees_mean": f["nees_mean"],
            "nees_lo_95": f["nees_bounds_95"][0], "nees_hi_95": f["nees_bounds_95"][1],
            "nis_mean": f["nis_mean"], "nis_lo_95": f["nis_bounds_95"][0], "nis_hi_95": f["nis_bounds_95"][1],
            "cost_j1": f["cost_j1"], "cost_j2": f["cost_j2"],
            "step_time_us_median": f["step_time_us"]["median"], "step_time_us_p95": f["step_time_us"]["p95"],
            "measurement_rmse_p_n": metrics["measurement_rmse"]["p_n"],
            "measurement_rmse_h": metrics["measurement_rmse"]["h"],
            "degenerate_updates": f["degenerate_updates"], "underflow_updates": f["underflow_updates"],
            "status": metrics["status"]}
    return row


#: Modules that never change a trial's numbers: editing them does not mark trials as computed by other code.
_NOT_IN_TRIALS = {"quadsim/report.py", "quadsim/tune.py", "quadsim/record.py", "estimators/batched.py"}


@functools.cache
def code_digest() -> str:
    """Hash of the code a trial runs (``quadsim``, ``estimators``, the MJCF), read once per process.

    Not part of the trial id, so that a campaign survives edits elsewhere; the report warns when the trials of a
    campaign were computed by more than one version."""
    root = MODEL_PATH.parents[1]
    files = sorted(p for package in ("quadsim", "estimators") for p in (root / package).glob("*.py")
                   if p.relative_to(root).as_posix() not in _NOT_IN_TRIALS)
    digest = hashlib.sha256()
    for path in [*files, MODEL_PATH]:
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:12]


def run_spec(spec: TrialSpec) -> dict:
    """Run one trial (in a worker) and return its row: configuration, metrics, data digest, wall time.

    An exception inside the trial (a filter breaking down on this seed, say) is the trial's outcome: the row has
    status "error", the message in ``error`` and no metrics, and it is stored like any other, because the same
    inputs would fail the same way again. Failures outside the trial (a lost worker) are not rows: they are
    retried when the campaign is run again.
    """
    from quadsim.run import metrics_dict  # the one definition of the SPEC section 8 metrics

    t0 = time.perf_counter()
    try:
        result = run_trial(spec.config, seed=spec.seed, duration_s=spec.duration_s,
                           filters={spec.filter: spec.params})
        data = result.truth.state.tobytes() + result.measurement.tobytes()
        outcome = flatten_metrics(metrics_dict(result, spec.duration_s), spec.filter) | {
            "error": None, "truth_digest": hashlib.sha256(data).hexdigest()[:16]}
    except Exception as err:
        outcome = {"status": "error", "error": _one_line(err), "truth_digest": None}
    wall = time.perf_counter() - t0
    return spec.describe() | outcome | {"code_digest": code_digest(), "wall_time_s": wall,
                                        "worker": f"{socket.gethostname()}:{os.getpid()}"}


# --- the store: one file per finished trial, and the table ----------------------------------------------------


class TrialStore:
    """``DIR/trials/<trial id>.json`` per finished trial; ``DIR/trials.parquet`` assembled from them."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self.trials_dir = self.directory / "trials"

    def path(self, trial_id: str) -> Path:
        return self.trials_dir / f"{trial_id}.json"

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
            f.write(json.dumps(row, indent=1) + "\n")
            f.flush()
            os.fsync(f.fileno())
        return path

    def load(self, trial_id: str) -> dict:
        return json.loads(self.path(trial_id).read_text())

    def table(self, specs: list[TrialSpec]):
        """One row per finished trial among ``specs``, in campaign order (a DataFrame)."""
        import pandas as pd

        done = self.finished()
        rows = [self.load(s.trial_id) for s in specs if s.trial_id in done]
        frame = pd.DataFrame(rows)
        for column in ("n_particles", "degenerate_updates", "underflow_updates"):
            if column in frame:
                frame[column] = frame[column].astype("Int64")
        return frame

    def write_table(self, specs: list[TrialSpec]) -> Path:
        frame = self.table(specs)
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / "trials.parquet"
        with written_atomically(path) as partial:
            frame.to_parquet(partial, index=False)
        return path


# --- the scheduler ---------------------------------------------------------------------------------------------


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached or lost its connection (one line)."""


def _ignore_interrupts() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def dask_client(scheduler: str | None, *, workers: int = 2, connect_timeout_s: float = CONNECT_TIMEOUT_S):
    """A ``distributed.Client``: a LocalCluster of ``workers`` single-threaded processes, or ``scheduler``."""
    import dask
    from distributed import Client, LocalCluster

    # Connection failures are reported by us in one line; distributed's own logs would add tracebacks.
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {})) | WORKER_ENV
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ,
                          "distributed.comm.timeouts.connect": f"{connect_timeout_s}s"}):
        if scheduler is None:
            # No dashboard, and the scheduler's small HTTP server on a free port: no clash with another cluster.
            cluster = LocalCluster(n_workers=workers, processes=True, threads_per_worker=1, host="127.0.0.1",
                                   dashboard_address=None, silence_logs=logging.CRITICAL,
                                   scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
            client = Client(cluster)
            # Ctrl-C reaches the whole process group: let this process stop the campaign and close the cluster,
            # rather than every worker printing its own KeyboardInterrupt traceback.
            client.run(_ignore_interrupts)
        else:
            cluster = None
            try:
                client = Client(scheduler, timeout=connect_timeout_s)
            except (OSError, TimeoutError) as err:
                raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler} within "
                                     f"{connect_timeout_s:g} s ({_one_line(err)})") from None
            except Exception as err:  # a bad address, or something that does not speak Dask's protocol
                raise SchedulerError(f"cannot connect to a Dask scheduler at {scheduler} ({_one_line(err)})") from None
    try:
        yield client
    finally:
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


def run_campaign(specs: list[TrialSpec], store: TrialStore, client, *, progress: bool = False) -> CampaignOutcome:
    """Run the trials of ``specs`` not yet in ``store`` on ``client``; store each as it finishes."""
    from distributed import as_completed

    done = store.finished()
    todo = [s for s in specs if s.trial_id not in done]
    failures: dict[str, str] = {}
    n_run = 0
    if todo:
        # Keys name the trials (readable on a dashboard) plus a token: a key reused from an earlier, cancelled
        # submission to the same scheduler could be mistaken for it.
        token = uuid.uuid4().hex[:8]
        futures = client.map(run_spec, todo, key=[f"{s.trial_id}-{token}" for s in todo])
        ids = {f.key: s.trial_id for f, s in zip(futures, todo)}
        with progress_bar(len(todo), "campaign", enabled=progress, unit="trial") as bar:
            try:
                for future in as_completed(futures):
                    if future.status == "finished":
                        store.save(future.result())
                        n_run += 1
                    else:
                        failures[ids[future.key]] = _one_line(future.exception())
                    bar.update(1)
            finally:
                client.cancel(futures)
    return CampaignOutcome(n_total=len(specs), n_done_before=len(specs) - len(todo), n_run=n_run, failures=failures)


# --- the command -----------------------------------------------------------------------------------------------


def parse_args(argv: list[str] | None):
    p = ArgumentParser(prog=PROG, description="Run every (scenario, seed, filter) trial in worker processes or on a "
                       "Dask cluster, keep each finished trial, and write OUT/trials.parquet and OUT/report.md. "
                       "Run the same command again to resume.")
    p.add_argument("--filters", default="ekf,ukf,pf", help="comma-separated filters from ekf, ukf, pf "
                   "(default: ekf,ukf,pf)")
    p.add_argument("--seeds", type=int, required=True, metavar="N", help="number of seeds per scenario")
    p.add_argument("--first-seed", type=int, default=0, metavar="S", help="seeds S ... S+N-1 (default: 0)")
    p.add_argument("--config", type=Path, nargs="+", default=[DEFAULT_CONFIG], metavar="PATH",
                   help=f"scenario YAMLs (default: {DEFAULT_CONFIG.relative_to(CONFIG_DIR.parent)})")
    p.add_argument("--params", nargs="+", default=[], metavar="[FILTER=]PATH",
                   help="filter parameter YAMLs, one per filter: FILTER=PATH, or PATH for the filter its `filter:` "
                        "key names; filters without one use the scenario's defaults")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="simulated time per trial (default: each config's timing.duration_s)")
    p.add_argument("--workers", type=int, default=2, metavar="N",
                   help="local worker processes, one thread each (default: 2; ignored with --scheduler)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address (e.g. tcp://host:8786) instead of local processes")
    p.add_argument("--out", type=Path, default=Path("runs/campaign"), metavar="DIR",
                   help="output directory (default: runs/campaign)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.filters.split(",") if n.strip()]
    unknown = [n for n in names if n not in FILTER_NAMES]
    if not names or unknown:
        p.error(f"--filters: unknown filter {', '.join(unknown) or repr(args.filters)} "
                f"(choose from {', '.join(FILTER_NAMES)})")
    if len(set(names)) != len(names):
        p.error(f"--filters lists a filter twice: {args.filters}")
    args.filters = names
    if args.seeds < 1:
        p.error(f"--seeds must be at least 1, got {args.seeds}")
    if args.first_seed < 0:
        p.error(f"--first-seed must be non-negative, got {args.first_seed}")
    if args.duration is not None and not (args.duration > 0 and np.isfinite(args.duration)):
        p.error(f"--duration must be positive, got {args.duration}")
    if args.workers < 1:
        p.error(f"--workers must be at least 1, got {args.workers}")
    if len(set(map(str, args.config))) != len(args.config):
        p.error("--config lists a file twice")
    if args.out.exists() and not args.out.is_dir():
        p.error(f"--out must be a directory, got the file {args.out}")
    return args


def load_params(entries: list[str], filters: list[str]) -> dict[str, tuple[str, object]]:
    """``--params`` entries -> {filter: (path, FilterParamsFile)}; ConfigError on any misuse."""
    out: dict[str, tuple[str, object]] = {}
    for entry in entries:
        head, sep, tail = entry.partition("=")
        named = sep and re.fullmatch(r"[A-Za-z0-9_]+", head)
        path = tail if named else entry
        preset = load_filter_params(path)
        name = head if named else preset.filter
        if name is None:
            raise ConfigError("--params", entry, "names no filter (no `filter:` key): give it as FILTER=PATH")
        if name not in FILTER_NAMES:
            raise ConfigError("--params", entry, f"unknown filter {name!r} (choose from {', '.join(FILTER_NAMES)})")
        if name not in filters:
            raise ConfigError("--params", entry, f"is for {name}, which --filters does not run")
        if name in out:
            raise ConfigError("--params", entry, f"a second file for {name} (first: {out[name][0]})")
        if preset.filter is not None and preset.filter != name:
            print(f"{PROG}: note: {path} was tuned for {preset.filter}; using it for {name}", file=sys.stderr)
        out[name] = (path, preset)
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with reported_errors(PROG):
        configs = [(str(path), load_scenario(path)) for path in args.config]
        names = [c.name for _, c in configs]
        if len(set(names)) != len(names):
            raise ConfigError("--config", [str(p) for p in args.config], "two scenarios share a name")
        params = load_params(args.params, args.filters)
        seeds = range(args.first_seed, args.first_seed + args.seeds)
        specs = plan_trials(configs, args.filters, params, seeds, args.duration)
    check_writable(PROG, args.out / "trials.parquet")
    store = TrialStore(args.out)
    n_done = len(store.finished() & {s.trial_id for s in specs})
    where = args.scheduler or f"{args.workers} local worker process{'es' * (args.workers > 1)}"
    summary = (f"{len(specs)} trials ({len(configs)} scenarios x {args.seeds} seeds x {len(args.filters)} filters), "
               f"{n_done} already in {store.trials_dir}")
    try:
        if n_done < len(specs):
            with dask_client(args.scheduler, workers=args.workers) as client:
                print(f"{summary}; running {len(specs) - n_done} on {where}", file=sys.stderr)
                outcome = run_campaign(specs, store, client, progress=not args.no_progress)
        else:
            outcome = CampaignOutcome(n_total=len(specs), n_done_before=n_done, n_run=0, failures={})
    except SchedulerError as err:
        fail(PROG, str(err))
    except OSError as err:
        fail(PROG, f"{err.filename or args.out}: {err.strerror or err}")
    except KeyboardInterrupt:
        fail(PROG, f"interrupted; the finished trials are kept in {store.trials_dir}; run the same command to resume")
    except Exception as err:  # a lost scheduler or worker comm error: one line, the store stays consistent
        fail(PROG, f"campaign stopped ({_one_line(err)}); the finished trials are kept in {store.trials_dir}; "
                   "run the same command to resume")

    from quadsim.report import write_report

    try:
        table_path = store.write_table(specs)
        frame = store.table(specs)
        report = write_report(frame, args.out) if len(frame) else None
    except OSError as err:
        fail(PROG, f"{err.filename or args.out}: {err.strerror or err}")
    print(f"{outcome.n_total} trials: {outcome.n_done_before} done before, {outcome.n_run} run now, "
          f"{len(outcome.failures)} failed")
    print(f"table: {table_path}")
    if report is not None:
        print(f"report: {report}")
    if "code_digest" in frame and frame.code_digest.nunique() > 1:
        print(f"{PROG}: note: the trials in {store.trials_dir} were computed by {frame.code_digest.nunique()} "
              "versions of the code (column code_digest); use a new --out to recompute them all", file=sys.stderr)
    errors = frame[frame.status == "error"] if len(frame) else frame
    if len(errors):
        print(f"{PROG}: note: {len(errors)} trials raised an error inside the trial and are stored with status "
              f"'error' (first: {errors.trial_id.iloc[0]}: {errors.error.iloc[0]}); delete their files in "
              f"{store.trials_dir} to run them again", file=sys.stderr)
    for trial_id, message in list(outcome.failures.items())[:5]:
        print(f"{PROG}: trial {trial_id} was lost ({message}); run the same command to retry it", file=sys.stderr)
    return 1 if outcome.failures else 0


if __name__ == "__main__":
    # Run the module under its import name: the tasks (run_spec, TrialSpec) must pickle as quadsim.campaign.*,
    # which a scheduler and its workers can import, not as this process's __main__.
    from quadsim import campaign

    sys.exit(campaign.main())
