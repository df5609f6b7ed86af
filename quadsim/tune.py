"""``python -m quadsim.tune``: genetic-algorithm tuning of a filter's Q, R (and the UKF's alpha, beta, kappa, the
regularised PF's kernel bandwidth).

The paper tuned its EKF and UKF with MATLAB's ``ga`` and could not tune its particle filter. Here the optimiser is
pymoo's GA (maintained, single-objective, elitist, and it hands over a whole population at a time, which is what
the batched filters in ``estimators.batched`` evaluate in one vectorised pass). The search runs over log10 of
q1..q6, r1, r2 (the paper's values span 1e-19 to 1) and, for the UKF, alpha, beta, kappa, for the regularised PF
bandwidth_scale.

Every candidate is scored on the same fixed data: the truth, commands and measurements of the K trajectories that
``python -m quadsim.run --seed S`` ... ``--seed S+K-1`` make with the same config and duration. The first population
holds the defaults (and the paper's preset where one exists), and the GA keeps its best (elitism), so the result is
never worse than them on the tuning data. The tuned parameters are then scored on held-out seeds.

A closed-loop scenario (a ``control:`` section whose controller steers on the estimate) has no fixed data: each
candidate's filter flies a vehicle of its own. Its cost is ``tracking`` (the default there; EKF and UKF, with the
paper's position fix at every control step): every candidate of a generation flies side by side (one MjModel, an
MjData per candidate, one batched filter) with the scenario's controller, in the gusts and sensor noise of
``python -m quadsim.run --seed s``; the cost is the RMSE of its truth against the reference, averaged over the
seeds, and a crash costs ``CRASH_COST`` plus the seconds it lost.

Examples::

    python -m quadsim.tune --filter ekf --cost j1 --duration 30 --seeds 2 --out runs/ekf_j1.yaml
    python -m quadsim.tune --filter pf --cost j1 --duration 30 --generations 100 --out runs/pf_j1.yaml
    python -m quadsim.tune --filter ukf --config configs/hold_mil_severe.yaml --duration 20 --out runs/ukf_hold.yaml
"""

from __future__ import annotations

import quadsim.cli  # noqa: F401  (first: an interrupt during the slower imports below is one line)
import argparse
import csv
import dataclasses
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from estimators import FilterParams
from estimators.batched import BatchedEKF, BatchedUKF
from quadsim.cli import (EXIT_FAILED_RUN, EXIT_INTERRUPTED, EXIT_TERMINATED, MAX_SEED, ArgumentParser, Terminated,
                         check_outputs, duration_option, fail, handled_signals, path_option, progress_bar,
                         filter_list_option, reported_errors, seed_option, written_together)
from quadsim.config import (CONFIG_DIR, SENSOR_PRESETS, ConfigError, FilterParamsFile, ScenarioConfig, load, require,
                            with_sensor_preset)
from quadsim.loading import load_filter_params, load_scenario
from quadsim.filters import FilterEntry, filter_option, resolve
from quadsim.experiment.metrics import FilterStatus, cost_j1, cost_j2
from quadsim.registry import FILTERS
from quadsim.seeding import stream
from quadsim.world.sensors import warn_silent_sensors
from quadsim.experiment.estimator_run import check_filter
from quadsim.experiment.memory import check_memory
from quadsim.experiment.records import ExitStatus, TrialResult, TruthRecord
from quadsim.control.open_loop import Schedule
from quadsim.experiment.loop import Estimators, fly
from quadsim.experiment.trial import flight_score, run_trial
from quadsim.experiment.vehicles import RecordedVehicle, population
from quadsim.filters import default_params_for, model_of
from quadsim.control.build import build_controller

PROG = "python -m quadsim.tune"
PRESETS = {("ekf", "j1"): "paper_ekf_j1.yaml", ("ekf", "j2"): "paper_ekf_j2.yaml", ("ukf", "j1"): "paper_ukf_j1.yaml",
           ("pf", "j1"): "paper_pf.yaml", ("pf", "j2"): "paper_pf.yaml"}
COSTS = ("j1", "j2", "tracking")
#: Closed loop: a crashed flight costs this (m) plus the seconds it lost before the end of its trial, so that any
#: flight that survives ranks above any that crashed (the hold scenarios' vehicles that survive stay within metres
#: of the reference), and of two crashes the later ranks above the earlier.
CRASH_COST = 1000.0
#: The filters whose candidates can fly closed loop as one batched population (estimators.batched).
CLOSED_LOOP_KINDS = {"ekf": BatchedEKF, "ukf": BatchedUKF}


