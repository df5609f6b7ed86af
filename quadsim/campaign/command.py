"""The command line of ``python -m quadsim.campaign``: its options, the checks made before any work, and the
summary and notes of a run."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from quadsim.campaign.cluster import SchedulerError, dask_client
from quadsim.campaign.common import PROG, _one_line
from quadsim.campaign.execute import SEEDS_PER_TASK, CampaignOutcome, run_campaign
from quadsim.campaign.specs import MAX_TRIALS, CampaignPlan, plan_trials
from quadsim.campaign.store import TrialStore, count_finished
from quadsim.cli import (EXIT_FAILED_RUN, MAX_SEED, ArgumentParser, Terminated, check_outputs, duration_option,
                         fail, filter_list_option, handled_signals, path_option, reported_errors, seed_option)
from quadsim.config import CONFIG_DIR, SENSOR_PRESETS, ConfigError, ScenarioConfig, with_sensor_preset
from quadsim.experiment.estimator_run import check_filter
from quadsim.experiment.memory import check_memory, seeds_that_fit
from quadsim.filters import default_params_for, estimator_names, refusal, resolve
from quadsim.loading import load_filter_params, load_scenario
from quadsim.registry import FILTERS
from quadsim.world.sensors import warn_silent_sensors

DEFAULT_CONFIG = CONFIG_DIR / "hurricane_cat5.yaml"
DEFAULT_OUT = Path("runs/campaign")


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


def batch_fits(config: ScenarioConfig, n_steps: int, params: dict) -> bool:
    """Whether a batch of all the campaign's filters (``params``: name -> resolved parameters) at one seed of
    ``config`` passes the memory check that each of its trials passed alone (``check_memory``)."""
    try:
        check_memory(config, n_steps, params)
    except ConfigError:
        return False
    return True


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
        # A seed's filters run as one batch where the batch fits; a scenario where only single trials do runs
        # them one by one (``args.unbatched``).
        args.unbatched = set()
        args.most_seeds = SEEDS_PER_TASK  # seeds per task, as many as fit in a worker's memory in every scenario
        for path, config in configs:
            duration = config.timing.duration_s if args.duration is None else args.duration
            n_steps = config.timing.check_duration(duration, "--duration" if args.duration else "timing.duration_s",
                                                   path if args.duration is None else None)
            warn_silent_sensors(PROG, config, duration)
            resolved = {}
            for name in args.filters:
                defaults = default_params_for(name, config)
                label, preset = params.get(name, ("default", None))
                resolved[name] = preset.apply(defaults) if preset else defaults
                if refusal(name, resolve(name), config) is None:  # a refused one's trials are stored as errors
                    check_filter(name, resolved[name], config)  # a plug-in's faults
                check_memory(config, n_steps, {name: resolved[name]},
                             duration_option="--duration" if args.duration else f"{path}: timing.duration_s",
                             params_source=None if preset is None else label)
            if not batch_fits(config, n_steps, resolved):
                args.unbatched.add(path)
            args.most_seeds = min(args.most_seeds, seeds_that_fit(config, n_steps, resolved, SEEDS_PER_TASK))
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
                outcome = run_campaign(specs, store, client, progress=not args.no_progress,
                                       most_seeds_per_task=args.most_seeds, unbatched=frozenset(args.unbatched))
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
