"""The loop: the single place where time advances, for a population of one vehicle or many.

Per control step each vehicle still flying takes four moments, always in this order: the **controller** (the
command of this step, from its vehicle's estimate or from a schedule) → the **world** (MuJoCo physics substeps
with the wind's force hook, or a recorded flight played back: ``quadsim.experiment.vehicles``) → the **sensors**
(each at its own rate, from its own random stream) → and then, for the whole population at once, the
**estimator** (``Estimators.step``: predict with the commands applied, update with whatever readings arrived),
whose estimates the controllers fly on at the next step.

A run, a closed-loop flight, a replay of a flown truth, a tuning population and a campaign's trials all fly
through ``fly``. Which filter estimates which vehicle is the ``Estimators``' business: every filter on its own
vehicle (closed loop), or every filter on the one vehicle whose commands read no estimate (open loop).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from quadsim.config import ScenarioConfig
from quadsim.control.contract import Commands, CommandsTogether, Controller, FeedsForwardDisturbance
from quadsim.control.open_loop import Schedule
from quadsim.experiment.estimator_run import EstimatorRun
from quadsim.experiment.records import ExitStatus, FlightRecord, TruthRecord
from quadsim.experiment.vehicles import Fleet, RecordedVehicle, population
from quadsim.registry import CONTROLLERS
from quadsim.world import substeps
from quadsim.world.sensors import SensorRecord

#: ``command(t_s, k) -> (2,) [F, tau]`` for control step k starting at time t_s.
CommandFn = Callable[[float, int], np.ndarray]
#: ``progress(stage, k, n)``: k of the flight's n control steps done in ``stage``
Progress = Callable[[str, int, int], None]


class Estimators:
    """The estimator moment of a population of vehicles. ``step`` takes control step ``k`` (ending at ``t_s``) of
    every vehicle still ``flying`` at once: ``commands[i]`` the command vehicle i flew, ``readings[i]`` the
    ``(name, z, sample_time_s)`` delivered to it (oldest first), ``truths[i]`` its true state at ``t_s`` (rows of
    vehicles not flying are to be ignored). ``estimates()`` gives, per vehicle, the vehicle state its controller
    flies on next (None: none); ``unusable(t_s, vehicles)`` why a vehicle of ``vehicles`` has nothing to fly on,
    which ends its flight (``ExitStatus.ABORTED``); ``disturbance_accels()`` per vehicle the estimated drag
    acceleration a ``FeedsForwardDisturbance`` controller is given (None: none)."""

    def step(self, k: int, t_s: float, commands: np.ndarray, readings: list[list], truths: np.ndarray,
             flying: list[int]) -> None:
        raise NotImplementedError

    def estimates(self) -> list[np.ndarray | None]:
        raise NotImplementedError

    def unusable(self, t_s: float, vehicles: list[int]) -> dict[int, str]:
        return {}

    def disturbance_accels(self) -> list[np.ndarray | None]:
        return [None] * len(self.estimates())


class EstimatorRuns(Estimators):
    """Single filters (``EstimatorRun``) as the estimator moment: with ``shared`` every run estimates vehicle 0,
    whose controller reads no estimate (open loop); otherwise run i estimates, and steers, vehicle i."""

    def __init__(self, runs: Sequence[EstimatorRun], *, shared: bool):
        self.runs, self.shared = list(runs), shared

    def step(self, k, t_s, commands, readings, truths, flying):
        if self.shared:
            if flying:
                for run in self.runs:
                    run.step(k, t_s, commands[0], readings[0], truth=truths[0])
            return
        for i in flying:
            self.runs[i].step(k, t_s, commands[i], readings[i], truth=truths[i])

    def estimates(self):
        return [None] if self.shared else [run.estimate for run in self.runs]

    def unusable(self, t_s, vehicles):
        if self.shared:
            return {}
        found = {i: self.runs[i].unusable(self.runs[i].estimate, t_s) for i in vehicles}
        return {i: why for i, why in found.items() if why is not None}

    def disturbance_accels(self):
        return [None] if self.shared else [run.disturbance_accel for run in self.runs]


def fly(vehicles: Sequence, controllers: Sequence[Controller], estimators: Estimators | None = None, *,
        dt_s: float, progress: Progress | None = None,
        stage: str = "flight") -> list[tuple[TruthRecord, dict[str, SensorRecord]]]:
    """The loop: every vehicle (``quadsim.experiment.vehicles``) flown by its controller, control step after control
    step of ``dt_s``, the estimator moment of all of them at once; a vehicle whose truth crashes or breaks down, or
    whose controller has no usable estimate, stops there while the others fly on. Returns, per vehicle, its truth
    and each sensor's delivered readings."""
    n = max(v.planned for v in vehicles)
    count = len(vehicles)
    n_x, n_u = vehicles[0].states.shape[1], vehicles[0].commands.shape[1]
    for controller in controllers:  # a controller with state of its own starts every flight afresh
        controller.reset()
    fed = [isinstance(c, FeedsForwardDisturbance) for c in controllers]
    together, fleet = _together(controllers), Fleet.of(vehicles)
    estimates = [None] * count
    flying = list(range(count))
    for k in range(n):
        readings: list[list] = [[]] * count
        if together is not None:  # controller: the command of this step
            given = together.commands(k * dt_s, estimates, flying)
        else:
            given = [None] * count
            for i in flying:
                given[i] = controllers[i].command(k * dt_s, estimates[i])
        if fleet is not None:  # world and sensors
            ended = fleet.step(k, given, flying)
        else:
            ended = [i for i in flying if vehicles[i].step(k, given[i]) is not ExitStatus.COMPLETE]
        for i in flying:
            readings[i] = vehicles[i].arrivals(k)
        if estimators is not None:  # estimator: predict with the applied commands, update with what arrived
            t_s = (k + 1) * dt_s
            if count == 1:  # the vehicle's own records, never written again: views do
                commands, truths = vehicles[0].commands[k:k + 1], vehicles[0].states[k + 1:k + 2]
            else:  # fresh each step: an estimator may keep a step's command
                commands, truths = np.zeros((count, n_u)), np.zeros((count, n_x))
                for i in flying:
                    commands[i], truths[i] = vehicles[i].commands[k], vehicles[i].states[k + 1]
            estimators.step(k, t_s, commands, readings, truths, flying)
            estimates = estimators.estimates()
            # the estimate the next step is flown on (none after the last step; a truth that ended keeps its status)
            going_on = [i for i in flying if i not in ended] if k + 1 < n else []
            for i, why in estimators.unusable(t_s, going_on).items():
                vehicles[i].abort(k, f"the controller had no usable estimate: {why}")
                ended.append(i)
            if any(fed):
                accels = estimators.disturbance_accels()
                for i in flying:
                    if fed[i]:
                        controllers[i].disturbance_accel = accels[i]
        if progress is not None and ((k + 1) % 500 == 0 or k + 1 == n):
            progress(stage, k + 1, n)
        if ended:
            flying = [i for i in flying if i not in ended]
            if not flying:
                break
    if together is not None:
        together.finish()
    return [vehicle.result() for vehicle in vehicles]