@dataclass(frozen=True)
class TuningConfig:
    """GA settings (the paper's, Sec. III-C) and search bounds. A ``--tuning`` YAML file may set any of them."""

    population: int = 50
    generations: int = 600
    mutation_rate: float = 0.167  # probability that a variable of an offspring mutates
    crossover_probability: float = 0.8
    tolerance: float = 1e-6  # stop when the best cost changes by less than this, relative, over the stall window
    stall_generations: int = 50
    # search bounds [low, high] per block of the filter's search space (None: the filter entry's own)
    log10_q: tuple[float, ...] | None = None
    log10_r: tuple[float, ...] | None = None
    alpha: tuple[float, ...] | None = None
    beta: tuple[float, ...] | None = None
    kappa: tuple[float, ...] | None = None
    bandwidth_scale: tuple[float, ...] | None = None  # the regularised PF's kernel bandwidth (rpf)
    gust_sigma_scale: tuple[float, ...] | None = None  # the wind filters' gust std, a multiple of the scenario's
    gust_tau_scale: tuple[float, ...] | None = None  # the wind filters' gust correlation time, a multiple of L / V
    holdout_seeds: int = 3  # seeds after the tuning seeds on which the result is reported

    def __post_init__(self):
        for name in ("population", "generations", "stall_generations"):
            require(getattr(self, name) >= 1, name, getattr(self, name), "must be at least 1")
        require(self.holdout_seeds >= 0, "holdout_seeds", self.holdout_seeds, "must be >= 0")
        for name in ("mutation_rate", "crossover_probability"):
            require(0.0 <= getattr(self, name) <= 1.0, name, getattr(self, name), "must be in [0, 1]")
        require(self.tolerance >= 0.0, "tolerance", self.tolerance, "must be >= 0")
        for name in ("log10_q", "log10_r", "alpha", "beta", "kappa", "bandwidth_scale", "gust_sigma_scale",
                     "gust_tau_scale"):
            bounds = getattr(self, name)
            require(bounds is None or len(bounds) == 2 and bounds[0] < bounds[1], name,
                    None if bounds is None else list(bounds), "must be [low, high] with low < high")
        require(self.alpha is None or self.alpha[0] > 0, "alpha", self.alpha and list(self.alpha), "must be positive")
        require(self.kappa is None or self.kappa[0] > -6, "kappa", self.kappa and list(self.kappa),
                "must stay above -n = -6")
        require(self.bandwidth_scale is None or self.bandwidth_scale[0] >= 0, "bandwidth_scale",
                self.bandwidth_scale and list(self.bandwidth_scale), "must be >= 0")
        for name in ("gust_sigma_scale", "gust_tau_scale"):
            bounds = getattr(self, name)
            require(bounds is None or bounds[0] > 0, name, bounds and list(bounds), "must be positive")


class SearchSpace:
    """Decision vector <-> FilterParams, from the filter's registry entry (``FilterEntry.tunable``): for the
    package's filters ``[log10 q1..q6, log10 r1, r2]`` and, for the UKF, ``alpha, beta, kappa``, for the regularised PF
    ``bandwidth_scale``. A ``--tuning`` file's bounds (``log10_q``, ``log10_r``, ``alpha``, ``beta``, ``kappa``,
    ``bandwidth_scale``) replace the entry's under that name."""

    def __init__(self, entry: FilterEntry, tuning: TuningConfig, base: FilterParams):
        self.base = base
        self.blocks = entry.tunable
        self.sizes = [t.size(base) for t in self.blocks]
        bounds, self.names = [], []
        for t, size in zip(self.blocks, self.sizes):
            bounds += [getattr(tuning, t.name, None) or t.bounds] * size
            self.names += [t.name] if size == 1 else [f"{t.name}{i}" for i in range(1, size + 1)]
        self.lower, self.upper = np.array(bounds, dtype=float).reshape(-1, 2).T

    @property
    def n_var(self) -> int:
        return len(self.names)

    def encode(self, params: FilterParams) -> np.ndarray:
        return np.clip(np.concatenate([t.get(params) for t in self.blocks]), self.lower, self.upper)

    def outside(self, params: FilterParams) -> list[str]:
        """The variables of ``params`` that lie outside the search bounds (``encode`` clips them)."""
        v = np.concatenate([t.get(params) for t in self.blocks])
        return [name for name, x, lo, hi in zip(self.names, v, self.lower, self.upper) if not lo <= x <= hi]

    def clipped(self, params: FilterParams) -> FilterParams:
        """``params`` with every searched variable clipped to the bounds, its other fields as they were."""
        v, i = self.encode(params), 0
        for t, size in zip(self.blocks, self.sizes):
            params = t.put(params, v[i:i + size])
            i += size
        return params

    def decode(self, v: np.ndarray) -> FilterParams:
        params, i = self.base, 0
        for t, size in zip(self.blocks, self.sizes):
            params = t.put(params, v[i:i + size])
            i += size
        return params


@dataclass(frozen=True)
class TuningData:
    """What every candidate is scored on: open loop, the fixed trajectories (``trials``) of ``seeds``; closed loop
    (``closed_loop``), the seeds' gusts and sensor-noise streams, in which every candidate flies its own vehicle."""

    config: ScenarioConfig
    trials: tuple[TrialResult, ...]
    seeds: tuple[int, ...] = ()
    duration_s: float | None = None
    closed_loop: bool = False

    @classmethod
    def make(cls, config: ScenarioConfig, seeds: Sequence[int], duration_s: float) -> "TuningData":
        closed = not build_controller(config).open_loop
        trials = () if closed else tuple(run_trial(config, seed=s, duration_s=duration_s) for s in seeds)
        return cls(config, trials, tuple(seeds), duration_s, closed)


def check_closed_loop_sensors(config: ScenarioConfig) -> None:
    """ConfigError unless the scenario carries the paper's sensors: the position fix alone, one reading every
    control step, on time and never lost. That is what the batched population fuses (every vehicle's reading at
    the same step, nothing late to re-propagate); any other sensor is refused before any work."""
    sensors = config.sensors
    if tuple(sensors.names) != ("position",):
        raise ConfigError("sensors.names", list(sensors.names), "closed-loop tuning reads the paper's position "
                          "fix only (--sensors paper)", config.source)
    check_fix_every_step(config, "closed-loop tuning reads the paper's position fix only: one reading every "
                                 "control step, on time, none lost")


