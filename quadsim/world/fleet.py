"""Worlds flown side by side: the physics substeps of every vehicle of a population in one compiled call.

A population's vehicles (``quadsim.experiment.vehicles.population``, ``seed_population``) share one ``MjModel``, each
its own ``MjData``, wind and drag hook. Flown one by one, each control step of each vehicle pays the loop's Python
around its compiled steps (``quadsim.world.substeps.fly_drag_span``). ``WorldFleet`` flies a run of physics steps of
all of them at once: the command mixed into each vehicle's rotors, each vehicle's steps with the same kernel on its own
buffers (reached by address), and at the control step's end each vehicle's truth state and whether it needs a
closer look (a MuJoCo warning, a state that is not finite, the ground). Each world is left as ``TruthWorld.step``
would leave it, bit for bit (tested).
"""

from __future__ import annotations

import numpy as np

from quadsim.world import substeps
from quadsim.world.aero import WindForce
from quadsim.world.truth import TruthWorld, mix

# the columns of a fleet's table of addresses, one row per vehicle
DATA, QVEL, QPOS, WRENCH, SENSORDATA, IMU_SUM, WIND_X, WIND_Z, FORCE, CTRL, WARNINGS = range(11)
#: what ``WorldFleet.end`` says of a vehicle: nothing to look at; else the truth's check must look (``TruthWorld``)
CLEAR = 0


class WorldFleet:
    """The worlds and drag hooks of vehicles flown side by side, stepped together (``of`` says whether they can be).

    ``step(rows, commands, start, stop, first)`` flies physics steps ``start`` to ``stop - 1`` of the worlds
    ``rows``, ``first``: the control step's first run (its command, row i of ``commands``, goes to the rotors);
    ``end(rows)`` then gives every world's truth state (``states``, the layout of ``TruthWorld.state``) and
    ``flags`` (``CLEAR`` or not)."""

    def __init__(self, worlds: list[TruthWorld], hooks: list[WindForce]):
        first = worlds[0]
        self.worlds, self.hooks, n = worlds, hooks, len(worlds)
        self.model_address = first.model._address
        self.table = np.zeros((n, 11), dtype=np.int64)
        self.lengths, self.firsts = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        for i, (world, hook) in enumerate(zip(worlds, hooks)):
            data = world.data
            imu = world.imu_accumulation()
            self.table[i, :6] = (data._address, data.qvel.ctypes.data, data.qpos.ctypes.data,
                                 hook._wrench.ctypes.data, data.sensordata.ctypes.data,
                                 imu[3].ctypes.data if imu is not None else 0)
            self.table[i, CTRL], self.table[i, WARNINGS] = data.ctrl.ctypes.data, world._warning_counts.ctypes.data
            self._chunk(i, 0)
        model = first.model
        self.sizes = np.array([model.nq, model.nv, model.nu, model.nsensordata, len(first._warning_counts)],
                              dtype=np.int64)
        self.indices = np.array([*first._qpos, *first._qvel, *first._rotors], dtype=np.int64)
        self.drag = np.array(hooks[0].drag_constants)
        self.arm = first.vehicle.arm_length_m
        imu = first.imu_accumulation()
        self.imu = np.array([imu[1], imu[2]] if imu is not None else [-1, -1], dtype=np.int64)
        self.averaging = first.averaging_imu
        self.offsets = np.zeros(n, dtype=np.int64)
        self.states, self.flags = np.zeros((n, 6)), np.zeros(n, dtype=np.int64)

    @classmethod
    def of(cls, worlds: list[TruthWorld], hooks: list) -> WorldFleet | None:
        """A fleet of ``worlds`` under ``hooks`` (each world's own), or None when they cannot fly together: fewer
        than two, no compiled steps, a hook that is not the drag alone flying compiled (``WindForce.flies_compiled``;
        the rotors' effects are stepped by the world), a model with a motor lag's states, or worlds that differ in
        model, drag, averaging IMU or the warning counters' layout."""
        if len(worlds) < 2 or not substeps.AVAILABLE:
            return None
        first = worlds[0]
        if not all(type(h) is WindForce and h.flies_compiled and h._data is w.data for w, h in zip(worlds, hooks)):
            return None
        if first.model.na or first._warning_counts.strides != (8,):
            return None
        if not all(w.model is first.model and w.averaging_imu == first.averaging_imu for w in worlds):
            return None
        if len({h.drag_constants for h in hooks}) != 1:
            return None
        return cls(worlds, hooks)

    def _chunk(self, i: int, step: int) -> None:
        """Row i of the table at the wind's chunk that holds physics step ``step`` (its hook moves on to it)."""
        at, wind_x, wind_z, force = self.hooks[i].span(step)
        self.table[i, WIND_X:FORCE + 1] = wind_x.ctypes.data, wind_z.ctypes.data, force.ctypes.data
        self.lengths[i], self.firsts[i] = len(wind_x), step - at

    def step(self, rows: np.ndarray, commands: np.ndarray, start: int, stop: int, first: bool) -> None:
        k = start
        while k < stop:
            offsets = k - self.firsts
            beyond = rows[offsets[rows] >= self.lengths[rows]]
            for i in beyond.tolist():  # into the wind's next chunk
                self._chunk(i, k)
            if len(beyond):
                offsets = k - self.firsts
            count = int(min(stop - k, (self.lengths[rows] - offsets[rows]).min()))
            _fly(self.model_address, rows, self.table, self.lengths, offsets, count, commands, first, self.arm,
                 self.drag, self.indices, self.sizes, self.imu)
            first = False
            k += count
            if self.averaging:
                for i in rows.tolist():
                    self.worlds[i]._imu_count += count
        for i in rows.tolist():
            self.worlds[i].physics_step = stop

    def end(self, rows: np.ndarray) -> None:
        _end(rows, self.table, self.indices, self.sizes, self.states, self.flags)


