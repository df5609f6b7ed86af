"""One trial: every filter of a scenario and seed through the loop (``quadsim.experiment.loop``), scored.

Whether commands depend on the estimate is the controller's ``open_loop``. Open loop (the paper's hover): one
vehicle flies and every filter estimates it: every filter sees identical data, and tuning and campaigns can pair
them seed by seed. Closed loop: every filter flies its own vehicle on its own estimate, side by side, in the same
gusts and with the same sensor-noise draws (both come from the seed's named streams). Either way the result maps
each filter to the flight it estimated (``TrialResult.flights``).
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from estimators import FilterParams
from estimators.base import setup_model
from quadsim.config import ScenarioConfig
from quadsim.control.build import build_controller
from quadsim.control.contract import Controller
from quadsim.experiment.batched_run import BatchedRun
from quadsim.experiment.estimator_run import EstimatorRun
from quadsim.experiment.loop import EstimatorRuns, Progress, fly, replay, replay_all
from quadsim.experiment.metrics import FilterStatus, filter_status, score
from quadsim.experiment.records import FlightRecord, TrialResult, TruthRecord
from quadsim.experiment.vehicles import population, seed_population
from quadsim.filters import model_of, resolve
from quadsim.world.sensors import SensorRecord, sensors_of


def fix_std_m(config: ScenarioConfig) -> float:
    """The position fix's noise (m, its larger axis): what "lost" is measured in (``filter_status``)."""
    fix = next(s for s in sensors_of(config) if s.name == config.sensors.position_fix)
    return float(np.sqrt(np.max(np.diag(fix.R))))


def fix_per_step(record: SensorRecord, n: int, dt_s: float) -> np.ndarray:
    """The position fix ``(n, 2)`` at the control steps' ends ``dt ... n dt``: each reading at the step whose end
    is its sample time, NaN at steps without one (a slower, dropped or off-grid fix). The paper's fix, one reading
    per step without latency, is its own record's array."""
    k = len(record.step)
    if k == n and np.array_equal(record.step, np.arange(n)) and np.array_equal(record.time_s, np.arange(1, n + 1) * dt_s):
        return record.z
    out = np.full((n, record.z.shape[1] if record.z.ndim == 2 else 2), np.nan)
    index = np.rint(record.time_s / dt_s).astype(np.int64) - 1
    on_grid = np.isclose(index + 1, record.time_s / dt_s, rtol=0, atol=1e-6) & (index >= 0) & (index < n)
    out[index[on_grid]] = record.z[on_grid]
    return out




def flight_score(truth: TruthRecord, controller: Controller, config: ScenarioConfig, path: np.ndarray | None = None) -> dict:
    """How a closed-loop flight went: the truth's position against the controller's reference (RMS per axis, the
    95th percentile and the largest of the distance, m), the control effort (RMS of F - m g, N, and of tau, N m),
    the fraction of steps at which the rotors saturated, and the pitch range flown (rad). ``path`` (n + 1, 2) is the
    reference's position at the truth's times (None: no reference)."""
    pitch = truth.state[:, truth.state_names.index("theta")]
    thrust, torque = (truth.command[:, truth.command_names.index(c)] for c in ("F", "tau"))
    out = {"saturation_fraction": controller.saturation_fraction,
           "pitch_min_rad": float(pitch.min()), "pitch_max_rad": float(pitch.max()),
           "effort_thrust_rms_n": float(np.sqrt(np.mean((thrust
                                                         - config.vehicle.mass_kg * config.vehicle.gravity_mps2) ** 2))),
           "effort_torque_rms_nm": float(np.sqrt(np.mean(torque ** 2)))}
    if path is not None and truth.n_steps:
        error = truth.state[1:, :2] - path[1:]
        distance = np.hypot(error[:, 0], error[:, 1])
        out |= {"tracking_rmse": {"p_n": float(np.sqrt(np.mean(error[:, 0] ** 2))),
                                  "h": float(np.sqrt(np.mean(error[:, 1] ** 2)))},
                "tracking_rmse_position": float(np.sqrt(np.mean(distance**2))),
                "tracking_p95": float(np.percentile(distance, 95)), "tracking_max": float(distance.max())}
    return out