def check_fix_every_step(config: ScenarioConfig, why: str) -> None:
    """ConfigError (the key, its value, ``why``) unless the scenario's position fix reads once every control step,
    on time and never lost: the batched filters read one bare reading a step, and a missing one would make every
    candidate's estimate NaN (cost inf) rather than a result."""
    name = config.sensors.position_fix
    fix = getattr(config.sensors, name, None)
    if fix is None:
        return
    rate_ok = fix.rate_hz is None or abs(fix.rate_hz * config.timing.control_step_s - 1.0) < 1e-9
    for key, value, ok in (("rate_hz", fix.rate_hz, rate_ok), ("latency_s", fix.latency_s, fix.latency_s == 0),
                           ("dropout_probability", fix.dropout_probability, fix.dropout_probability == 0),
                           ("outages_s", [list(o) for o in fix.outages_s], not fix.outages_s)):
        if not ok:
            raise ConfigError(f"sensors.{name}.{key}", value, why, config.source)


class PopulationEstimates(Estimators):
    """A batched EKF or UKF population as the estimator moment of the loop: candidate i estimates, and so steers,
    vehicle i. Step for step what ``EstimatorRun`` does with the single filter (predict with the vehicle's command,
    update with its position reading read with the candidate's own R), to rounding: the batched products round
    differently from filterpy's at the last bit. A candidate whose filter breaks down gives no estimate from then
    on (its controller hovers), as a filter that raises in a trial."""

    def __init__(self, filter_name: str, candidates: Sequence[FilterParams], config: ScenarioConfig):
        check_closed_loop_sensors(config)
        self.filter = CLOSED_LOOP_KINDS[filter_name](candidates, model_of(resolve(filter_name), config))

    def step(self, k: int, t_s: float, commands: np.ndarray, readings: list[list], truths: np.ndarray,
             flying: list[int]) -> None:
        f = self.filter
        f.predict(commands)
        z = f.x[:, :2].copy()  # rows of vehicles that no longer fly are ignored: any finite number will do
        arrived = [i for i in flying if readings[i]]
        if not arrived:
            return
        if len(arrived) != len(flying) or any(len(readings[i]) != 1 for i in arrived):
            # the paper's fix reads every vehicle once a step (check_closed_loop_sensors); anything else is a bug
            raise RuntimeError(f"step {k}: position readings of {len(arrived)} of {len(flying)} vehicles")
        for i in arrived:
            z[i] = readings[i][0][1]
        f.update(z)

    def estimates(self) -> list[np.ndarray | None]:
        x, failed = self.filter.x, self.filter.failed
        return [None if failed[i] else x[i].copy() for i in range(len(x))]


class RecordedEstimates(Estimators):
    """A population filter (``FilterEntry.population_filter``) as the estimator moment of the loop over one flown
    flight (open loop): every candidate predicts with the flight's command and updates with its position fix,
    one reading every control step (``check_fix_every_step``). ``x`` (P, n_steps, n) holds every candidate's
    estimate after each step, NaN from the step a candidate broke down at."""

    def __init__(self, population, n_steps: int, fix: str):
        self.population, self.n_steps, self.fix = population, n_steps, fix
        self.x: np.ndarray | None = None

    def step(self, k: int, t_s: float, commands: np.ndarray, readings: list[list], truths: np.ndarray,
             flying: list[int]) -> None:
        f = self.population
        f.predict(commands[0])
        f.update(next(z for name, z, _ in readings[0] if name == self.fix))
        if self.x is None:
            self.x = np.empty((len(f.x), self.n_steps, f.x.shape[1]))
        self.x[:, k] = f.x
        if k + 1 == self.n_steps:
            failed_at = getattr(f, "failed_at", None)
            for i in [] if failed_at is None else np.flatnonzero(failed_at >= 0):
                self.x[i, failed_at[i]:] = np.nan

    def estimates(self) -> list:
        return [None]


def tracking_cost(truth: TruthRecord, flight: dict, duration_s: float) -> float:
    """A closed-loop flight's cost: the tracking RMSE of its truth against the reference (m); a crash
    ``CRASH_COST`` plus the seconds lost before ``duration_s``; a failed physics run infinite."""
    if truth.status is ExitStatus.CRASHED:
        return CRASH_COST + (duration_s - truth.event_time_s)
    if truth.status.failed:
        return float("inf")
    return flight["tracking_rmse_position"]


def closed_loop_flights(filter_name: str, candidates: Sequence[FilterParams], config: ScenarioConfig, seed: int,
                        duration_s: float) -> list[tuple[TruthRecord, dict]]:
    """Every candidate flies its own vehicle with the scenario's controller in the gusts and sensor noise of
    ``seed`` (the streams of ``run_trial``), all side by side (the loop, one batched filter):
    ``(truth, flight_score)`` per candidate."""
    controllers = [build_controller(config) for _ in candidates]
    n = config.timing.n_control_steps(duration_s)
    flights = fly(population(config, seed, n, len(candidates)), controllers,
                  PopulationEstimates(filter_name, candidates, config), dt_s=config.timing.control_step_s)
    reference = controllers[0].reference
    if reference is None:
        raise ConfigError("control.reference", None, "closed-loop tuning scores the flight against the "
                          "controller's reference, and this controller has none", config.source)
    # one reference for all: its path once, at the longest flight's times
    longest = max(len(truth.time_s) for truth, _ in flights)
    path = np.array([reference.at(float(t)).position for t in np.arange(longest) * config.timing.control_step_s])
    return [(truth, flight_score(truth, controller, config, path[: len(truth.time_s)]))
            for (truth, _), controller in zip(flights, controllers)]


