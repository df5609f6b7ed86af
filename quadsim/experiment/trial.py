"""One trial: the single place where time advances.

Per control step the loop has four moments, always in this order: the **world** (MuJoCo physics substeps with the
wind's force hook) → the **sensors** (each at its own rate, from its own random stream) → the **estimator**
(``predict`` with the command actually applied, ``update`` with whatever readings arrived) → the **controller**
(the next command, from the estimate or from a schedule). ``fly`` is that loop for one vehicle.

Whether commands depend on the estimate is the controller's ``open_loop`` property. Open loop (the paper's hover):
the truth is flown once without an estimator and every filter is replayed over its commands and readings, the
estimator moment alone (``replay``): every filter sees identical data, and tuning and campaigns can pair them seed
by seed. Closed loop: every filter flies its own vehicle on its own estimate, in the same gusts and with the same
sensor-noise draws (both come from the seed's named streams).
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import enum
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from estimators import FilterParams, Measurement
from estimators.capabilities import (EstimatesDisturbance, ModelsItsSensors, PredictsWithSensor, ReadsTruth,
                                     ReportsParticles)
from estimators.model import STATE_NAMES
from quadsim import interrupts
from quadsim.config import ConfigError, ScenarioConfig
from quadsim.control.open_loop import Schedule
from quadsim.filters import FilterEntry, check_built, layout_problem, model_of, model_params, resolve, sensors_of
from quadsim.experiment.metrics import (FilterScore, FilterStatus, filter_status, normalised_squared, rmse,
                                       score)
from quadsim.registry import CONTROLLERS
from quadsim.seeding import stream
from quadsim.wind import gust_model
from quadsim.world.aero import WindForce, gust_to_world_wind
from quadsim.world.sensors import NOISE_CHUNK, Sample, SensorRecord
from quadsim.world.truth import TruthWorld
from quadsim.control.build import build_controller

#: ``command(t_s, k) -> (2,) [F, tau]`` for control step k starting at time t_s.
CommandFn = Callable[[float, int], np.ndarray]
#: ``progress(stage, k, n)``: k of the run's n control steps done in ``stage`` ("truth" or a filter's name)
Progress = Callable[[str, int, int], None]


class ExitStatus(enum.Enum):
    """How the truth run ended. ``complete`` ran the whole duration; the others stop the run where they happen:
    ``crashed`` the vehicle reached the ground (h = 0), a result; ``unstable`` MuJoCo reported an unstable
    simulation (its warning counters, e.g. a bad acceleration, after which it resets the state), and
    ``nonfinite`` a state that is not finite: both failures of the run, never results. ``aborted`` (closed loop
    only) the controller had no usable estimate to fly on, its filter having broken down or given a non-finite
    estimate: the flight stops there, the filter is ``lost``; a result of that filter, not of the vehicle."""

    COMPLETE = "complete"
    CRASHED = "crashed"
    UNSTABLE = "unstable"
    NONFINITE = "nonfinite"
    ABORTED = "aborted"

    @property
    def failed(self) -> bool:
        """True when the physics broke down (the run's numbers are not a result)."""
        return self in (ExitStatus.UNSTABLE, ExitStatus.NONFINITE)


@dataclass(frozen=True)
class TruthRecord:
    """Truth of one run, time-major. ``state[k]`` is the state at ``time_s[k]``; ``command[k]`` is held over
    ``[time_s[k], time_s[k+1])``."""

    time_s: np.ndarray  # (n + 1,)
    state: np.ndarray  # (n + 1, 6) [p_n, h, u, w, theta, q]
    command: np.ndarray  # (n, 2) [F, tau]
    status: ExitStatus
    gust: np.ndarray  # (n + 1, 2) [u_g, w_g] at time_s, m/s, w_g positive down
    wind_force: np.ndarray  # (n, 2) world [x, z] drag, N, averaged over each control step
    event_time_s: float | None = None  # when the run stopped early (crash: interpolated touchdown), else None
    status_detail: str = ""  # one line saying why, for statuses other than complete

    @property
    def n_steps(self) -> int:
        return len(self.command)


#: Memory a trial needs, measured with tracemalloc (hurricane scenario, 1 ms physics) and rounded up: the truth
#: and its wind per physics step, each filter's time-major records, scoring and recording per control step, and
#: a particle filter's working buffers per particle.
BYTES_PER_PHYSICS_STEP = 160
BYTES_PER_FILTER_STEP = 1000
BYTES_PER_PARTICLE = 800
#: The share of the available memory one trial's estimate may take (``check_memory``): the rest is left to the
#: interpreter, the libraries and whatever else runs beside it.
MEMORY_SHARE = 0.8


def sensor_bytes_per_step(config: ScenarioConfig) -> float:
    """Bytes the sensors' readings take per control step: each reading's values, time and delivery step."""
    dt = config.timing.control_step_s
    total = 0.0
    for s in sensors_of(config):
        per_step = s.rate_hz * dt if hasattr(s, "rate_hz") else 1.0 / s.period_steps
        total += per_step * 8 * (s.size + 2)
    return total


def available_memory_bytes() -> int:
    """Memory the system can give without swapping (``MemAvailable``), or all physical memory if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(config: ScenarioConfig, n_steps: int, filters: dict[str, FilterParams], *,
                 duration_option: str = "timing.duration_s", params_source: str | None = None,
                 available_bytes: int | None = None, copies: int = 1) -> int:
    """Estimated bytes of a trial (``copies`` filters of each kind at once, as a tuning population);
    ConfigError naming the option that makes it too big for this machine, before any work, rather than a
    MemoryError (or swapping) half-way through."""
    available = available_memory_bytes() if available_bytes is None else available_bytes
    steps = n_steps * (config.timing.substeps * BYTES_PER_PHYSICS_STEP
                       + copies * len(filters) * BYTES_PER_FILTER_STEP + sensor_bytes_per_step(config))
    particles = copies * max((p.n_particles * BYTES_PER_PARTICLE for name, p in filters.items()
                              if resolve(name).particles), default=0)
    need = steps + particles
    share = MEMORY_SHARE
    if need > share * available:
        gb = lambda b: f"{b / 2**30:.3g} GB"  # noqa: E731
        budget = (f"more than the {gb(share * available)} budget ({share:.0%} of the {gb(available)} this machine "
                  "has available)")
        if steps >= particles:
            duration = n_steps * config.timing.control_step_s
            raise ConfigError(duration_option, duration, f"needs about {gb(need)} of memory, {budget}; run shorter",
                              None)
        raise ConfigError("n_particles", max(p.n_particles for p in filters.values()),
                          f"needs about {gb(need)} of memory, {budget}", params_source)
    return need


def _nis(y: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``y^T S^-1 y`` per step ``(n,)`` of innovations ``y`` ``(n, m)``, NaN at the steps without an update."""
    nis = np.full(len(y), np.nan)
    updated = np.isfinite(y).all(axis=1)
    with np.errstate(all="ignore"):
        nis[updated] = normalised_squared(y[updated], S[updated])
    return nis


def _sensor_stream(seed: int, name: str) -> np.random.Generator:
    # the paper's position fix keeps the stream it always had ("sensor"); every other sensor gets its own
    return stream(seed, "sensor" if name == "position" else f"sensor/{name}")


class _SensorChannel:
    """One sensor through one flight: its sample steps and times, when each reading is delivered, which are lost,
    its noise, and the readings taken so far.

    A sensor of this package (``quadsim.world.sensors.Sensor``) samples at its ``sample_steps`` and draws its noise
    from ``noise_source``; a plug-in sensor with only ``period_steps`` and ``read(state, rng)`` reads the state at
    the end of every ``period_steps``-th control step, as before rates existed."""

    def __init__(self, sensor, seed: int, n: int, substeps: int, dt_s: float, physics_step_s: float):
        self.sensor = s = sensor
        self.rng = _sensor_stream(seed, s.name)
        self.legacy = not hasattr(s, "sample_steps")
        n_physics = n * substeps
        if self.legacy:
            steps = (np.arange(s.period_steps - 1, n, s.period_steps) + 1) * substeps
        else:
            steps = s.sample_steps(n_physics, physics_step_s)
        self.steps = steps.tolist()
        # sample times on the truth's grid: a sample at the end of control step k is at exactly truth.time_s[k + 1]
        self.times = ((steps // substeps) * dt_s + (steps % substeps) * physics_step_s).tolist()
        latency = float(getattr(s, "latency_s", 0.0))
        taken_in = (steps - 1) // substeps  # the control step during which each sample is taken
        if latency > 0:
            # the first control step whose end (k + 1) dt is at or after t + latency
            due = np.ceil((np.asarray(self.times) + latency) / dt_s - 1e-9).astype(np.int64) - 1
            self.deliver = np.maximum(due, taken_in).tolist()
        else:
            self.deliver = taken_in.tolist()
        self.lost = ([False] * len(self.steps) if self.legacy
                     else s.dropped(np.asarray(self.times), stream(seed, f"sensor/{s.name}/dropout")).tolist())
        self.noise = None if self.legacy else s.noise_source(self.rng)
        self._buffer, self._used = np.empty((0, s.size)), 0
        self.needs_imu = bool(getattr(s, "needs_imu", False))
        self.needs_air = bool(getattr(s, "needs_air", False))
        self.i = 0  # the next sample
        count = len(self.steps)  # the kept readings, in the order taken: their values, times and delivery steps
        self.z, self.t, self.due = np.empty((count, s.size)), np.empty(count), np.empty(count, dtype=np.int64)
        self.kept = 0
        self.delivered = 0

    @property
    def next_step(self) -> int | None:
        return self.steps[self.i] if self.i < len(self.steps) else None

    def _next_noise(self) -> np.ndarray:
        if self._used == len(self._buffer):
            self._buffer, self._used = self.noise.take(NOISE_CHUNK), 0
        self._used += 1
        return self._buffer[self._used - 1]

    def take(self, sample: Sample) -> None:
        """The reading of the current sample (whose step has been reached), kept unless it is lost."""
        i = self.i
        self.i += 1
        z = self.sensor.read(sample.state, self.rng) if self.legacy else self.sensor.read(sample, self._next_noise())
        if not self.lost[i]:
            j = self.kept
            self.z[j], self.t[j], self.due[j] = z, self.times[i], self.deliver[i]
            self.kept = j + 1

    def arrivals(self, k: int) -> list:
        """``(name, z, sample_time_s)`` of each reading delivered after control step ``k``, oldest first."""
        out = []
        while self.delivered < self.kept and self.due[self.delivered] <= k:
            j = self.delivered
            out.append((self.sensor.name, self.z[j], float(self.t[j])))
            self.delivered += 1
        return out

    def record(self) -> SensorRecord:
        """The readings delivered (those due after the flight's last step are not)."""
        k = self.delivered
        return SensorRecord(self.sensor.name, self.due[:k].copy(), self.t[:k].copy(), self.z[:k].copy())


class EstimatorRun:
    """One filter through the estimator moment of the loop, recording what it says after every control step.

    Readings are fused at the end of the control step in which their sample time falls: a reading delivered late
    (a fix with latency, sampled steps ago) is fused where it belongs, by going back to the filter as it was after
    that step, updating it there and predicting forward again over the stored commands and readings (the filter
    is copied after every step, only when a sensor has latency). The estimates recorded at the steps in between
    stay what the filter said then: a real vehicle flew on them.

    A reading taken inside the step describes an earlier instant than the step's end, where the filter stands. For
    most sensors the difference is below their noise; the gyro's is not (a cascade turns the pitch rate by more
    than its noise within one step), so the readings of a sensor that can say what it would read there
    (``at_step_end``: ``ImuSensor.at_step_end``) are first carried to the step's end under the commanded torques,
    the thrust's part taken off the specific force. Several readings of one sensor in a step are
    fused as one, their mean with ``R / n``: for a linear measurement the posterior of fusing them one after
    another, at the cost of one update. A filter's model of such a sensor that reads the past (an ``age_s``
    field: the wind filters' accelerometer, whose error is the gusts' change since the reading) is given the step's
    newest reading instead, with its age (``seen_age_s``): the older readings' errors are that same change, only
    longer, so fusing them as independent would overstate what they tell (at Category 5 a median NEES of 34
    against 8 with the newest alone).

    A filter with ``input_sensor = "imu"`` (the strapdown filters) predicts with the mean of that sensor's
    readings in the step instead of the command, followed by their pitch rate carried to the step's end (its
    ``omega_end``), and does not fuse them as measurements; every other filter fuses each sensor's readings
    through that sensor's measurement model."""

    def __init__(self, name: str, entry: FilterEntry, params: FilterParams, config: ScenarioConfig, seed: int,
                 n_steps: int, *, sensors: list | None = None):
        self.name = name
        sensors = sensors_of(config) if sensors is None else sensors  # (tests hand in sensors of their own)
        try:
            self.filter = f = entry.build(params, model_of(entry, config), stream(seed, name))
        except BaseException as err:  # a user's filter class that does not take (params, model[, rng]), or fails
            if interrupts.by_user(err):
                raise
            raise ConfigError(None, None, f"--filter {name} cannot be built: {_raised(err)}") from None
        try:  # what the loop reads of every filter, checked once here rather than failing somewhere in a step
            self.state_names = check_built(name, f)
        except ValueError as err:
            raise ConfigError(None, None, f"--filter {name}: {err}") from None
        except BaseException as err:  # a member that raises when it is read is the plug-in's fault too
            if interrupts.by_user(err):
                raise
            raise ConfigError(None, None, f"--filter {name}: reading its members raised {_raised(err)}") from None
        # How this filter sees each sensor: its own model of the sensor where it has one (``measurement_model_for``:
        # the wind filters' accelerometer), else the sensor's, the position fix with the filter's own (tunable) R,
        # any other sensor with its true noise.
        own = f.measurement_model_for if isinstance(f, ModelsItsSensors) else None
        self.models = {}
        #: the components of a sensor's reading that its measurement model explains (the IMU's: the gyro), if not all
        self.rows = {}
        for s in sensors:
            mine = own(tuple(getattr(s, "fields", ())), s.R) if own is not None and hasattr(s, "R") else None
            self.models[s.name] = mine or s.measurement_model(params.R if s.name == "position" else None)
            if mine is None and getattr(s, "model_rows", None) is not None:
                self.rows[s.name] = np.asarray(s.model_rows)
        #: a filter that is given the true state of each step (the oracle) before its predict and update
        self.wants_truth = isinstance(f, ReadsTruth)
        #: the sensor whose readings drive this filter's prediction instead of the command (strapdown), or None
        self.input_sensor = f.input_sensor if isinstance(f, PredictsWithSensor) else None
        if self.input_sensor is not None and self.input_sensor not in self.models:
            raise ConfigError("--filter", name, f"predicts with the {self.input_sensor!r} sensor, which the scenario "
                              f"does not carry (its sensors: {', '.join(self.models)})")
        if "p_n" not in self.state_names or "h" not in self.state_names:
            raise ConfigError("--filter", name, f"its state_names {self.state_names} must include p_n and h (the "
                              "position every filter is scored on)")
        #: the vehicle states it estimates (indices into STATE_NAMES) and where they are in its own state
        self.estimated = np.array([i for i, s in enumerate(STATE_NAMES) if s in self.state_names])
        self.vehicle_index = np.array([self.state_names.index(STATE_NAMES[i]) for i in self.estimated])
        n_x = len(self.state_names)
        self.x, self.P = np.full((n_steps, n_x), np.nan), np.full((n_steps, n_x, n_x), np.nan)
        #: per fused sensor, the innovation y (n, m) and its covariance S (n, m, m) of its last update in each step
        #: (NaN at steps without one); ``y``, ``S`` are the position fix's, the ones scored
        self.innovations = {s: (np.full((n_steps, m), np.nan), np.full((n_steps, m, m), np.nan))
                            for s, m in ((s, np.shape(model.R)[0]) for s, model in self.models.items())
                            if s != self.input_sensor}
        self.fix = config.sensors.position_fix  # the sensor every filter is scored on (position or gnss)
        self.y, self.S = self.innovations.get(self.fix) or (np.full((n_steps, 2), np.nan),
                                                            np.full((n_steps, 2, 2), np.nan))
        self.step_time_s = np.full(n_steps, np.nan)
        self.ess = np.full(n_steps, np.nan) if isinstance(f, ReportsParticles) else None
        self.error: str | None = None  # what it raised, and when
        #: why the trial stopped this filter (what it raised, or a non-finite estimate in closed loop) and when
        self.failure: tuple[str, float] | None = None
        self._last = -1  # the last step recorded
        self.dt_s = config.timing.control_step_s
        #: sensors whose readings taken inside a control step are carried to its end (``_current``): the IMU
        self.carriers = {s.name: s for s in sensors if hasattr(s, "at_step_end") and s.name != self.input_sensor}
        self._input_carrier = next((s for s in sensors if s.name == self.input_sensor and hasattr(s, "at_step_end")),
                                   None)
        self._vehicle = model_params(config)
        self._physics_step_s = config.timing.physics_step_s
        # (start_s, command) of the control steps back to the start of the longest interval a carried reading spans
        carried = [s for s in (*self.carriers.values(), self._input_carrier) if s is not None]
        self._commands = collections.deque(maxlen=2 + max(int(math.ceil(1.0 / (s.rate_hz * self.dt_s)))
                                                          for s in carried)) if carried else None
        self._means: dict = {}  # (sensor, n) -> the model of the mean of n readings; (sensor, "age", s) of one s old
        self._input = None  # the last input-sensor reading (held through a step without one)
        # Delayed readings: (filter copy after step k, command, readings fused at k) for the last steps
        latency = max((getattr(s, "latency_s", 0.0) for s in sensors), default=0.0)
        self._history = None
        # step -1: the filter before the first step. Not for a filter given the truth (the oracle): it fuses no
        # reading, and going back would hand it an old truth.
        if latency > 0 and not self.wants_truth:
            self._history = collections.deque([(-1, copy.deepcopy(f), None, [])],
                                              maxlen=int(math.ceil(latency / self.dt_s)) + 3)

    @property
    def estimate(self) -> np.ndarray | None:
        """The vehicle state ``[p_n, h, u, w, theta, q]`` of the last step (as recorded), NaN where the filter has
        no such state (None before the first step and once the filter broke down)."""
        if self.failure is not None or self._last < 0:
            return None
        x = np.full(len(STATE_NAMES), np.nan)
        x[self.estimated] = self.x[self._last, self.vehicle_index]
        return x

    def unusable(self, estimate: np.ndarray | None, t_s: float) -> str | None:
        """Why a controller cannot fly on ``estimate`` (this filter's of the step ending at ``t_s``), or None: the
        filter broke down, or a state it estimates is not finite (then the filter is stopped here, ``lost``)."""
        if estimate is None:
            return f"{self.name} raised {self.error}" if self.error is not None else f"{self.name} gave none"
        if np.isfinite(estimate[self.estimated]).all():
            return None
        self._stop(f"non-finite estimate at t = {t_s:.2f} s", t_s)
        return f"{self.name} gave a non-finite estimate at t = {t_s:.2f} s"

    def _stop(self, why: str, t_s: float) -> None:
        self.failure = (why, t_s)

    @property
    def disturbance_accel(self) -> np.ndarray | None:
        """The filter's estimated drag acceleration [north, up] (m/s^2) of the last step, for a controller's
        feed-forward: None when the filter gives none (no ``disturbance_accel``), broke down, or it is not finite."""
        if self.failure is not None or not isinstance(self.filter, EstimatesDisturbance):
            return None
        try:
            d = np.asarray(self.filter.disturbance_accel, dtype=float)
        except BaseException as err:  # a plug-in's own property: its failure, as in a step
            if interrupts.by_user(err):
                raise
            return None
        return d if d.shape == (2,) and np.all(np.isfinite(d)) else None

    def step(self, k: int, t_s: float, command: np.ndarray, readings: list, truth: np.ndarray | None = None) -> None:
        """Predict with ``command`` (or the input sensor's readings), update with a ``Measurement`` of each
        ``(sensor, z, sample_time_s)`` of ``readings`` that arrived in control step ``k`` (ending at ``t_s``),
        record step ``k``; a filter that ``ReadsTruth`` is first given ``truth``, the true state at ``t_s``."""
        if self.failure is not None:
            return
        f = self.filter
        t0 = time.perf_counter()
        try:
            # A diverging filter overflows: its status says so (filter_status); numpy's warnings would be noise.
            with np.errstate(all="ignore"):
                if self.wants_truth:
                    f.truth = truth
                u, fused, late = self._inputs(k, t_s, command, readings)
                self._advance(f, u, fused, k)
                if self._history is not None:
                    self._history.append((k, copy.deepcopy(f), u, fused))
                    if late:
                        f = self.filter = self._fuse_late(late)
                t1 = time.perf_counter()
                x, P = f.x, f.P
                problem = layout_problem(x, P, len(self.state_names))
                if problem is not None:
                    raise ValueError(problem)
                self.x[k], self.P[k] = x, P
                if self.ess is not None:
                    self.ess[k] = f.ess
        except BaseException as err:
            # A numerical breakdown (a covariance no longer positive definite) or a fault in a user's filter, even
            # a SystemExit or a KeyboardInterrupt of its own, ends this filter, not the trial: it is "lost" with the
            # error in its status detail, NaN after. Only the user's Ctrl-C or SIGTERM stops the command.
            if interrupts.by_user(err):
                raise
            self.error = _raised(err, t_s)
            self._stop(f"it raised {self.error}", t_s)
            return
        self.step_time_s[k] = t1 - t0
        self._last = k

    def _inputs(self, k: int, t_s: float, command: np.ndarray, readings: list) -> tuple[np.ndarray, list, list]:
        """What step ``k`` (ending at ``t_s``) fuses: the prediction's input, the ``(sensor, Measurement)`` of the
        readings taken in the step (``_current``) and the ``(step, (sensor, Measurement))`` of those taken before."""
        if self._commands is not None:  # kept only for a sensor whose readings are carried
            self._commands.append((t_s - self.dt_s, np.array(command[:2], dtype=float)))
        current, late = {}, []
        for sensor, z, sample_s in readings:
            if sensor == self.input_sensor:
                continue
            target = k if sample_s > t_s - self.dt_s * (1 + 1e-9) else self._step_of(sample_s)
            if target == k:
                current.setdefault(sensor, []).append((z, sample_s))
            else:
                late.append((target, (sensor, Measurement(sample_s, self._rows(sensor, z), self.models[sensor]))))
        u = self._prediction_input(command, readings, t_s)
        if self._history is not None:
            u = np.array(u, dtype=float)  # kept for going back: a controller may hand the same array every step
        fused = [reading for sensor, taken in current.items() for reading in self._current(sensor, taken, t_s)]
        return u, fused, late

    def _rows(self, sensor: str, z: np.ndarray) -> np.ndarray:
        rows = self.rows.get(sensor)
        return z if rows is None else z[rows]

    def _current(self, sensor: str, taken: list, end_s: float) -> list:
        """``(sensor, Measurement)`` of the ``(z, sample_time_s)`` of one sensor taken in the step ending at
        ``end_s``: each reading of a sensor that can say what it would read there first is (``at_step_end``, the
        IMU); several readings of one measurement model are then one, their mean with ``R / n`` (the
        same posterior as fusing them one after another for a linear one, to first order for another, at the cost
        of one update), except for a model that reads the past (``age_s``), which is given the newest alone, with
        its age (the class docstring says why)."""
        carrier, model = self.carriers.get(sensor), self.models[sensor]
        if carrier is not None:
            if _has_field(model, "age_s"):  # the newest reading, with its age
                newest = max(taken, key=lambda reading: reading[1])
                age = round(carrier.seen_age_s(newest[1], end_s), 9)
                if (sensor, "age", age) not in self._means:  # one model per age, kept, as per count below
                    self._means[sensor, "age", age] = dataclasses.replace(model, age_s=age)
                z = self._carried(carrier, [newest], end_s)[0]
                return [(sensor, Measurement(end_s, self._rows(sensor, z), self._means[sensor, "age", age]))]
            taken = [(z, end_s) for z in self._carried(carrier, taken, end_s)]
        if len(taken) == 1 or not _has_field(model, "R"):
            return [(sensor, Measurement(t, self._rows(sensor, z), model)) for z, t in taken]
        n = len(taken)
        if (sensor, n) not in self._means:  # one model per count, kept: filters embed a model once
            self._means[sensor, n] = dataclasses.replace(model, R=np.asarray(model.R) / n)
        readings = [self._rows(sensor, z) for z, _ in taken]
        z = sum(readings[1:], readings[0]) / n
        return [(sensor, Measurement(sum(t for _, t in taken) / n, z, self._means[sensor, n]))]

    def _carried(self, carrier, taken: list, end_s: float) -> np.ndarray:
        """The ``(z, sample_time_s)`` readings ``taken`` as seen at ``end_s`` (``carrier.at_step_end``), (k, m)."""
        return carrier.at_step_end(np.array([z for z, _ in taken]), np.array([t for _, t in taken]), end_s,
                                   list(self._commands), self._vehicle, self._physics_step_s)

    def _step_of(self, time_s: float) -> int:
        """The control step at whose end a reading of ``time_s`` is fused: the first ending at or after it."""
        return max(int(math.ceil(time_s / self.dt_s - 1e-9)) - 1, 0)

    def _prediction_input(self, command: np.ndarray, readings: list, end_s: float) -> np.ndarray:
        """The command, or the mean of the input sensor's readings in the step, followed, for a sensor that can be
        ``at_step_end``, by the mean pitch rate carried to the step's end (``StrapdownModel``'s ``omega_end``)."""
        if self.input_sensor is None:
            return command
        own = [(z, t) for sensor, z, t in readings if sensor == self.input_sensor]
        if own:
            mean = np.mean([z for z, _ in own], axis=0)
            carrier = self._input_carrier
            if carrier is not None:
                mean = np.append(mean, np.mean(self._carried(carrier, own, end_s)[:, 2]))
            self._input = mean
        if self._input is None:
            raise ValueError(f"no {self.input_sensor} reading yet to predict with")
        return self._input

    def _advance(self, f, u: np.ndarray, readings: list, k: int, *, recorded=None) -> None:
        """One step of ``f``: predict with ``u``, then an update with each ``(sensor, measurement)``; records the
        innovations (NIS per sensor) of the updates in ``recorded`` (default all) as step ``k``'s."""
        f.predict(u)
        for sensor, m in readings:
            f.update(m)
            if recorded is None or any(m is r for r in recorded):
                self._record_update(f, sensor, k)

    def _record_update(self, f, sensor: str, k: int) -> None:
        y, S = self.innovations[sensor]
        y[k], S[k] = f.y, f.S

    def _fuse_late(self, late: list):
        """The filter after fusing the ``late`` ``(step, (sensor, measurement))`` at their own steps and predicting forward
        again over the stored steps to the last; the history then holds the filter of each step with them."""
        history = self._history
        first_step = history[0][0]
        for target, (sensor, m) in late:
            if target <= first_step:
                raise ValueError(f"a {m.model.name} reading of t = {m.time_s:.3f} s arrived later than the "
                                 f"{len(history) - 1} steps kept for delayed readings")
            history[target - first_step][3].append((sensor, m))
        start = min(target for target, _ in late) - first_step
        f = copy.deepcopy(history[start - 1][1])
        now = history[-1][0]
        late_ones = [m for _, (_, m) in late]  # their NIS is this step's: when they were fused
        for i in range(start, len(history)):
            k, _, u, fused = history[i]
            self._advance(f, u, fused, now, recorded=None if k == now else late_ones)
            history[i] = (k, copy.deepcopy(f), u, fused)
        return f

    def record(self) -> "FilterRecord":
        f, v, e = self.filter, self.vehicle_index, self.estimated
        particles = isinstance(f, ReportsParticles)
        if len(e) == len(STATE_NAMES):
            # C order, as the scores' sums over time round by memory layout
            x, P = np.ascontiguousarray(self.x[:, v]), np.ascontiguousarray(self.P[:, v[:, None], v])
        else:  # the vehicle states it does not estimate stay NaN
            n, k = len(self.x), len(STATE_NAMES)
            x, P = np.full((n, k), np.nan), np.full((n, k, k), np.nan)
            x[:, e], P[:, e[:, None], e] = self.x[:, v], self.P[:, v[:, None], v]
        return FilterRecord(name=self.name, x=x, P=P, y=self.y, S=self.S,
                            step_time_s=self.step_time_s,
                            n_degenerate_updates=int(f.n_degenerate_updates) if particles else 0,
                            n_underflow_updates=int(f.n_underflow_updates) if particles else 0,
                            ess=self.ess, error=self.error, failure=self.failure, state_names=self.state_names,
                            estimated=e,
                            x_all=self.x,
                            std_all=np.sqrt(np.abs(np.diagonal(self.P, axis1=1, axis2=2))),
                            nis_by_sensor={s: (_nis(y, S), y.shape[1]) for s, (y, S) in self.innovations.items()})


def _raised(err: BaseException, t_s: float | None = None) -> str:
    """One line naming what a filter raised (and when): ``RuntimeError at t = 0.50 s: its message`` for an
    ``Exception``, ``SystemExit(0) at t = 0.01 s`` for the others (whose arguments are what they carry)."""
    when = "" if t_s is None else f" at t = {t_s:.2f} s"
    try:  # a plug-in's exception whose own __str__ raises still gets its line
        message = str(err)
    except Exception:
        message = "(its message cannot be shown)"
    if isinstance(err, Exception):
        text = f"{type(err).__name__}{when}: {message}" if message else f"{type(err).__name__}{when}"
    else:
        text = f"{err!r}{when}"
    return text.splitlines()[0][:300] if text else type(err).__name__


def _has_field(model, name: str) -> bool:
    """Whether a measurement model is a dataclass with the field ``name`` (so that a copy can carry another value:
    ``R / n``, a reading's ``age_s``)."""
    return dataclasses.is_dataclass(model) and any(f.name == name for f in dataclasses.fields(model))


def gust_record(config: ScenarioConfig, seed: int, n_steps: int) -> np.ndarray | None:
    """The gusts ``[u_g, w_g]`` (m/s, w_g positive down) at every physics step of an ``n_steps``-step flight in the
    wind of ``seed`` (``(n_steps * substeps + 1, 2)``), the same for every vehicle of that seed whenever it lands;
    None in calm air."""
    w = config.wind
    if w.model == "none" and w.mean_wind_mps == 0.0:
        return None
    return gust_model(w).generate(n_steps * config.timing.substeps + 1, config.timing.physics_step_s,
                                  stream(seed, "wind"))


class _Flight:
    """One vehicle through one flight, the world and sensor moments of the loop: its MuJoCo world, the wind's
    force hook, its sensors' channels (each with its own random streams) and the truth flown so far.

    ``fly`` flies one; ``fly_population`` flies several side by side, each exactly as it would fly alone."""

    def __init__(self, config: ScenarioConfig, seed: int, n: int, world: TruthWorld, sensors: list,
                 gust: np.ndarray | None, wind_xz: np.ndarray | None, hook: WindForce | None):
        timing = config.timing
        self.world, self.gust, self.wind_xz, self.hook = world, gust, wind_xz, hook
        self.substeps, self.h, self.dt = world.substeps, timing.physics_step_s, timing.control_step_s
        self.channels = [_SensorChannel(s, seed, n, self.substeps, self.dt, self.h) for s in sensors]
        # physics steps inside a control step at which some sensor samples (the ends of control steps are read after)
        self.inner = sorted({j for c in self.channels for j in c.steps if j % self.substeps})
        self.next_inner = 0
        self.states = np.empty((n + 1, 6))
        self.commands = np.empty((n, 2))
        self.states[0] = world.state()
        self.status, self.event_time_s, self.detail = ExitStatus.COMPLETE, None, ""
        self.n = n  # control steps flown, once the flight has ended

    def sample(self, j: int, x: np.ndarray | None = None) -> None:
        """Every sensor that samples at physics step j reads the world now."""
        due = [c for c in self.channels if c.next_step == j]
        if not due:
            return
        world, wind_xz, substeps = self.world, self.wind_xz, self.substeps
        if x is None:
            x = world.state()
        imu = None
        if any(c.needs_imu for c in due):  # the interval's mean (an averaging IMU) or the instant's value
            imu = world.imu_mean() if world.averaging_imu else world.imu()
        air = (0.0, 0.0)
        if any(c.needs_air for c in due):
            vx, vz = world.world_velocity()
            air = (vx - wind_xz[j, 0], vz - wind_xz[j, 1]) if wind_xz is not None else (vx, vz)
        now = Sample(j * self.h if j % substeps else (j // substeps) * self.dt, x, air, imu)
        for c in due:
            c.take(now)

    def step(self, k: int, u: np.ndarray) -> ExitStatus:
        """The world and sensor moments of control step ``k`` under command ``u``; the truth's status after it
        (a status other than complete ends the flight here)."""
        self.commands[k] = u
        end = (k + 1) * self.substeps
        inner, first = self.inner, self.next_inner
        while self.next_inner < len(inner) and inner[self.next_inner] < end:
            self.next_inner += 1
        # world: physics substeps under the wind's force, stopping where a sensor samples
        self.world.step(u, self.hook, stops=inner[first:self.next_inner], at=self.sample)
        self.states[k + 1] = x = self.world.state()
        self.status, self.event_time_s, self.detail = _truth_check(self.world, self.states[k], x, k * self.dt,
                                                                   self.dt)
        self.sample(end, x)  # sensors: those that sample at the end of this step
        if self.status is not ExitStatus.COMPLETE:
            self.n = k + 1
        return self.status

    def abort(self, k: int, detail: str) -> ExitStatus:
        """End the flight after control step ``k``: its controller has no usable estimate (``ExitStatus.ABORTED``)."""
        self.status, self.event_time_s, self.detail = ExitStatus.ABORTED, (k + 1) * self.dt, detail
        self.n = k + 1
        return self.status

    def arrivals(self, k: int) -> list:
        """The readings ``(name, z, sample_time_s)`` delivered after control step ``k``, oldest first (one
        instant's in the order of the sensors)."""
        now = [r for c in self.channels for r in c.arrivals(k)]
        if len(now) > 1:
            now.sort(key=lambda r: r[2])
        return now

    def result(self) -> tuple[TruthRecord, dict[str, SensorRecord]]:
        n, substeps = self.n, self.substeps
        time_s = np.arange(n + 1) * self.dt
        if self.hook is not None:
            force = self.hook.force_xz[: n * substeps].reshape(n, substeps, 2).mean(axis=1)
            gust_at_steps = self.gust[::substeps][: n + 1]
        else:
            force, gust_at_steps = np.zeros((n, 2)), np.zeros((n + 1, 2))
        truth = TruthRecord(time_s=time_s, state=self.states[: n + 1], command=self.commands[:n], status=self.status,
                            gust=gust_at_steps, wind_force=force, event_time_s=self.event_time_s,
                            status_detail=self.detail)
        return truth, {c.sensor.name: c.record() for c in self.channels}


def _world(config: ScenarioConfig, sensors: list, model=None) -> TruthWorld:
    """A vehicle's MuJoCo world for a flight with ``sensors``, at the configured initial state (``model``: the
    compiled model of another vehicle of the population to share)."""
    world = TruthWorld(config.vehicle, config.timing, imu=any(getattr(s, "needs_imu", False) for s in sensors),
                       model=model)
    world.averaging_imu = any(getattr(s, "needs_imu", False) and getattr(s, "averaging", False) for s in sensors)
    world.reset(config.initial_state.as_array())
    return world


def _wind(config: ScenarioConfig, seed: int, n: int, world: TruthWorld):
    """``(gust, wind_xz, hook)`` of a flight in the wind of ``seed``: the gusts (``gust_record``), the world-frame
    wind at each physics step and the drag hook on ``world``; all None in calm air."""
    gust = gust_record(config, seed, n)
    if gust is None:  # calm air: no hook, MuJoCo steps a control step at a time
        return None, None, None
    w = config.wind
    wind_xz = gust_to_world_wind(gust, mean_wind_x_mps=w.mean_wind_mps)  # world [x, z] at each physics step
    hook = WindForce(world, wind_xz, air_density_kgpm3=w.air_density_kgpm3, cda_x_m2=w.cda_x_m2,
                     cda_z_m2=w.cda_z_m2, cop_offset_m=w.cop_offset_m)
    return gust, wind_xz, hook


def fly(config: ScenarioConfig, controller, *, seed: int = 0, duration_s: float | None = None,
        estimator: EstimatorRun | None = None, progress: Progress | None = None,
        stage: str = "truth") -> tuple[TruthRecord, dict[str, SensorRecord]]:
    """The loop for one vehicle: world -> sensors -> estimator (if any) -> controller, every control step, from the
    configured initial state in the wind of ``seed``; stops early when the truth crashes or breaks down.

    Every sensor samples at its own physics steps (``quadsim.world.sensors``), those inside a control step as the
    world reaches them; a reading is delivered to the estimator after the first control step whose end is at or
    after its sample time plus the sensor's latency, as ``(name, z, sample_time_s)``, the oldest first. Returns the
    truth and each sensor's delivered readings (``SensorRecord``)."""
    timing = config.timing
    n = timing.n_control_steps(duration_s)
    dt = timing.control_step_s
    sensors = sensors_of(config)
    world = _world(config, sensors)
    flight = _Flight(config, seed, n, world, sensors, *_wind(config, seed, n, world))
    estimate = None
    if hasattr(controller, "reset"):  # a controller with state of its own starts every flight afresh
        controller.reset()
    # closed loop, whether the controller has an estimate to fly on (an open-loop controller reads none)
    unusable = None if getattr(controller, "open_loop", False) else getattr(estimator, "unusable", None)
    for k in range(n):
        u = controller.command(k * dt, estimate)  # controller: the command of this step
        status = flight.step(k, u)  # world and sensors
        now = flight.arrivals(k)
        if estimator is not None:  # estimator: predict with the applied command, update with what arrived
            estimator.step(k, (k + 1) * dt, u, now, truth=flight.states[k + 1])
            estimate = estimator.estimate
            # the estimate the next step is flown on (none after the last step; a truth that ended keeps its status)
            why = (unusable(estimate, (k + 1) * dt) if unusable is not None and status is ExitStatus.COMPLETE
                   and k + 1 < n else None)
            if why is not None:  # nothing to fly on: the flight ends here, and says why
                status = flight.abort(k, f"the controller had no usable estimate: {why}")
            elif hasattr(controller, "disturbance_accel"):  # a controller that can feed the air's push forward
                controller.disturbance_accel = estimator.disturbance_accel
        if progress is not None and ((k + 1) % 500 == 0 or k + 1 == n):
            progress(stage, k + 1, n)
        if status is not ExitStatus.COMPLETE:
            break
    return flight.result()


def fly_population(config: ScenarioConfig, controllers: list, *, seed: int = 0, duration_s: float | None = None,
                   estimators=None, progress: Progress | None = None,
                   stage: str = "truth") -> list[tuple[TruthRecord, dict[str, SensorRecord]]]:
    """The loop for a population of vehicles side by side, one per controller: one compiled ``MjModel``, an
    ``MjData`` each, the same gusts and each its own copy of the sensors' random streams, so that vehicle i flies
    as ``fly`` would fly it alone with the same estimator.

    Every control step each vehicle still flying takes its controller, world and sensor moments (``fly``'s), then
    ``estimators.step(k, t_s, commands (V, 2), readings, truths (V, 6), flying)`` takes the estimator moment of all
    of them at once: ``readings[i]`` the ``(name, z, sample_time_s)`` delivered to vehicle i, ``flying`` the
    vehicles still flying (the other rows are to be ignored). ``estimators.estimates()`` gives one
    ``[p_n, h, u, w, theta, q]`` (or None) per vehicle for its controller, and ``estimators.disturbance_accels()``,
    if it has one, the controllers' feed-forward (else they get None, as from a filter without one). A vehicle that
    crashes or breaks down stops there; the others fly on. Returns ``fly``'s result per vehicle."""
    timing = config.timing
    n = timing.n_control_steps(duration_s)
    dt = timing.control_step_s
    n_v = len(controllers)
    sensors = [sensors_of(config) for _ in controllers]  # each vehicle its own sensor objects, as each fly builds
    first = _world(config, sensors[0])
    worlds = [first] + [_world(config, own, first.model) for own in sensors[1:]]
    gust, wind_xz, hook = _wind(config, seed, n, first)
    flights = []
    for i, world in enumerate(worlds):
        own = hook
        if hook is not None and i:  # the siblings share the wind and the model's indices, each its own force
            own = copy.copy(hook)
            own.force_xz = np.zeros_like(hook.force_xz)
        flights.append(_Flight(config, seed, n, world, sensors[i], gust, wind_xz, own))
    estimates, accels = [None] * n_v, [None] * n_v
    for controller in controllers:
        if hasattr(controller, "reset"):
            controller.reset()
    flying = list(range(n_v))
    for k in range(n):
        # fresh each step: an estimator may keep a step's command (EstimatorRun's history for late readings)
        commands, truths = np.zeros((n_v, 2)), np.zeros((n_v, 6))
        readings = [[] for _ in controllers]
        ended = []
        for i in flying:
            flight = flights[i]
            u = controllers[i].command(k * dt, estimates[i])  # controller: the command of this step
            if flight.step(k, u) is not ExitStatus.COMPLETE:
                ended.append(i)
            readings[i] = flight.arrivals(k)
            commands[i], truths[i] = flight.commands[k], flight.states[k + 1]
        if estimators is not None:
            estimators.step(k, (k + 1) * dt, commands, readings, truths, flying)
            estimates = estimators.estimates()
            accels = estimators.disturbance_accels() if hasattr(estimators, "disturbance_accels") else accels
            for i in flying:
                if hasattr(controllers[i], "disturbance_accel"):  # as fly hands it over after every estimator moment
                    controllers[i].disturbance_accel = accels[i]
        if progress is not None and ((k + 1) % 500 == 0 or k + 1 == n):
            progress(stage, k + 1, n)
        if ended:
            flying = [i for i in flying if i not in ended]
            if not flying:
                break
    return [flight.result() for flight in flights]


def simulate_truth(config: ScenarioConfig, *, seed: int = 0, duration_s: float | None = None,
                   command: CommandFn | None = None, progress: Callable[[int, int], None] | None = None) -> TruthRecord:
    """The truth alone: MuJoCo for ``duration_s`` (default: the config's) under ``command(t_s, k)`` (default the
    open-loop hover), in the configured wind drawn from ``seed``'s wind stream."""
    controller = (CONTROLLERS["open_loop"](config) if command is None
                  else Schedule(command, config.timing.control_step_s))
    truth, _ = fly(config, controller, seed=seed, duration_s=duration_s,
                   progress=None if progress is None else lambda stage, k, n: progress(k, n))
    return truth


def replay(run: EstimatorRun, truth: TruthRecord, sensors: dict[str, SensorRecord],
           progress: Progress | None = None) -> None:
    """The estimator moment of the loop alone, over the commands and readings of a flown truth (open loop)."""
    n = truth.n_steps
    arrivals: list[list] = [[] for _ in range(n)]
    for name, rec in sensors.items():
        for k, z, t in zip(rec.step.tolist(), rec.z, rec.time_s.tolist()):
            arrivals[k].append((name, z, t))
    for now in arrivals:
        if len(now) > 1:
            now.sort(key=lambda r: r[2])  # as fly delivers them: oldest first
    dt = truth.time_s[1] - truth.time_s[0] if n else 0.0
    for k in range(n):
        run.step(k, (k + 1) * dt, truth.command[k], arrivals[k], truth=truth.state[k + 1])
        if progress is not None and ((k + 1) % 500 == 0 or k + 1 == n):
            progress(run.name, k + 1, n)


def check_filter(name: str, params: FilterParams, config: ScenarioConfig) -> None:
    """Build filter ``name`` with ``params`` in ``config`` as a trial builds it, and check what the loop reads of it
    (``EstimatorRun``, ``quadsim.filters.check_built``): a ConfigError naming it, for a command to refuse it before
    any work rather than in every trial."""
    EstimatorRun(name, resolve(name), params, config, 0, 1)


def run_filter(name: str, params: FilterParams, config: ScenarioConfig, truth: TruthRecord,
               measurement: np.ndarray, *, seed: int) -> "FilterRecord":
    """One filter replayed over a truth's commands and the position readings ``measurement`` (n, 2)."""
    run = EstimatorRun(name, resolve(name), params, config, seed, truth.n_steps)
    steps = np.arange(truth.n_steps)
    replay(run, truth, {"position": SensorRecord("position", steps, truth.time_s[1:], measurement)})
    return run.record()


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


def _truth_check(world: TruthWorld, before: np.ndarray, after: np.ndarray, t_s: float, dt_s: float):
    """Status after the control step from ``t_s`` (state ``before``) to ``t_s + dt_s`` (``after``)."""
    warnings = world.warnings()
    if warnings:
        counts = ", ".join(f"{name} x{count}" for name, count in warnings.items())
        return (ExitStatus.UNSTABLE, t_s + dt_s,
                f"MuJoCo reported an unstable simulation ({counts}) by t = {t_s + dt_s:.3f} s")
    if not np.isfinite(after).all():
        return ExitStatus.NONFINITE, t_s + dt_s, f"the truth state is not finite at t = {t_s + dt_s:.3f} s"
    if after[1] <= 0.0:
        # touchdown between the two states, linearly interpolated on h
        t_hit = t_s + dt_s * before[1] / (before[1] - after[1]) if before[1] > 0 else t_s
        return (ExitStatus.CRASHED, t_hit,
                f"the vehicle reached the ground (h = 0) at t = {t_hit:.2f} s, descending at "
                f"{after[3] * math.cos(after[4]) - after[2] * math.sin(after[4]):.1f} m/s")  # -h' = w cos - u sin
    return ExitStatus.COMPLETE, None, ""


# --- results ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FilterRecord:
    """One filter's run over a trial, time-major at ``truth.time_s[1:]`` (after each control step).

    ``x``, ``P`` are its estimate of the vehicle's ``[p_n, h, u, w, theta, q]`` (the states its layout names so);
    ``x_all`` (n, n_x) and ``std_all`` hold every state of its own layout ``state_names``, extra states included.
    """

    name: str
    x: np.ndarray  # (n, 6) posterior estimate
    P: np.ndarray  # (n, 6, 6) posterior covariance
    y: np.ndarray  # (n, 2) innovation of the position update (NaN at steps without one)
    S: np.ndarray  # (n, 2, 2) its covariance
    step_time_s: np.ndarray  # (n,) wall time of predict + update
    n_degenerate_updates: int = 0  # PF updates in which no particle could explain the measurement (prior kept)
    n_underflow_updates: int = 0  # PF updates with every particle beyond ~37 sigma of the measurement (lost track)
    ess: np.ndarray | None = None  # (n,) a particle filter's effective sample size after each update
    error: str | None = None  # what the filter raised, if it broke down (its later estimates are NaN)
    #: (why, t_s) the trial stopped the filter: "it raised ...", or closed loop "non-finite estimate at t = ... s"
    failure: tuple[str, float] | None = None
    state_names: tuple[str, ...] = STATE_NAMES
    estimated: np.ndarray = field(default_factory=lambda: np.arange(len(STATE_NAMES)))  # vehicle states it has
    x_all: np.ndarray | None = None  # (n, n_x)
    std_all: np.ndarray | None = None  # (n, n_x)
    #: per sensor it fused: (NIS of its last update in each step (n,), NaN where none; the reading's size m)
    nis_by_sensor: dict[str, tuple[np.ndarray, int]] = field(default_factory=dict)

    @property
    def extra_states(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """States beyond the vehicle's: name -> (estimate (n,), std (n,))."""
        if self.x_all is None:
            return {}
        return {s: (self.x_all[:, i], self.std_all[:, i]) for i, s in enumerate(self.state_names)
                if s not in STATE_NAMES}


@dataclass(frozen=True)
class TrialResult:
    """Truth, measurements and every filter's estimate of one (scenario, seed).

    Open loop, one truth serves every filter; closed loop, ``truths[name]`` is the vehicle ``name`` flew and
    ``flight_sensors[name]`` its sensors' readings (and ``truth``, ``measurement`` are those of the first filter's
    flight)."""

    config: ScenarioConfig
    seed: int
    truth: TruthRecord
    measurement: np.ndarray  # (n, 2) [p_n, h] at truth.time_s[1:]
    filters: dict[str, FilterRecord]
    scores: dict[str, FilterScore]
    statuses: dict[str, tuple[FilterStatus, str, float | None]] = field(default_factory=dict)
    sensors: dict[str, SensorRecord] = field(default_factory=dict)
    truths: dict[str, TruthRecord] = field(default_factory=dict)
    open_loop: bool = True
    flights: dict[str, dict] = field(default_factory=dict)  # closed loop: each filter's ``flight_score``
    reference_paths: dict[str, np.ndarray] = field(default_factory=dict)  # closed loop: (n + 1, 2) per flight
    flight_sensors: dict[str, dict[str, SensorRecord]] = field(default_factory=dict)  # closed loop: per flight

    @property
    def measurement_rmse(self) -> np.ndarray:
        """(2,) RMSE of the raw measurements against the true position, m (over the steps that have one)."""
        truth = self.truth.state[1:len(self.measurement) + 1, :2]
        has = ~np.isnan(self.measurement).any(axis=1)
        return rmse(self.measurement, truth) if has.all() else rmse(self.measurement[has], truth[has])

    def truth_of(self, name: str) -> TruthRecord:
        return self.truths.get(name, self.truth)


def flight_score(truth: TruthRecord, controller, config: ScenarioConfig, path: np.ndarray | None = None) -> dict:
    """How a closed-loop flight went: the truth's position against the controller's reference (RMS per axis, the
    95th percentile and the largest of the distance, m), the control effort (RMS of F - m g, N, and of tau, N m),
    the fraction of steps at which the rotors saturated, and the pitch range flown (rad). ``path`` (n + 1, 2) is the
    reference's position at the truth's times (None: no reference)."""
    out = {"saturation_fraction": getattr(controller, "saturation_fraction", None),
           "pitch_min_rad": float(truth.state[:, 4].min()), "pitch_max_rad": float(truth.state[:, 4].max()),
           "effort_thrust_rms_n": float(np.sqrt(np.mean((truth.command[:, 0]
                                                         - config.vehicle.mass_kg * config.vehicle.gravity_mps2) ** 2))),
           "effort_torque_rms_nm": float(np.sqrt(np.mean(truth.command[:, 1] ** 2)))}
    if path is not None and truth.n_steps:
        error = truth.state[1:, :2] - path[1:]
        distance = np.hypot(error[:, 0], error[:, 1])
        out |= {"tracking_rmse": {"p_n": float(np.sqrt(np.mean(error[:, 0] ** 2))),
                                  "h": float(np.sqrt(np.mean(error[:, 1] ** 2)))},
                "tracking_rmse_position": float(np.sqrt(np.mean(distance**2))),
                "tracking_p95": float(np.percentile(distance, 95)), "tracking_max": float(distance.max())}
    return out


def run_trial(config: ScenarioConfig, *, seed: int = 0, duration_s: float | None = None,
              filters: dict[str, FilterParams] | None = None, controller=None,
              progress: Progress | None = None) -> TrialResult:
    """Every filter of ``filters`` (name -> params; a name is registered or ``module:attribute``) through the loop.

    ``controller``: None for the scenario's own (its ``control:`` section; without one the paper's open-loop
    hover), a registered name (``quadsim.registry.CONTROLLERS``, built with the section's gains and reference), a
    factory ``make(config)``, or a controller. A fresh controller is built for every flight (a given controller is
    ``reset()``), so that no controller state passes from one filter's vehicle to the next. Open loop: one truth,
    every filter replayed over it. Closed loop: each filter flies its own vehicle on its own estimate."""
    filters = filters or {}
    if controller is None or isinstance(controller, str):
        def make(config, name=controller):
            return build_controller(config, name)
    elif hasattr(controller, "command"):
        make = lambda config, given=controller: given  # noqa: E731  (fly() resets it at each flight)
    else:
        make = controller
    controller = make(config)
    n = config.timing.n_control_steps(duration_s)
    entries = {name: resolve(name) for name in filters}
    runs = {name: EstimatorRun(name, entries[name], params, config, seed, n) for name, params in filters.items()}
    truths, sensor_records, flights, paths = {}, {}, {}, {}
    if controller.open_loop:
        truth, sensors = fly(config, controller, seed=seed, duration_s=duration_s, progress=progress)
        for run in runs.values():
            replay(run, truth, sensors, progress)
    else:
        for name, run in runs.items():
            flyer = make(config)
            truths[name], sensor_records[name] = fly(config, flyer, seed=seed, duration_s=duration_s,
                                                     estimator=run, progress=progress, stage=name)
            reference = getattr(flyer, "reference", None)
            if reference is not None:  # the path it was asked to fly, at the truth's times
                paths[name] = np.array([reference.at(float(t)).position for t in truths[name].time_s])
            flights[name] = flight_score(truths[name], flyer, config, paths.get(name))
        if not runs:
            truths["none"], sensor_records["none"] = fly(config, make(config), seed=seed, duration_s=duration_s,
                                                         progress=progress)
        first = next(iter(truths))
        truth, sensors = truths[first], sensor_records[first]
    records, scores, statuses = {}, {}, {}
    fix = config.sensors.position_fix
    for name, run in runs.items():
        own_truth = truths.get(name, truth)
        k = own_truth.n_steps
        record = run.record()
        record = dataclasses.replace(record, **{f: getattr(record, f)[:k] for f in ("x", "P", "y", "S", "step_time_s")},
                                     ess=None if record.ess is None else record.ess[:k],
                                     x_all=record.x_all[:k], std_all=record.std_all[:k],
                                     nis_by_sensor={s: (v[:k], m) for s, (v, m) in record.nis_by_sensor.items()})
        records[name] = record
        z = fix_per_step(sensor_records.get(name, sensors)[fix], own_truth.n_steps, config.timing.control_step_s)
        with np.errstate(all="ignore"):
            scores[name] = score(record.x, record.P, record.y, record.S, own_truth.state[1:], z[:k],
                                 record.step_time_s, estimated=record.estimated)
            e = record.estimated
            statuses[name] = filter_status((record.x - own_truth.state[1:])[:, e], record.P[:, e[:, None], e],
                                           position_std_m=fix_std_m(config),
                                           dt_s=config.timing.control_step_s, ess=record.ess)
        if record.failure is not None:
            statuses[name] = FilterStatus.LOST, *record.failure
    measurement = fix_per_step(sensors[fix], truth.n_steps, config.timing.control_step_s)
    return TrialResult(config=config, seed=seed, truth=truth, measurement=measurement, filters=records,
                       scores=scores, statuses=statuses, sensors=sensors, truths=truths,
                       open_loop=controller.open_loop, flights=flights, reference_paths=paths,
                       flight_sensors={name: sensor_records[name] for name in runs} if not controller.open_loop else {})