def _controllers(controller, config: ScenarioConfig):
    """``make(config)`` for run_trial's ``controller`` (None, a registered name, a factory, or a controller: the
    given one flies the first vehicle, copies of it the others)."""
    if controller is None or isinstance(controller, str):
        return lambda config, name=controller: build_controller(config, name)
    if isinstance(controller, Controller):
        unused = [controller]
        return lambda config: unused.pop() if unused else copy.deepcopy(controller)
    return controller


def run_trial(config: ScenarioConfig, *, seed: int = 0, duration_s: float | None = None,
              filters: dict[str, FilterParams] | None = None, controller=None,
              progress: Progress | None = None) -> TrialResult:
    """Every filter of ``filters`` (name -> params; a name is registered or ``module:attribute``) through the loop.

    ``controller``: None for the scenario's own (its ``control:`` section; without one the paper's open-loop
    hover), a registered name (``quadsim.registry.CONTROLLERS``, built with the section's gains and reference), a
    factory ``make(config)``, or a ``Controller`` (it flies the first vehicle, a copy of it every other). Every
    controller is ``reset()`` before its flight. Open loop: one vehicle, every filter estimating it. Closed loop:
    each filter flies its own vehicle on its own estimate, all side by side."""
    filters = filters or {}
    make = _controllers(controller, config)
    first = make(config)
    n = config.timing.n_control_steps(duration_s)
    runs = [EstimatorRun(name, resolve(name), params, config, seed, n) for name, params in filters.items()]
    shared = first.open_loop or not runs
    dt = config.timing.control_step_s
    if shared:  # one flight, then each filter over it: every filter sees identical data
        flyers = population(config, seed, n, 1)
        vehicles = (FlightRecord(*fly(flyers, [first], dt_s=dt, progress=progress, stage="truth")[0]),)
        for run in runs:
            replay(vehicles[0], [run], dt, progress, stage=run.name)
        flights = {run.name: vehicles[0] for run in runs}
    else:
        controllers = [first] + [make(config) for _ in runs[1:]]
        flyers = population(config, seed, n, len(controllers))
        flown = fly(flyers, controllers, EstimatorRuns(runs, shared=False), dt_s=dt, progress=progress,
                    stage="flights")
        vehicles = tuple(_scored_flight(run.name, truth, sensors, flyer, config)
                         for run, (truth, sensors), flyer in zip(runs, flown, controllers))
        flights = {run.name: flight for run, flight in zip(runs, vehicles)}
    return _scored(config, seed, runs, flights, vehicles, flyers[0].gust)


def _scored(config: ScenarioConfig, seed: int, runs, flights: dict[str, FlightRecord],
            vehicles: tuple[FlightRecord, ...], gusts: np.ndarray | None) -> TrialResult:
    """The ``TrialResult`` of one seed: each run (an ``EstimatorRun``, or a member of a ``BatchedRun``: anything with
    a ``name`` and a ``record()``) scored against the flight it estimated."""
    dt = config.timing.control_step_s
    records, scores, statuses = {}, {}, {}
    fix = config.sensors.position_fix
    for run in runs:
        name, flight = run.name, flights[run.name]
        own_truth = flight.truth
        k = own_truth.n_steps
        record = run.record()
        record = dataclasses.replace(record, **{f: getattr(record, f)[:k] for f in ("x", "P", "y", "S", "step_time_s")},
                                     ess=None if record.ess is None else record.ess[:k],
                                     x_all=record.x_all[:k], std_all=record.std_all[:k],
                                     nis_by_sensor={s: (v[:k], m) for s, (v, m) in record.nis_by_sensor.items()})
        records[name] = record
        z = fix_per_step(flight.sensors[fix], k, dt)
        with np.errstate(all="ignore"):
            scores[name] = score(record.x, record.P, record.y, record.S, own_truth.state[1:], z[:k],
                                 record.step_time_s, estimated=record.estimated)
            e = record.estimated
            statuses[name] = filter_status((record.x - own_truth.state[1:])[:, e], record.P[:, e[:, None], e],
                                           position_std_m=fix_std_m(config), dt_s=dt, ess=record.ess)
        if record.failure is not None:
            statuses[name] = FilterStatus.LOST, *record.failure
    measurement = fix_per_step(vehicles[0].sensors[fix], vehicles[0].truth.n_steps, dt)
    return TrialResult(config=config, seed=seed, vehicles=vehicles, flights=flights, measurement=measurement,
                       filters=records, scores=scores, statuses=statuses, gusts=gusts)