def population_costs(filter_name: str, candidates: Sequence[FilterParams], data: TuningData, cost: str) -> np.ndarray:
    """Cost of every candidate averaged over the trajectories, ``(P,)``. Open loop (J1 or J2): one batched pass per
    trajectory; the particle filter of trajectory seed s draws from the same stream as ``quadsim.run --seed s``
    (common random numbers), so a candidate's cost is deterministic. Closed loop (``tracking``, EKF and UKF):
    every candidate flies its own vehicle per seed (``closed_loop_flights``), scored by ``tracking_cost``."""
    if data.closed_loop != (cost == "tracking"):
        raise ValueError(f"cost {cost!r} is for {'closed' if cost == 'tracking' else 'open'}-loop data")
    if data.closed_loop:
        total = np.zeros(len(candidates))
        for seed in data.seeds:
            flights = closed_loop_flights(filter_name, candidates, data.config, seed, data.duration_s)
            total += [tracking_cost(truth, flight, data.duration_s) for truth, flight in flights]
        return total / len(data.seeds)
    entry = resolve(filter_name)
    model = model_of(entry, data.config)
    total = np.zeros(len(candidates))
    for trial in data.trials:
        estimates = RecordedEstimates(entry.population_filter(candidates, model, stream(trial.seed, filter_name)),
                                      trial.truth.n_steps, data.config.sensors.position_fix)
        fly([RecordedVehicle(trial.vehicles[0])], [Schedule(lambda t_s, k, u=trial.truth.command: u[k],
                                                             data.config.timing.control_step_s)],
            estimates, dt_s=data.config.timing.control_step_s)
        est = estimates.x[..., :2]
        if cost == "j1":
            total += cost_j1(est, trial.truth.state[1:, :2])
        else:
            total += cost_j2(est, trial.measurement)
    costs = total / len(data.trials)
    return np.where(np.isfinite(costs), costs, np.inf)


@dataclass(frozen=True)
class TuningResult:
    best: FilterParams
    best_cost: float
    trace: list[dict]  # per generation: generation, evaluations, best, mean
    seeds_cost: dict[str, float]  # named starting candidates and their cost on the tuning data
    stopped: str
    interrupted: BaseException | None = None  # the Ctrl-C or SIGTERM that ended the search early (best so far)


def tune(filter_name: str, cost: str, data: TuningData, tuning: TuningConfig, *, seed: int,
         starts: dict[str, FilterParams], progress=None) -> TuningResult:
    """Run pymoo's GA (ask and tell) from a first population that holds ``starts``.

    A Ctrl-C or SIGTERM during the search ends it: the best of the finished generations is returned with the
    signal in ``interrupted`` (re-raised if no generation has finished)."""
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.population import Population
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM

    base = next(iter(starts.values()))
    space = SearchSpace(resolve(filter_name), tuning, base)
    rng = stream(seed, "optimiser")
    first = rng.uniform(space.lower, space.upper, size=(tuning.population, space.n_var))
    for i, params in enumerate(list(starts.values())[: tuning.population]):
        first[i] = space.encode(params)

    problem = Problem(n_var=space.n_var, n_obj=1, xl=space.lower, xu=space.upper)
    algorithm = GA(pop_size=tuning.population, sampling=Population.new(X=first),
                   crossover=SBX(prob=tuning.crossover_probability), eliminate_duplicates=True,
                   mutation=PM(prob=1.0, prob_var=tuning.mutation_rate))
    algorithm.setup(problem, termination=("n_gen", tuning.generations), seed=int(rng.integers(2**31)))

    def evaluate(X: np.ndarray) -> np.ndarray:
        return population_costs(filter_name, [space.decode(x) for x in X], data, cost)

    start_costs = evaluate(np.array([space.encode(p) for p in starts.values()]))
    trace, history, evaluations = [], [], 0
    stopped = f"{tuning.generations} generations"
    interrupted, best_x, best = None, None, float("inf")
    t0 = time.perf_counter()
    try:
        while algorithm.has_next():
            pop = algorithm.ask()
            F = evaluate(pop.get("X"))
            pop.set("F", F[:, None])
            algorithm.tell(infills=pop)
            evaluations += len(pop)
            # copied after each generation: a signal inside the next ask/tell may leave pymoo's state half-updated
            best_x, best = algorithm.opt.get("X")[0].copy(), float(algorithm.opt.get("F")[0, 0])
            finite = F[np.isfinite(F)]
            trace.append({"generation": len(trace) + 1, "evaluations": evaluations, "best": best,
                          "mean": float(finite.mean()) if finite.size else float("inf")})
            history.append(best)
            if progress is not None:
                progress(trace[-1], evaluations / (time.perf_counter() - t0))
            window = tuning.stall_generations
            if len(history) > window:
                old = history[-window - 1]
                if abs(old - best) <= tuning.tolerance * max(abs(old), 1e-300):
                    stopped = f"best cost changed by less than {tuning.tolerance:g} over {window} generations"
                    break
    except (KeyboardInterrupt, Terminated) as signal_:
        if best_x is None:
            raise
        interrupted = signal_
        stopped = f"interrupted after generation {len(trace)}"
    return TuningResult(best=space.decode(best_x), best_cost=best, trace=trace,
                        seeds_cost=dict(zip(starts, map(float, start_costs))), stopped=stopped,
                        interrupted=interrupted)