def _together(controllers: Sequence[Controller]) -> Commands | None:
    """The controllers' commands in one call (``CommandsTogether``), for a population of vehicles or once compiled
    code runs in the process anyway (``substeps.loaded``); None: each controller gives its own."""
    first = controllers[0]
    if not isinstance(first, CommandsTogether) or not (len(controllers) > 1 or substeps.loaded()):
        return None
    return type(first).together(list(controllers))


def fly_one(config: ScenarioConfig, controller: Controller, *, seed: int = 0, duration_s: float | None = None,
            estimator: EstimatorRun | None = None, progress: Progress | None = None,
            stage: str = "flight") -> tuple[TruthRecord, dict[str, SensorRecord]]:
    """``fly`` for one vehicle of ``config`` in the wind of ``seed`` from the configured initial state, flown by
    ``controller`` (on ``estimator``'s estimate, unless it is open loop)."""
    n = config.timing.n_control_steps(duration_s)
    estimators = None if estimator is None else EstimatorRuns([estimator], shared=controller.open_loop)
    return fly(population(config, seed, n, 1), [controller], estimators, dt_s=config.timing.control_step_s,
               progress=progress, stage=stage)[0]


def replay(flight: FlightRecord, estimators: Estimators | Sequence[EstimatorRun], dt_s: float,
           progress: Progress | None = None, stage: str = "replay") -> None:
    """The estimator moment alone over a flown flight's commands and readings, as they were flown
    (``RecordedVehicle``): ``estimators`` for the one vehicle, or single filters, all estimating it."""
    if not isinstance(estimators, Estimators):
        estimators = EstimatorRuns(estimators, shared=True)
    commands = flight.truth.command
    fly([RecordedVehicle(flight)], [Schedule(lambda t_s, k: commands[k], dt_s)], estimators, dt_s=dt_s,
        progress=progress, stage=stage)


def replay_all(flights: Sequence[FlightRecord], estimators: Estimators, dt_s: float) -> None:
    """The estimator moment alone over several flown flights at once, each as it was flown (``RecordedVehicle``):
    ``estimators`` for all of them, vehicle i the i-th flight (``quadsim.experiment.batched_run.BatchedRun``)."""
    schedules = [Schedule(lambda t_s, k, commands=f.truth.command: commands[k], dt_s) for f in flights]
    fly([RecordedVehicle(f) for f in flights], schedules, estimators, dt_s=dt_s, stage="replay")


def simulate_truth(config: ScenarioConfig, *, seed: int = 0, duration_s: float | None = None,
                   command: CommandFn | None = None, progress: Callable[[int, int], None] | None = None) -> TruthRecord:
    """The truth alone: MuJoCo for ``duration_s`` (default: the config's) under ``command(t_s, k)`` (default the
    open-loop hover), in the configured wind drawn from ``seed``'s wind stream."""
    controller = (CONTROLLERS["open_loop"](config) if command is None
                  else Schedule(command, config.timing.control_step_s))
    truth, _ = fly_one(config, controller, seed=seed, duration_s=duration_s,
                       progress=None if progress is None else lambda stage, k, n: progress(k, n))
    return truth