def flies_open_loop(config: ScenarioConfig) -> bool:
    """Whether the scenario's controller reads no estimate (``run_trial`` flies one vehicle, replayed by every
    filter)."""
    return build_controller(config).open_loop


def run_trials(config: ScenarioConfig, filters: dict[int, dict[str, FilterParams]], *,
               duration_s: float | None = None) -> dict[int, TrialResult]:
    """The trials of several seeds of one scenario at once: ``filters[seed]`` the filters (name -> params) of seed
    ``seed``; result[seed] is ``run_trial(config, seed=seed, duration_s=duration_s, filters=filters[seed])``, bit for
    bit but the step times.

    A filter with a population over seeds (``FilterEntry.seed_population``) runs as one ``BatchedRun`` over every
    seed that runs it with the same params (its step times: each batched step's shared evenly among its members):
    open loop replaying the seeds' flights, each seed's truth flown once; closed loop flying one vehicle per seed
    (``seed_population``: each in its seed's wind, with its seed's streams), member i flying vehicle i. Every other
    filter runs seed by seed in open loop, as ``run_trial`` runs it; in closed loop its single filters fly one vehicle
    per seed side by side, each its seed's ``EstimatorRun``."""
    if not filters:
        return {}
    if not flies_open_loop(config):
        return _closed_loop_trials(config, filters, duration_s)
    n = config.timing.n_control_steps(duration_s)
    dt = config.timing.control_step_s
    flown, gusts = {}, {}
    for seed in filters:  # one flight per seed, as run_trial flies it
        flyers = population(config, seed, n, 1)
        flown[seed] = FlightRecord(*fly(flyers, [build_controller(config)], dt_s=dt, stage="truth")[0])
        gusts[seed] = flyers[0].gust
    runs: dict[int, dict] = {seed: {} for seed in filters}
    together, alone = _populations(config, filters)
    for seed, named in alone.items():
        for name, params in named.items():
            run = runs[seed][name] = EstimatorRun(name, resolve(name), params, config, seed, n)
            replay(flown[seed], [run], dt, stage=name)
    for (name, _), seeds in together.items():
        batch = BatchedRun(name, resolve(name), filters[seeds[0]][name], config, len(seeds), n)
        replay_all([flown[seed] for seed in seeds], batch, dt)
        for seed, member in zip(seeds, batch.members):
            runs[seed][name] = member
    return {seed: _scored(config, seed, [runs[seed][name] for name in named], {name: flown[seed] for name in named},
                          (flown[seed],), gusts[seed])
            for seed, named in filters.items()}


def _populations(config: ScenarioConfig,
                 filters: dict[int, dict[str, FilterParams]]) -> tuple[dict[tuple, list[int]], dict[int, dict]]:
    """``(together, alone)``: per (name, params) of a filter with a population over seeds (``_batches``), the seeds
    that run it; per seed, its other filters."""
    together: dict[tuple, list[int]] = {}
    alone: dict[int, dict] = {seed: {} for seed in filters}
    batches: dict[tuple, bool] = {}
    for seed, named in filters.items():
        for name, params in named.items():
            key = (name, id(params))
            if key not in batches:
                batches[key] = _batches(config, name, params)
            if batches[key]:
                together.setdefault((name, id(params)), []).append(seed)
            else:
                alone[seed][name] = params
    return together, alone


def _batches(config: ScenarioConfig, name: str, params: FilterParams) -> bool:
    """Whether filter ``name`` with ``params`` runs as a population over seeds: it has one, and its process model
    under the params' settings takes a batch of states (``takes_batches``; a wind filter with the momentum inflow or
    a motor lag does not, and runs as its single filter, seed by seed)."""
    entry = resolve(name)
    if entry.seed_population is None:
        return False
    try:
        _, model = setup_model(params, model_of(entry, config))
    except (ValueError, TypeError):  # bad settings: BatchedRun says why, as the single filter would
        return True
    return bool(getattr(model, "takes_batches", True))