# --- output ------------------------------------------------------------------------------------------------------


def params_file_key(block) -> str | None:
    """The ``--params`` file key a search-space block is written under (``log10_q`` -> ``q``; a model setting
    ``model.<name>``), or None."""
    key = getattr(block, "file_key", None) or block.name.removeprefix("log10_")
    if key.startswith("model.") and len(key) > len("model."):
        return key
    keys = {f.name for f in dataclasses.fields(FilterParamsFile)} - {"source", "filter", "model"}
    return key if key in keys else None


def params_yaml(filter_name: str, params: FilterParams, *, comment: str) -> str:
    """A ``--params`` file: Q and R diagonals, the tuned scalars of the filter's search space and, for a filter
    that has particles, their count and resampling."""
    data = {"filter": filter_name, "q": [float(v) for v in np.diag(params.Q)],
            "r": [float(v) for v in np.diag(params.R)]}
    for block in resolve(filter_name).tunable:  # every block of the search space, by its params-file key
        key = params_file_key(block)
        if key in ("q", "r"):
            continue  # written above, as variances
        values = block.get(params)
        value = float(values[0]) if len(values) == 1 else [float(v) for v in values]
        if key.startswith("model."):
            data.setdefault("model", {})[key.removeprefix("model.")] = value
        else:
            data[key] = value
    for name, value in params.model_settings.items():  # settings not searched (a params file's mismatch) are kept
        data.setdefault("model", {}).setdefault(name, list(value) if isinstance(value, tuple) else value)
    if resolve(filter_name).particles:
        data.update(n_particles=params.n_particles, resampling=params.resampling,
                    resample_threshold=params.resample_threshold)
    # repr of a float always has a '.' or an exponent with a '.', which YAML reads back as a number
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    return "".join(f"# {line}\n" for line in comment.splitlines()) + body


def trace_csv(trace: list[dict]) -> str:
    import io

    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=["generation", "evaluations", "best", "mean"])
    writer.writeheader()
    writer.writerows(trace)
    return out.getvalue()


def plot_trace(path: Path, trace: list[dict], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gen = [t["generation"] for t in trace]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(gen, [t["best"] for t in trace], label="best", linewidth=2)
    ax.semilogy(gen, [t["mean"] for t in trace], label="population mean", alpha=0.6)
    best = [t["best"] for t in trace if np.isfinite(t["best"])]
    if best:  # the best curve, not the population's wildest members
        ax.set_ylim(min(best) / 1.5, 30 * max(best))
    ax.set_xlabel("generation")
    ax.set_ylabel("cost")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=110, format="png")
    finally:
        plt.close(fig)


# --- command -----------------------------------------------------------------------------------------------------


def tunable_names() -> list[str]:
    """The registered filters that tune can tune: not the oracle (given the true state, it has nothing to tune),
    nor a filter that predicts with a sensor (tuning replays the commands and the position fix only)."""
    return [name for name in FILTERS.names() if resolve(name).tunable and resolve(name).needs_sensor is None]


def tunable_filter_option(value: str) -> str:
    """argparse type of tune's ``--filter``: a registered name or ``module:attribute`` with a search space."""
    import argparse

    filter_option(value)
    entry = resolve(value)
    if not entry.tunable:
        raise argparse.ArgumentTypeError(f"{value} has nothing to tune ({entry.description}); tunable: "
                                         f"{', '.join(tunable_names())} or module:attribute")
    if entry.needs_sensor is not None:
        raise argparse.ArgumentTypeError(f"{value} predicts with the {entry.needs_sensor}, and tuning replays the "
                                         "commands and the position fix only")
    return value


def tunable_filter_list_option(value: str) -> tuple[str, ...]:
    """argparse type of tune's ``--filter``: a comma-separated list (one name is a list of one), as run and campaign
    take it, each filter with a search space (``tunable_filter_option``); tuned one after another."""
    import argparse

    choice = filter_list_option(value)
    if isinstance(choice, str):  # all or none: tuning takes names
        raise argparse.ArgumentTypeError(f"tuning takes filter names, not {choice!r}: tunable: "
                                         f"{', '.join(tunable_names())} or module:attribute")
    return tuple(tunable_filter_option(name) for name in choice)