if substeps.AVAILABLE:
    import math

    from estimators.kernels.compiler import numba

    carray, pointer = numba.carray, substeps.pointer

    @numba.njit(cache=True)
    def _fly(model_address, rows, table, lengths, offsets, count, commands, first, arm, drag, indices, sizes, imu):
        """``count`` physics steps of each world of ``rows`` from its wind index ``offsets[i]``
        (``substeps.fly_drag_span`` on its buffers); ``first``: the command of row i of ``commands`` mixed into its
        rotors first (``TruthWorld.step``)."""
        nq, nv, nu, nsensor = sizes[0], sizes[1], sizes[2], sizes[3]
        for i in rows:
            row = table[i]
            if first:
                ctrl = carray(pointer(row[CTRL]), (nu,), np.float64)
                front, rear = mix(commands[i, 0], commands[i, 1], arm)
                ctrl[indices[6]] = front
                ctrl[indices[7]] = rear
            n = lengths[i]
            substeps.fly_drag_span(model_address, row[DATA], carray(pointer(row[QVEL]), (nv,), np.float64),
                                   carray(pointer(row[QPOS]), (nq,), np.float64),
                                   carray(pointer(row[WRENCH]), (6,), np.float64),
                                   carray(pointer(row[WIND_X]), (n,), np.float64),
                                   carray(pointer(row[WIND_Z]), (n,), np.float64),
                                   carray(pointer(row[FORCE]), (n, 2), np.float64), offsets[i], count, drag[0],
                                   drag[1], drag[2], indices[3], indices[4], indices[2],
                                   carray(pointer(row[SENSORDATA]), (nsensor,), np.float64), imu[0], imu[1],
                                   carray(pointer(row[IMU_SUM]), (3,), np.float64))

    @numba.njit(cache=True)
    def _end(rows, table, indices, sizes, states, flags):
        """Each world's truth state (``TruthWorld.state``'s operations) and flag: not ``CLEAR`` when a MuJoCo warning
        was counted, a state is not finite, or the vehicle is at or below the ground."""
        nq, nv, nwarnings = sizes[0], sizes[1], sizes[4]
        for i in rows:
            row = table[i]
            qpos = carray(pointer(row[QPOS]), (nq,), np.float64)
            qvel = carray(pointer(row[QVEL]), (nv,), np.float64)
            theta = qpos[indices[2]]
            vx, vz = qvel[indices[3]], qvel[indices[4]]
            s, c = math.sin(theta), math.cos(theta)
            x = states[i]
            x[0] = qpos[indices[0]]
            x[1] = qpos[indices[1]]
            x[2] = vx * c + vz * s
            x[3] = vx * s - vz * c
            x[4] = theta
            x[5] = qvel[indices[5]]
            warnings = carray(pointer(row[WARNINGS]), (2 * nwarnings - 1,), np.int32)  # every other int: ``number``
            flag = CLEAR
            for w in range(nwarnings):
                if warnings[2 * w] != 0:
                    flag = 1
            for j in range(6):
                if not math.isfinite(x[j]):
                    flag = 2
            if x[1] <= 0.0:
                flag = 3
            flags[i] = flag