def _closed_loop_trials(config: ScenarioConfig, filters: dict[int, dict[str, FilterParams]],
                        duration_s: float | None) -> dict[int, TrialResult]:
    """``run_trials`` of a closed-loop scenario: each filter flies one vehicle per seed that runs it, side by side (a
    population over seeds, or each seed's single filter); each seed's result gathers its filters' flights in its
    filters' order."""
    n = config.timing.n_control_steps(duration_s)
    together, alone = _populations(config, filters)
    parts: dict[int, dict[str, TrialResult]] = {seed: {} for seed in filters}
    singles: dict[tuple, list[int]] = {}  # the other filters: per (name, params), the seeds that run it
    for seed, named in alone.items():
        for name, params in named.items():
            singles.setdefault((name, id(params)), []).append(seed)
    def batched(name, seeds):
        return BatchedRun(name, resolve(name), filters[seeds[0]][name], config, len(seeds), n, closed_loop=True)

    def single(name, seeds):
        runs = [EstimatorRun(name, resolve(name), filters[seed][name], config, seed, n) for seed in seeds]
        return EstimatorRuns(runs, shared=False)

    flights = [(name, seeds, batched) for (name, _), seeds in together.items()]
    flights += [(name, seeds, single) for (name, _), seeds in singles.items()]
    for name, seeds, build in flights:  # one vehicle per seed, side by side; each filter built when it flies
        estimators = build(name, seeds)
        controllers = [build_controller(config) for _ in seeds]
        vehicles = seed_population(config, seeds, n)
        flown = fly(vehicles, controllers, estimators, dt_s=config.timing.control_step_s, stage="flights")
        runs = estimators.members if isinstance(estimators, BatchedRun) else estimators.runs
        for seed, run, (truth, sensors), flyer, vehicle in zip(seeds, runs, flown, controllers, vehicles):
            flight = _scored_flight(name, truth, sensors, flyer, config)
            parts[seed][name] = _scored(config, seed, [run], {name: flight}, (flight,), vehicle.gust)
    out = {}
    for seed, named in filters.items():
        own = [parts[seed][name] for name in named]
        vehicles = tuple(part.flights[name] for name, part in zip(named, own))
        fix = config.sensors.position_fix
        measurement = fix_per_step(vehicles[0].sensors[fix], vehicles[0].truth.n_steps, config.timing.control_step_s)
        out[seed] = TrialResult(config=config, seed=seed, vehicles=vehicles, flights=dict(zip(named, vehicles)),
                                measurement=measurement,
                                filters={name: part.filters[name] for name, part in zip(named, own)},
                                scores={name: part.scores[name] for name, part in zip(named, own)},
                                statuses={name: part.statuses[name] for name, part in zip(named, own)},
                                gusts=own[0].gusts)
    return out


def filter_result(result: TrialResult, name: str) -> TrialResult:
    """The part of ``result`` that is filter ``name``'s: the ``TrialResult`` ``run_trial`` gives with that filter
    alone, since each filter of a trial runs as it would alone (open loop over the one flight, closed loop on its
    own vehicle). Closed loop, its flight becomes the first (``truth``, ``measurement``), as it is alone."""
    flight = result.flights[name]
    if flight is result.vehicles[0]:
        measurement = result.measurement
    else:
        measurement = fix_per_step(flight.sensors[result.config.sensors.position_fix], flight.truth.n_steps,
                                   result.config.timing.control_step_s)
    return dataclasses.replace(result, vehicles=(flight,), flights={name: flight}, measurement=measurement,
                               filters={name: result.filters[name]}, scores={name: result.scores[name]},
                               statuses={name: result.statuses[name]})


def _scored_flight(name: str, truth: TruthRecord, sensors: dict[str, SensorRecord], flyer: Controller,
                   config: ScenarioConfig) -> FlightRecord:
    """The flight filter ``name`` flew, scored against the path its controller was asked to fly."""
    reference = flyer.reference
    path = None if reference is None else np.array([reference.at(float(t)).position for t in truth.time_s])
    return FlightRecord(truth, sensors, flown_by=name, score=flight_score(truth, flyer, config, path),
                        reference_path=path)