def parse_args(argv):
    p = ArgumentParser(prog=PROG, description="Tune a filter's Q and R (and the UKF's alpha, beta, kappa, the "
                       "regularised PF's bandwidth_scale) with a genetic algorithm on fixed trajectories (open loop) or "
                       "with every candidate flying its own vehicle (closed loop), and write a --params file for "
                       "quadsim.run, with its trace (PATH.trace.csv, PATH.trace.png). The three replace earlier "
                       "files together, at the end. A Ctrl-C or SIGTERM during the search writes the best so far, "
                       "marked interrupted, and exits 130 / 143. A tuned filter that ends lost or collapsed on the "
                       "held-out seeds is still written, with a warning line.")
    p.add_argument("--filter", required=True, type=tunable_filter_list_option, metavar="NAME[,NAME...]",
                   help=f"filters to tune, comma-separated, one after another (required): "
                        f"{', '.join(tunable_names())} or module:attribute")
    p.add_argument("--cost", default=None, help="j1 (squared position error, needs truth) or j2 (the paper's "
                   "smoothness cost, no truth) for an open-loop scenario (default j1); tracking (each candidate "
                   "flies its own vehicle: RMSE of its truth against the reference, a crash ranked by its time) "
                   "for a closed-loop one (its default; ekf and ukf, the paper's position fix)")
    p.add_argument("--config", type=path_option, default=CONFIG_DIR / "hurricane_cat5.yaml",
                   help="scenario YAML (default: configs/hurricane_cat5.yaml, the paper's case)")
    p.add_argument("--tuning", type=path_option, default=None,
                   help="YAML with GA settings and bounds (TuningConfig keys; default: none, the paper's settings "
                        "and the filter's own bounds)")
    p.add_argument("--generations", type=int, default=None,
                   help="at most this many generations (default: the --tuning file's, else 600, the paper's)")
    p.add_argument("--population", type=int, default=None,
                   help="population size, at least the number of starting points (the defaults and the paper "
                        "preset where one exists) (default: the --tuning file's, else 50, the paper's)")
    p.add_argument("--duration", type=duration_option, default=30.0, help="seconds per trajectory (default: 30)")
    p.add_argument("--seeds", type=int, default=1, metavar="K", help="trajectories to tune on (default: 1)")
    p.add_argument("--seed", type=seed_option, default=0, metavar="S",
                   help="first trajectory seed: tunes on the runs of seeds S .. S+K-1 (default: 0)")
    p.add_argument("--particles", type=int, default=None, help="particle count of a particle filter, fixed during "
                   "tuning (default: the preset's, else the filter's default); refused for a filter without particles")
    p.add_argument("--out", type=path_option, default=None, metavar="PATH.yaml",
                   help="params file to write (default: runs/tuned_<filter>_<cost>.yaml, one per filter); the trace "
                        "goes beside it; with several filters each takes the default")
    p.add_argument("--sensors", default=None, choices=tuple(SENSOR_PRESETS), metavar="PRESET",
                   help=f"the sensors the vehicle carries, a preset: {', '.join(SENSOR_PRESETS)} (default: the "
                        "scenario's sensors: section, else paper, the position fix every control step); tuning "
                        "scores the position fix only")
    p.add_argument("--no-progress", action="store_true",
                   help="do not show the progress bar on stderr (default: shown)")
    args = p.parse_args(argv)
    if args.cost is not None and args.cost not in COSTS:
        p.error(f"--cost must be j1, j2 or tracking, got {args.cost!r}")
    for name in ("generations", "population", "seeds", "particles"):
        value = getattr(args, name)
        if value is not None and value < 1:
            p.error(f"--{name} must be at least 1, got {value}")
    for name in args.filter:
        if args.particles is not None and not resolve(name).particles:
            p.error(f"--particles {args.particles}: --filter {name} has no particles")
    if args.out is not None and len(args.filter) > 1:
        p.error(f"--out {args.out} names one params file, and --filter {','.join(args.filter)} tunes "
                f"{len(args.filter)} filters: leave --out out (each goes to runs/tuned_<filter>_<cost>.yaml)")
    if args.seed + args.seeds - 1 > MAX_SEED:
        p.error(f"--seed {args.seed} --seeds {args.seeds} reach seed {args.seed + args.seeds - 1}, beyond 2^63-1 = "
                f"{MAX_SEED}")
    if args.out is not None and args.out.suffix not in (".yaml", ".yml"):
        p.error(f"--out must end in .yaml, got {args.out}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    with handled_signals(PROG):
        status = 0
        for name in args.filter:  # one after another, each with the options given
            status = max(status, _main(argparse.Namespace(**(vars(args) | {"filter": name}))))
            if status in (EXIT_INTERRUPTED, EXIT_TERMINATED):  # the user stopped the command: no next filter
                break
        return status


def trace_paths(out: Path) -> tuple[Path, Path]:
    return out.with_suffix(".trace.csv"), out.with_suffix(".trace.png")


def write_outputs(out: Path, filter_name: str, params: FilterParams, comment: str, trace: list[dict],
                  title: str) -> None:
    """The params file and its trace, replaced together (``written_together``): an interrupt or a write error
    before the end keeps all three earlier files."""
    csv_path, png_path = trace_paths(out)
    with written_together(PROG) as outputs:
        outputs.write_text(out, params_yaml(filter_name, params, comment=comment))
        outputs.write_text(csv_path, trace_csv(trace))
        plot_trace(outputs.partial(png_path, suffix=".png"), trace, title)


def holdout_warnings(filter_name: str, params: FilterParams, config: ScenarioConfig, seeds: Sequence[int],
                     duration_s: float) -> list[str]:
    """What a run of the tuned filter would report on ``seeds`` (its statuses and, closed loop, its vehicle's),
    for each seed that is not ``ok`` / ``complete``."""
    found = []
    for seed in seeds:
        trial = run_trial(config, seed=seed, duration_s=duration_s, filters={filter_name: params})
        status, detail, _ = trial.statuses[filter_name]
        if status is not FilterStatus.OK:
            found.append(f"seed {seed}: {status.value} ({detail})")
        flight = trial.flights[filter_name]
        if flight.flown_by == filter_name and flight.truth.status.value != "complete":
            found.append(f"seed {seed}: its vehicle {flight.truth.status.value} ({flight.truth.status_detail})")
    return found


def _main(args) -> int:
    with reported_errors(PROG):
        config = with_sensor_preset(load_scenario(args.config), args.sensors)
        open_loop = build_controller(config).open_loop
    if args.cost is None:
        args.cost = "j1" if open_loop else "tracking"
    if open_loop and args.cost == "tracking":
        fail(PROG, f"--cost tracking needs a closed-loop scenario; {args.config} is open loop "
                   f"(control.controller = {config.control.controller!r}): use j1 or j2")
    if not open_loop and args.cost != "tracking":
        fail(PROG, f"--cost {args.cost}: {args.config} is closed loop (control.controller = "
                   f"{config.control.controller!r}), where every candidate flies its own vehicle: use --cost tracking")
    if not open_loop and args.filter not in CLOSED_LOOP_KINDS:
        fail(PROG, f"--filter {args.filter}: closed-loop tuning flies the candidates as one batched population, "
                   f"which exists for {' and '.join(CLOSED_LOOP_KINDS)} only")
    entry = resolve(args.filter)
    with reported_errors(PROG):
        if not open_loop:  # a sensor the population cannot read is refused now, before any work
            check_closed_loop_sensors(config)
        else:
            check_fix_every_step(config, "tuning replays the position fix once every control step: give it a "
                                         "reading every step, on time, none lost (--sensors paper or mocap)")
        tuning = load(TuningConfig, args.tuning) if args.tuning else TuningConfig()
        overrides = {k: v for k, v in (("generations", args.generations), ("population", args.population))
                     if v is not None}
        tuning = dataclasses.replace(tuning, **overrides)
        defaults = default_params_for(args.filter, config)
        check_filter(args.filter, defaults, config)  # a plug-in that cannot be built or lacks a member: refused now
        starts = {"default": defaults}
        preset_name = PRESETS.get((args.filter, args.cost))
        if preset_name:
            starts["paper preset"] = load_filter_params(CONFIG_DIR / "filters" / preset_name).apply(defaults)
        if entry.particles:
            n = args.particles or starts.get("paper preset", defaults).n_particles
            starts = {k: v.replace(n_particles=n) for k, v in starts.items()}
    if tuning.population < len(starts):  # the GA seeds every start into its first generation: none is dropped
        where = "--population" if args.population is not None else f"population in {args.tuning}"
        fail(PROG, f"{where} {tuning.population} is smaller than the {len(starts)} starting points seeded into the "
                   f"first generation ({', '.join(starts)}): give at least {len(starts)}")
    unwritable = [b.name for b in entry.tunable if params_file_key(b) is None]
    if unwritable:  # found now, not after hours of tuning
        fail(PROG, f"--filter {args.filter}: its search space has blocks a params file cannot hold: "
                   f"{', '.join(unwritable)}")
    out = args.out or Path("runs") / f"tuned_{args.filter}_{args.cost}.yaml"
    csv_path, png_path = trace_paths(out)
    check_outputs(PROG, {"--out": (out, out.suffix), "--out (trace)": (csv_path, ".csv"),
                         "--out (plot)": (png_path, ".png")},
                  inputs={"--config": args.config, "--tuning": args.tuning})
    with reported_errors(PROG):
        config.timing.check_duration(args.duration, "--duration")
    warn_silent_sensors(PROG, config, args.duration)
    n_steps = config.timing.n_control_steps(args.duration)
    with reported_errors(PROG):  # the whole population's filters on one trajectory at a time, before any work
        check_memory(config, n_steps, {args.filter: starts["default"]}, duration_option="--duration",
                     params_source="--particles" if args.particles else None)
        try:  # the same with every candidate at once: too big now is the population's size
            check_memory(config, n_steps, {args.filter: starts["default"]}, duration_option="--duration",
                         copies=tuning.population, params_source="--particles" if args.particles else None)
        except ConfigError as err:
            source = None if args.population is not None or args.tuning is None else str(args.tuning)
            raise ConfigError("--population" if args.population is not None else "population", tuning.population,
                              f"its candidates at once: {err.reason.removesuffix('; run shorter')}", source) from None
        if open_loop:  # the fixed trajectories of every tuning seed are held for the whole search
            try:
                check_memory(config, n_steps * args.seeds, {}, duration_option="--seeds")
            except ConfigError as err:
                raise ConfigError("--seeds", args.seeds, f"{args.seeds} trajectories of {args.duration:g} s, held "
                                  f"for the whole search: {err.reason.removesuffix('; run shorter')}") from None
    # a start outside the search bounds is scored clipped to them: say so, and label it as what it is
    space = SearchSpace(entry, tuning, next(iter(starts.values())))
    for name in list(starts):
        outside = space.outside(starts[name])
        if outside:
            label = f"{name} (clipped to the bounds)"
            print(f"{PROG}: warning: the search bounds{f' of {args.tuning}' if args.tuning else ''} exclude the "
                  f"{name}'s {', '.join(outside)}; it is scored clipped to them, as {label!r}", file=sys.stderr)
            starts = {(label if k == name else k): (space.clipped(v) if k == name else v) for k, v in starts.items()}
    extra = [s for s in config.sensors.names if s != config.sensors.position_fix]
    if open_loop and extra:
        print(f"{PROG}: warning: tuning scores the position fix ({config.sensors.position_fix}) only; the "
              f"scenario's {', '.join(extra)} {'is' if len(extra) == 1 else 'are'} not used", file=sys.stderr)

    seeds = list(range(args.seed, args.seed + args.seeds))
    holdout = list(range(args.seed + args.seeds, args.seed + args.seeds + tuning.holdout_seeds))
    print(f"{PROG}: {args.filter} on {config.name}, cost {args.cost.upper()}, seeds {seeds[0]}..{seeds[-1]}, "
          f"{args.duration:g} s each; population {tuning.population}, at most {tuning.generations} generations",
          file=sys.stderr)
    with reported_errors(PROG):
        data = TuningData.make(config, seeds, args.duration)
    for trial in data.trials:
        truth = trial.truth
        if truth.status.failed:
            print(f"{PROG}: error: the truth of seed {trial.seed} is {truth.status.value}: {truth.status_detail}",
                  file=sys.stderr)
            return EXIT_FAILED_RUN
        if truth.status.value != "complete":
            print(f"{PROG}: note: the truth of seed {trial.seed} {truth.status.value} ({truth.status_detail}); "
                  f"its cost covers the {truth.time_s[-1]:g} s before", file=sys.stderr)
    with progress_bar(tuning.generations, "GA", enabled=not args.no_progress, unit="gen") as bar:
        def report(row, evals_per_s):
            bar.update(1)
            bar.set_postfix_str(f"best {row['best']:.6g}, {evals_per_s:.0f} evals/s")

        result = tune(args.filter, args.cost, data, tuning, seed=args.seed, starts=starts, progress=report)

    if not np.isfinite(result.best_cost):  # every candidate broke down: there is no result to write
        print(f"{PROG}: error: every candidate of {len(result.trace)} generations raised or diverged (cost inf on "
              f"seeds {seeds[0]}..{seeds[-1]}); nothing written", file=sys.stderr)
        return EXIT_FAILED_RUN
    comment = (f"{args.filter.upper()} tuned by quadsim.tune: cost {args.cost.upper()} = {result.best_cost:.6g} on "
               f"{config.name}, seeds {seeds[0]}..{seeds[-1]}, {args.duration:g} s each\n"
               f"({len(result.trace)} generations of {tuning.population}; stopped: {result.stopped})")
    title = f"{args.filter.upper()} {args.cost.upper()} on {config.name}"
    if result.interrupted is not None:
        interrupted(result.interrupted, out, args.filter, result, comment, title, tuning)

    try:
        held = TuningData.make(config, holdout, args.duration) if holdout else None
        candidates = {**starts, "tuned": result.best}
        held_costs = population_costs(args.filter, list(candidates.values()), held, args.cost) if held else None
        warnings = holdout_warnings(args.filter, result.best, config, holdout or seeds, args.duration)
    except (KeyboardInterrupt, Terminated) as signal_:  # the search is done: keep it, marked
        interrupted(signal_, out, args.filter, result, comment, title, tuning, during="the hold-out evaluation")
    write_outputs(out, args.filter, result.best, comment, result.trace, title)

    print(f"stopped after {len(result.trace)} generations: {result.stopped}")
    width = max(14, *map(len, candidates))
    tuning_costs = {**result.seeds_cost, "tuned": result.best_cost}
    print(f"{'candidate':{width}s} {'tuning cost':>12s}" + (f" {'held-out cost':>14s}" if holdout else ""))
    for i, name in enumerate(candidates):
        row = f"{name:{width}s} {tuning_costs[name]:12.6g}"
        if held_costs is not None:
            row += f" {held_costs[i]:14.6g}"
        print(row)
    if holdout:
        print(f"(held-out: seeds {holdout[0]}..{holdout[-1]}, not used for tuning)")
    print(f"params: {out}  (use: python -m quadsim.run --filter {args.filter} --params {out})")
    print(f"trace: {csv_path}, {png_path}")
    if warnings:
        print(f"{PROG}: warning: the tuned {args.filter} is not to be trusted on the "
              f"{'held-out' if holdout else 'tuning'} seeds: {'; '.join(warnings)}", file=sys.stderr)
    return 0


def interrupted(signal_: BaseException, out: Path, filter_name: str, result: TuningResult, comment: str, title: str,
                tuning: TuningConfig, *, during: str | None = None) -> "NoReturn":  # noqa: F821
    """A Ctrl-C or SIGTERM after at least one generation: the best so far and the trace so far, written together
    and marked as interrupted, then exit 130 / 143."""
    what = "interrupted" if isinstance(signal_, KeyboardInterrupt) else "terminated"
    when = during or f"the search, after generation {len(result.trace)} of at most {tuning.generations}"
    marker = (f"{what.upper()} during {when}: the best so far, not a finished tuning"
              + ("" if during is None else " (not scored on the held-out seeds)"))
    write_outputs(out, filter_name, result.best, f"{marker}\n{comment}", result.trace, f"{title} ({what})")
    csv_path, png_path = trace_paths(out)
    print(f"\n{PROG}: {what} during {when}; kept the best so far, marked {what}: {out}, {csv_path}, {png_path}",
          file=sys.stderr)
    raise SystemExit(EXIT_INTERRUPTED if isinstance(signal_, KeyboardInterrupt) else EXIT_TERMINATED)


if __name__ == "__main__":
    sys.exit(main())
