"""The estimator moment of the loop for one filter (``EstimatorRun``): predict with the applied command (or an input
sensor's readings), update with the readings that arrived, record what the filter says after every control step
(the bookkeeping, ``quadsim.experiment.readings.FilterBook``)."""

from __future__ import annotations

import collections
import copy
import math
import time

import numpy as np

from estimators import FilterParams
from estimators.capabilities import EstimatesDisturbance, ReportsParticles
from quadsim import interrupts
from quadsim.config import ConfigError, ScenarioConfig
from quadsim.experiment.readings import FilterBook, _raised, place_late
from quadsim.filters import FilterEntry, check_built, layout_problem, model_of, resolve
from quadsim.filters.entries import refuse
from quadsim.seeding import stream
from quadsim.world.sensors import sensors_of


class EstimatorRun(FilterBook):
    """One filter through the estimator moment of the loop, recording what it says after every control step: the
    filter built from its registry entry, its steps (predict, the updates, going back to fuse a late reading: the
    filter is copied after every step, only when a sensor has latency), and the bookkeeping of ``FilterBook``, whose
    docstring says how each reading is fused."""

    def __init__(self, name: str, entry: FilterEntry, params: FilterParams, config: ScenarioConfig, seed: int,
                 n_steps: int, *, sensors: list | None = None):
        sensors = sensors_of(config) if sensors is None else sensors  # (tests hand in sensors of their own)
        refuse(name, entry, config)  # a sensor it cannot fuse on this vehicle: one line, before it is built
        try:
            self.filter = f = entry.build(params, model_of(entry, config), stream(seed, name))
        except BaseException as err:  # a user's filter class that does not take (params, model[, rng]), or fails
            if interrupts.by_user(err):
                raise
            raise ConfigError(None, None, f"--filter {name} cannot be built: {_raised(err)}") from None
        try:  # what the loop reads of every filter, checked once here rather than failing somewhere in a step
            state_names = check_built(name, f)
        except ValueError as err:
            raise ConfigError(None, None, f"--filter {name}: {err}") from None
        except BaseException as err:  # a member that raises when it is read is the plug-in's fault too
            if interrupts.by_user(err):
                raise
            raise ConfigError(None, None, f"--filter {name}: reading its members raised {_raised(err)}") from None
        super().__init__(name, f, params, config, n_steps, state_names, sensors=sensors)
        # Delayed readings: (filter copy after step k, command, readings fused at k) for the last steps; step -1: the
        # filter before the first step. Not for a filter given the truth (the oracle): it fuses no reading, and going
        # back would hand it an old truth.
        self._history = None
        if self.latency_s > 0 and not self.wants_truth:
            self._history = collections.deque([(-1, copy.deepcopy(f), None, [])],
                                              maxlen=int(math.ceil(self.latency_s / self.dt_s)) + 3)

    def particle_counts(self) -> tuple[int, int]:
        f = self.filter
        if isinstance(f, ReportsParticles):
            return int(f.n_degenerate_updates), int(f.n_underflow_updates)
        return 0, 0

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

    def _advance(self, f, u: np.ndarray, readings: list, k: int, *, recorded=None) -> None:
        """One step of ``f``: predict with ``u``, then an update with each ``(sensor, measurement)``; records the
        innovations (NIS per sensor) of the updates in ``recorded`` (default all) as step ``k``'s."""
        f.predict(u)
        for sensor, m in readings:
            f.update(m)
            if recorded is None or any(m is r for r in recorded):
                self._record_update(sensor, k, f.y, f.S)

    def _fuse_late(self, late: list):
        """The filter after fusing the ``late`` ``(step, (sensor, measurement))`` at their own steps and predicting forward
        again over the stored steps to the last; the history then holds the filter of each step with them."""
        history = self._history
        start = place_late([h[0] for h in history], [h[3] for h in history], late)
        f = copy.deepcopy(history[start - 1][1])
        now = history[-1][0]
        late_ones = [m for _, (_, m) in late]  # their NIS is this step's: when they were fused
        for i in range(start, len(history)):
            k, _, u, fused = history[i]
            self._advance(f, u, fused, now, recorded=None if k == now else late_ones)
            history[i] = (k, copy.deepcopy(f), u, fused)
        return f


def check_filter(name: str, params: FilterParams, config: ScenarioConfig) -> None:
    """Build filter ``name`` with ``params`` in ``config`` as a trial builds it, and check what the loop reads of it
    (``EstimatorRun``, ``quadsim.filters.check_built``): a ConfigError naming it, for a command to refuse it before
    any work rather than in every trial."""
    EstimatorRun(name, resolve(name), params, config, 0, 1)

