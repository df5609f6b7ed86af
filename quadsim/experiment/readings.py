"""What one filter makes of one flight's readings, and what it says after every control step (``FilterBook``): the
bookkeeping of the estimator moment that the single filter (``EstimatorRun``) and a population of them over the
flights of several seeds (``quadsim.experiment.batched_run``) share. The filter's own stepping (predict, the updates,
going back for a late reading) is theirs."""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from estimators import FilterParams, Measurement
from estimators.capabilities import ModelsItsSensors, PredictsWithSensor, ReadsTruth, ReportsParticles
from estimators.model import STATE_NAMES
from quadsim.config import ConfigError, ScenarioConfig
from quadsim.experiment.metrics import normalised_squared
from quadsim.experiment.records import FilterRecord
from quadsim.filters import model_params
from quadsim.world.sensors import CarriedToStepEnd, sensors_of


def _nis(y: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``y^T S^-1 y`` per step ``(n,)`` of innovations ``y`` ``(n, m)``, NaN at the steps without an update."""
    nis = np.full(len(y), np.nan)
    updated = np.isfinite(y).all(axis=1)
    with np.errstate(all="ignore"):
        nis[updated] = normalised_squared(y[updated], S[updated])
    return nis


class FilterBook:
    """One filter's bookkeeping over one flight: how it sees each sensor (``models``), what each control step's
    readings become for it (``_inputs``: the prediction's input, the readings of the step, those that arrived late),
    and what it said after each step (x, P, the innovations of each sensor, the step times, why it stopped).

    ``f`` is the filter (or the population of it, whose members share its capabilities and sensor models);
    ``state_names`` its layout, checked by whoever built it; ``like``: the book of another flight of the same
    filter, whose sensor models (and the models it makes of means and ages) this one shares.

    Readings are fused at the end of the control step in which their sample time falls: a reading delivered late
    (a fix with latency, sampled steps ago) is fused where it belongs, by going back to the filter as it was after
    that step, updating it there and predicting forward again over the stored commands and readings (the filter's
    state is kept after every step, only when a sensor has latency). The estimates recorded at the steps in between
    stay what the filter said then: a real vehicle flew on them.

    A reading taken inside the step describes an earlier instant than the step's end, where the filter stands. For
    most sensors the difference is below their noise; the gyro's is not (a cascade turns the pitch rate by more
    than its noise within one step), so the readings of a sensor that can say what it would read there
    (a ``CarriedToStepEnd``: ``ImuSensor.at_step_end``) are first carried to the step's end under the commanded torques,
    the thrust's part taken off the specific force. Several readings of one sensor in a step are
    fused as one, their mean with ``R / n``: for a linear measurement the posterior of fusing them one after
    another, at the cost of one update. A filter's model of such a sensor that reads the past (an ``age_s``
    field: the wind filters' accelerometer, whose error is the gusts' change since the reading) is given the step's
    newest reading instead, with its age (``seen_age_s``): the older readings' errors are that same change, only
    longer, so fusing them as independent would overstate what they tell (the filter turns over-confident). A model
    whose ``h`` depends on the thrust the reading saw (``needs_thrust``: the wind filters' accelerometer with rotor
    drag or inflow) is given it too, as ``thrust_n``: the commanded thrust that ``at_step_end`` took off; one that
    needs the torque (``needs_torque``: with a motor lag) the step's commanded torque, as ``torque_n``.

    A filter with ``input_sensor = "imu"`` (the strapdown filters) predicts with the mean of that sensor's
    readings in the step instead of the command, followed by their pitch rate carried to the step's end (its
    ``omega_end``), and does not fuse them as measurements; every other filter fuses each sensor's readings
    through that sensor's measurement model."""

    def __init__(self, name: str, f, params: FilterParams, config: ScenarioConfig, n_steps: int,
                 state_names: tuple[str, ...], *, sensors: list | None = None, like: FilterBook | None = None):
        self.name, self.state_names = name, state_names
        sensors = sensors_of(config) if sensors is None else sensors  # (tests hand in sensors of their own)
        # How this filter sees each sensor: its own model of the sensor where it has one (``measurement_model_for``:
        # the wind filters' accelerometer), else the sensor's, the position fix with the filter's own (tunable) R,
        # any other sensor with its true noise.
        own = f.measurement_model_for if isinstance(f, ModelsItsSensors) else None
        if like is not None:  # another flight's book of this filter: its models, so that readings group by model
            self.models, self.rows = like.models, like.rows
        else:
            self.models = {}
            #: the components of a sensor's reading that its measurement model explains (the IMU's: the gyro), if
            #: not all
            self.rows = {}
            for s in sensors:
                mine = own(tuple(s.fields), s.R) if own is not None else None
                self.models[s.name] = mine or s.measurement_model(params.R if s.name == "position" else None)
                if mine is None and s.model_rows is not None:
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
        self._shown: tuple = (-1, None)  # (step, estimate) last given: a step's record is written once
        self.dt_s = config.timing.control_step_s
        #: sensors whose readings taken inside a control step are carried to its end (``_current``): the IMU
        self.carriers = {s.name: s for s in sensors if isinstance(s, CarriedToStepEnd) and s.name != self.input_sensor}
        self._input_carrier = next((s for s in sensors if s.name == self.input_sensor
                                    and isinstance(s, CarriedToStepEnd)), None)
        self._vehicle = model_params(config)
        self._physics_step_s = config.timing.physics_step_s
        # (start_s, command) of the control steps back to the start of the longest interval a carried reading spans
        carried = [s for s in (*self.carriers.values(), self._input_carrier) if s is not None]
        self._commands = collections.deque(maxlen=2 + max(int(math.ceil(1.0 / (s.rate_hz * self.dt_s)))
                                                          for s in carried)) if carried else None
        # (sensor, n) -> the model of the mean of n readings; (sensor, "age", s) of one s old, (sensor, "age", s, F)
        # of one that saw the thrust F: shared by the books of one filter's flights (``like``)
        self._means: dict = {} if like is None else like._means
        self._input = None  # the last input-sensor reading (held through a step without one)
        #: the longest latency of the sensors: readings that many seconds late are fused where they belong
        self.latency_s = max((s.latency_s for s in sensors), default=0.0)

    @property
    def estimate(self) -> np.ndarray | None:
        """The vehicle state ``[p_n, h, u, w, theta, q]`` of the last step (as recorded), NaN where the filter has
        no such state (None before the first step and once the filter broke down)."""
        last = self._last
        if self.failure is not None or last < 0:
            return None
        if self._shown[0] == last:  # asked again in the same step (the controller's, then whether it is usable)
            return self._shown[1]
        x = np.full(len(STATE_NAMES), np.nan)
        x[self.estimated] = self.x[last, self.vehicle_index]
        self._shown = (last, x)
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

    def _inputs(self, k: int, t_s: float, command: np.ndarray, readings: list) -> tuple[np.ndarray, list, list]:
        """What step ``k`` (ending at ``t_s``) fuses: the prediction's input, the ``(sensor, Measurement)`` of the
        readings taken in the step (``_current``) and the ``(step, (sensor, Measurement))`` of those taken before."""
        if self._commands is not None:  # kept only for a sensor whose readings are carried
            self._commands.append((t_s - self.dt_s, np.array(command[:2], dtype=float)))
        current, late = {}, []
        for sensor, z, sample_s in readings:
            if sensor == self.input_sensor or sensor not in self.models:  # its input, or a sensor it was not given
                continue
            target = k if sample_s > t_s - self.dt_s * (1 + 1e-9) else self._step_of(sample_s)
            if target == k:
                current.setdefault(sensor, []).append((z, sample_s))
            else:
                late.append((target, (sensor, Measurement(sample_s, self._rows(sensor, z), self.models[sensor]))))
        u = self._prediction_input(command, readings, t_s)
        if self.latency_s > 0:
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
                ages = {"age_s": age}
                if getattr(model, "needs_lag_age", False):  # and its samples' mean age, where h reads it
                    ages["lag_age_s"] = round(carrier.mean_age_s(newest[1], end_s, self._physics_step_s), 9)
                key = (sensor, "age", *ages.values())
                if key not in self._means:  # one model per age, kept, as per count below
                    self._means[key] = dataclasses.replace(model, **ages)
                z = self._carried(carrier, [newest], end_s)[0]
                model = self._means[key]
                changes = {}
                if getattr(model, "needs_thrust", False):  # h depends on the thrust the reading saw: its own
                    changes["thrust_n"] = self._thrust_seen(carrier, newest[1], end_s)
                if getattr(model, "needs_torque", False):  # and the torque its pitch rate was carried under
                    changes["torque_n"] = float(self._commands[-1][1][1])
                if changes:
                    key = (sensor, "age", *ages.values(), *changes.items())
                    if key not in self._means:  # kept a while: the flights of one command share it
                        if len(self._means) > 256:
                            self._means.clear()
                        self._means[key] = dataclasses.replace(model, **changes)
                    model = self._means[key]
                return [(sensor, Measurement(end_s, self._rows(sensor, z), model))]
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

    def _thrust_seen(self, carrier, sample_s: float, end_s: float) -> float:
        """The commanded thrust (N) a reading sampled at ``sample_s`` saw: the thrust ``at_step_end`` takes off its
        specific force (``f_z + F / m``, the control steps' F weighted as the reading averaged them), read as what
        it adds to a zero reading, times the mass it divided by."""
        part = carrier.at_step_end(np.zeros((1, 3)), np.array([sample_s]), end_s, list(self._commands), self._vehicle,
                                   self._physics_step_s)[0, 1]
        return float(part * self._vehicle.mass_kg)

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

    def _record_update(self, sensor: str, k: int, y: np.ndarray, S: np.ndarray) -> None:
        """The innovation ``y`` and its covariance ``S`` of an update of ``sensor`` as step ``k``'s."""
        ys, Ss = self.innovations[sensor]
        ys[k], Ss[k] = y, S

    def particle_counts(self) -> tuple[int, int]:
        """A particle filter's degenerate and underflow updates (``ReportsParticles``); 0, 0 for the others."""
        return 0, 0

    def record(self) -> FilterRecord:
        v, e = self.vehicle_index, self.estimated
        degenerate, underflow = self.particle_counts()
        if len(e) == len(STATE_NAMES):
            # C order, as the scores' sums over time round by memory layout
            x, P = np.ascontiguousarray(self.x[:, v]), np.ascontiguousarray(self.P[:, v[:, None], v])
        else:  # the vehicle states it does not estimate stay NaN
            n, k = len(self.x), len(STATE_NAMES)
            x, P = np.full((n, k), np.nan), np.full((n, k, k), np.nan)
            x[:, e], P[:, e[:, None], e] = self.x[:, v], self.P[:, v[:, None], v]
        return FilterRecord(name=self.name, x=x, P=P, y=self.y, S=self.S,
                            step_time_s=self.step_time_s,
                            n_degenerate_updates=degenerate, n_underflow_updates=underflow,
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


def place_late(steps: list[int], fused: list[list], late: list) -> int:
    """Put each ``(step, (sensor, measurement))`` of ``late`` into the readings ``fused[i]`` of its step (``steps[i]``:
    the steps kept for delayed readings, the first the filter before them); returns the position of the earliest.
    ValueError for a reading older than the steps kept."""
    first = steps[0]
    for target, (sensor, m) in late:
        if target <= first:
            raise ValueError(f"a {m.model.name} reading of t = {m.time_s:.3f} s arrived later than the "
                             f"{len(steps) - 1} steps kept for delayed readings")
        fused[target - first].append((sensor, m))
    return min(target for target, _ in late) - first
