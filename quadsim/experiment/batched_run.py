"""The estimator moment of the loop for one filter over the flights of several seeds at once (``BatchedRun``): one
population filter (``FilterEntry.seed_population``: ``estimators.kalman_population``), member i estimating flight i,
each flight with its own bookkeeping (``quadsim.experiment.readings.FilterBook``: the readings of its step, late
readings, carrying and averaging, what the filter said), the one ``EstimatorRun`` keeps for a single filter.

Per control step every flight still flying whose filter has not broken down steps: the members predict with their
own inputs, then fuse their readings in the order each member's ``EstimatorRun`` would: the j-th update of every
member at once, the members whose j-th reading is read by one measurement model (one sensor, one count of readings
averaged, one age) in one update. A member whose readings arrive late goes back, as ``EstimatorRun`` does: the
members with late readings are put back to their state after the earliest step they fall in, and step forward again
over the kept steps with them, the others untouched. The batched filters equal their single filters bit for bit, so
each member's ``FilterRecord`` is the one its ``EstimatorRun`` would give, but the step times: a batched step's wall
time divided evenly among the members that took it (what each member costs when the population shares the step).

A member whose filter breaks down (where its single filter would raise) is lost from that step on, with what its
single filter would have raised, as an ``EstimatorRun`` is; the others fly on.
"""

from __future__ import annotations

import collections
import math
import time

import numpy as np

from estimators import FilterParams
from estimators.capabilities import EstimatesDisturbance
from estimators.model import STATE_NAMES
from quadsim import interrupts
from quadsim.config import ConfigError, ScenarioConfig
from quadsim.experiment.loop import Estimators
from quadsim.experiment.readings import FilterBook, _raised, place_late
from quadsim.filters import FilterEntry, model_of, refuse


class BatchedRun(Estimators):
    """Filter ``name`` (its ``entry``'s ``seed_population`` with ``params``) over ``n_flights`` flights of
    ``n_steps`` control steps, as the estimator moment of the loop: member i estimates vehicle i. ``closed_loop``:
    vehicle i's controller flies on member i's estimate (``estimates``, ``unusable``, ``disturbance_accels``);
    otherwise the vehicles' commands read no estimate (replays of recorded flights). ``members[i]`` is flight i's
    ``FilterBook``, whose ``record()`` is that member's ``FilterRecord``."""

    def __init__(self, name: str, entry: FilterEntry, params: FilterParams, config: ScenarioConfig, n_flights: int,
                 n_steps: int, *, closed_loop: bool = False, sensors: list | None = None):
        if entry.seed_population is None:
            raise ValueError(f"filter {name} has no population over seeds (FilterEntry.seed_population)")
        refuse(name, entry, config)  # as EstimatorRun
        try:
            self.filter = f = entry.seed_population([params] * n_flights, model_of(entry, config))
        except BaseException as err:  # as EstimatorRun says it
            if interrupts.by_user(err):
                raise
            raise ConfigError(None, None, f"--filter {name} cannot be built: {_raised(err)}") from None
        self.name, self.closed_loop = name, closed_loop
        state_names = tuple(f.state_names)
        first = FilterBook(name, f, params, config, n_steps, state_names, sensors=sensors)
        self.members = [first] + [FilterBook(name, f, params, config, n_steps, state_names, sensors=sensors,
                                             like=first) for _ in range(n_flights - 1)]
        self._steps, self._shown = 0, (-1, None)  # steps taken; the members' estimates of the last (``_estimates``)
        # Delayed readings: (step k, the population's state after it, the inputs of step k (P, k), each member's
        # readings fused at k); step -1: the population before the first step.
        self._history = None
        if first.latency_s > 0:
            self._history = collections.deque([(-1, f.snapshot(), None, [[] for _ in self.members])],
                                              maxlen=int(math.ceil(first.latency_s / first.dt_s)) + 3)

    def step(self, k, t_s, commands, readings, truths, flying):
        f, members = self.filter, self.members
        self._steps += 1
        t0 = time.perf_counter()
        inputs = {}
        with np.errstate(all="ignore"):
            for i in flying:
                book = members[i]
                if book.failure is not None:
                    continue
                try:
                    inputs[i] = book._inputs(k, t_s, commands[i], readings[i])
                except BaseException as err:  # as a step of its EstimatorRun would end
                    if interrupts.by_user(err):
                        raise
                    self._lost(i, err, t_s)
        if not inputs:
            return
        stepping = list(inputs)
        first = np.asarray(inputs[stepping[0]][0], dtype=float)
        u = np.zeros((len(members),) + first.shape)
        for i in stepping:
            u[i] = inputs[i][0]
        fused = [inputs[i][1] if i in inputs else [] for i in range(len(members))]
        with np.errstate(all="ignore"):
            self._advance(stepping, u, fused, k)
            if self._history is not None:
                self._history.append((k, f.snapshot(), u, fused))
                late = {i: inputs[i][2] for i in stepping if inputs[i][2] and f.failed_at[i] < 0}
                if late:
                    self._fuse_late(late, t_s)
        share = (time.perf_counter() - t0) / len(stepping)
        for i in stepping:
            book = members[i]
            if book.failure is not None:
                continue
            if f.failed_at[i] >= 0:  # broke down in this step: where its single filter would have raised
                self._lost(i, f.errors[i], t_s)
                continue
            book.x[k], book.P[k] = f.x[i], f.P[i]
            book.step_time_s[k] = share
            book._last = k

    def _lost(self, i: int, err: BaseException, t_s: float) -> None:
        book = self.members[i]
        book.error = _raised(err, t_s)
        book._stop(f"it raised {book.error}", t_s)

    def _advance(self, stepping: list[int], u: np.ndarray, fused: list[list], k: int, *, recorded=None) -> None:
        """One step of the members ``stepping``: predict with their rows of ``u``, then their updates in order, the
        j-th of every member at once, one update per measurement model; records the innovations of the updates in
        ``recorded[i]`` (default all) as step ``k``'s."""
        f, members = self.filter, self.members
        f.predict(u, stepping)
        depth = max(len(fused[i]) for i in stepping)
        for j in range(depth):
            groups: dict[int, tuple] = {}
            for i in stepping:
                if len(fused[i]) > j and f.failed_at[i] < 0:
                    sensor, m = fused[i][j]
                    groups.setdefault(id(m.model), (sensor, m.model, []))[2].append(i)
            for sensor, model, group in groups.values():
                z = np.zeros((len(members), len(fused[group[0]][j][1].z)))
                for i in group:
                    z[i] = fused[i][j][1].z
                f.update(z, group, model=model)
                for i in group:
                    m = fused[i][j][1]
                    if f.failed_at[i] < 0 and (recorded is None or any(m is r for r in recorded[i])):
                        members[i]._record_update(sensor, k, f.y[i], f.S[i])

    def _fuse_late(self, late: dict[int, list], t_s: float) -> None:
        """Fuse each member's ``late`` ``(step, (sensor, measurement))`` at their own steps: the members with late
        readings back to their state after the earliest step they fall in, forward again over the kept steps (their
        state after each kept, the others' left as they were)."""
        f, history = self.filter, self._history
        steps = [h[0] for h in history]
        starts = {}
        for i, readings in late.items():
            try:
                starts[i] = place_late(steps, [h[3][i] for h in history], readings)
            except ValueError as err:
                self._lost(i, err, t_s)
        if not starts:
            return
        start, group = min(starts.values()), sorted(starts)
        f.restore(history[start - 1][1], group)
        now = history[-1][0]
        late_ones = {i: [m for _, (_, m) in late[i]] for i in group}  # their NIS is this step's: when they were fused
        for pos in range(start, len(history)):
            k, snapshot, u, fused = history[pos]
            alive = [i for i in group if f.failed_at[i] < 0]
            if not alive:
                return
            self._advance(alive, u, fused, now, recorded=None if k == now else late_ones)
            f.keep(snapshot, alive)

    def estimates(self):
        if not self.closed_loop:
            return [None] * len(self.members)
        return self._estimates()[0]

    def unusable(self, t_s, vehicles):
        if not self.closed_loop:
            return {}
        estimates, finite = self._estimates()
        found = {i: self.members[i].unusable(estimates[i], t_s) for i in vehicles
                 if estimates[i] is None or not finite[i]}
        return {i: why for i, why in found.items() if why is not None}

    def _estimates(self) -> tuple[list, np.ndarray]:
        """Each member's ``FilterBook.estimate`` of the last step, formed for all of them at once from the
        population's state (which each member's record is a copy of), and whether each is finite where the filter
        estimates; formed once a step."""
        if self._shown[0] == self._steps:
            return self._shown[1]
        first, f = self.members[0], self.filter
        x = np.full((len(self.members), len(STATE_NAMES)), np.nan)
        x[:, first.estimated] = f.x[:, first.vehicle_index]
        finite = np.isfinite(x[:, first.estimated]).all(axis=1).tolist()
        estimates = [None if book.failure is not None or book._last < 0 else x[i]
                     for i, book in enumerate(self.members)]
        self._shown = (self._steps, (estimates, finite))
        return estimates, finite

    def disturbance_accels(self):
        if not self.closed_loop or not isinstance(self.filter, EstimatesDisturbance):
            return [None] * len(self.members)
        d = np.asarray(self.filter.disturbance_accel, dtype=float)
        return [None if book.failure is not None or not np.all(np.isfinite(d[i])) else d[i].copy()
                for i, book in enumerate(self.members)]
