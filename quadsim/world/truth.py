"""The truth world: the MuJoCo planar quadrotor, stepped under a zero-order-hold command.

Coordinates: MuJoCo's world x is north (p_n) and z is up (h); the pitch hinge turns about -y (nose-up positive).
The truth state is reported in the paper's coordinates ``[p_n, h, u, w, theta, q]`` with body velocities
``u = vx cos(theta) + vz sin(theta)`` and ``w = vx sin(theta) - vz cos(theta)`` (w positive down;
docs/reference.md, "Conventions").

A command ``(F, tau)`` is mixed into the front and rear rotor thrusts, held for one control step of
``substeps`` physics steps, and a hook may write an external wrench into ``data.xfrc_applied`` before each
physics step (that is how wind enters). Sensors that sample between control steps are called at their physics
steps (``step(..., stops=, at=)``).

IMU timing. MuJoCo computes ``sensordata`` in the forward pass at the *start* of ``mj_step``: after a step it
describes the state the step started from, under the forces of that step. ``imu()`` instead runs a forward pass at
the current state, with the control and the applied wrench still those of the physics step that has just ended: the
reading at time t is the state at t with the forces held over the physics step that ends at t (the left limit). So
a sample at the end of a control step sees the thrust of that step's command, never the next one, which does not
exist yet: what a flight computer reads before it sends its next command.
"""

from __future__ import annotations

import collections
import math
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from estimators.kernels.compiler import jitable
from quadsim.config import MODEL_PATH, TimingConfig, VehicleConfig, compute_substeps
from quadsim.world.substeps import FliesSpans

BODY = "quadrotor"
ROTORS = ("front_rotor", "rear_rotor")

#: MuJoCo's own warning texts, newest last. MuJoCo would print them to the terminal; here they become the truth
#: status of the run ("unstable", from the warning counters) and its detail, in one line.
MUJOCO_MESSAGES: collections.deque[str] = collections.deque(maxlen=8)
mujoco.set_mju_user_warning(MUJOCO_MESSAGES.append)


class PhysicsHook(Protocol):
    """Called before every physics step with the step index since reset; writes ``data.xfrc_applied``."""

    def __call__(self, data: mujoco.MjData, step: int) -> None: ...


class PhysicsStop(Protocol):
    """Called when the world has reached physics step ``j`` (time ``j * physics_step_s``), after the physics step
    that ends there and before the hook of the next one; it may read the world (``state()``, ``imu()``)."""

    def __call__(self, j: int) -> None: ...


def _no_wind(data, step: int) -> None:
    """The hook of calm air when every physics step must be taken on its own: nothing to apply."""


@jitable
def mix(thrust_n: float, torque_nm: float, arm_length_m: float) -> tuple[float, float]:
    """Mix ``(F, tau)`` into (front, rear) thrusts: F = T_f + T_r, tau = l (T_f - T_r) (nose-up positive)."""
    half = 0.5 * thrust_n
    diff = 0.5 * torque_nm / arm_length_m
    return half + diff, half - diff


def build_model(vehicle: VehicleConfig, physics_step_s: float, *, model_path: Path = MODEL_PATH,
                imu: bool = True) -> mujoco.MjModel:
    """Compile the MJCF with the configured mass, inertia, gravity, thrust limits, motor lag, rotor height and time
    step; without ``imu`` its accelerometer and gyro are left out (MuJoCo would compute them at every physics
    step)."""
    spec = mujoco.MjSpec.from_file(str(model_path))
    if not imu:
        for sensor in list(spec.sensors):
            spec.delete(sensor)
    spec.option.timestep = physics_step_s
    spec.option.gravity = [0.0, 0.0, -vehicle.gravity_mps2]
    body = spec.body(BODY)
    body.mass = vehicle.mass_kg
    # MuJoCo compiles a body only if its principal inertias obey the triangle inequality (A + B >= C in every order).
    # The planar vehicle never turns about roll or yaw, so those two keep the MJCF's ratio to pitch: any pitch
    # inertia compiles, and the MJCF's own value leaves them exactly as written.
    scale = vehicle.pitch_inertia_kgm2 / body.inertia[1]
    body.inertia = [body.inertia[0] * scale, vehicle.pitch_inertia_kgm2, body.inertia[2] * scale]
    arm, height = vehicle.arm_length_m, vehicle.rotor_height_m
    for name, sign in zip(ROTORS, (1.0, -1.0)):
        # the rotor plane above the centre of mass moves where the rotors push (their thrust's moment is unchanged:
        # it is parallel to that offset), and where quadsim.world.rotors applies their drag and inflow
        spec.site(name).pos = [sign * arm, 0.0, height] if height else [sign * arm, 0.0, 0.0]
        actuator = spec.actuator(name)
        actuator.ctrlrange = [0.0, vehicle.max_rotor_thrust_n]
        if vehicle.motor_time_constant_s > 0:
            # First-order lag: thrust' = (command - thrust) / T, integrated by RK4 with the rest of the state (4th
            # order: 1 - exp(-t / T) to integrator accuracy). Not filterexact: MuJoCo's RK4 applies its exact
            # one-step factor to the stages' averaged derivative, which lengthens the lag by about h / (2 T).
            actuator.dyntype = mujoco.mjtDyn.mjDYN_FILTER
            actuator.dynprm[0] = vehicle.motor_time_constant_s
    model = spec.compile()
    if constraint_free(model):
        # Nothing can collide (the MJCF's geometry is visual only: the ground is where h = 0 is checked) and no joint,
        # tendon or equality constrains anything: the constraint pipeline would find nothing at every stage of every
        # step, so it is skipped (the same numbers, a cheaper step).
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    return model


def constraint_free(model: mujoco.MjModel) -> bool:
    """Whether no constraint can ever be active in ``model``: no geom can touch another (every contype or every
    conaffinity is 0) and there are no explicit contact pairs, equality constraints, limited joints or tendons,
    friction loss or flexes."""
    no_contacts = not (model.geom_contype.any() and model.geom_conaffinity.any()) and model.npair == 0
    return bool(no_contacts and model.neq == 0 and not model.jnt_limited.any() and model.ntendon == 0
                and not model.dof_frictionloss.any() and model.nflex == 0)


class TruthWorld:
    """MuJoCo truth for one vehicle. ``state()`` returns a fresh ``(6,)`` array in the paper's coordinates.

    ``model``: the compiled model of another world of the same vehicle, timing and ``imu`` to share (a population
    of vehicles flown side by side: one ``MjModel``, an ``MjData`` each); None compiles one.

    ``state_names`` and ``command_names`` are its layout: what the loop stores per step for its truth."""

    state_names = ("p_n", "h", "u", "w", "theta", "q")
    command_names = ("F", "tau")

    def __init__(self, vehicle: VehicleConfig, timing: TimingConfig, *, model_path: Path = MODEL_PATH,
                 imu: bool = True, model: mujoco.MjModel | None = None):
        self.vehicle = vehicle
        self.model = build_model(vehicle, timing.physics_step_s, model_path=model_path, imu=imu) if model is None \
            else model
        self.data = mujoco.MjData(self.model)
        self.substeps = compute_substeps(timing.control_step_s, self.model.opt.timestep)
        self.body_id = self.model.body(BODY).id
        self._qpos = [self.model.joint(n).qposadr[0] for n in ("x", "z", "pitch")]
        self._qvel = [self.model.joint(n).dofadr[0] for n in ("x", "z", "pitch")]
        self._rotors = [self.model.actuator(n).id for n in ROTORS]
        self._warning_counts = self.data.warning.number  # a view into mjData, which does not move
        self._accelerometer = self._gyro = None
        if imu:
            self._accelerometer = int(self.model.sensor("imu_accelerometer").adr[0])
            self._gyro = int(self.model.sensor("imu_gyro").adr[0])
        #: sum of the IMU's ``[f_x, f_z, q]`` over the physics steps since ``imu_mean`` was last read, and their count
        #: (kept only with ``averaging_imu``: every physics step is then stepped on its own)
        self.averaging_imu = False
        self._imu_sum, self._imu_count = np.zeros(3), 0
        self.physics_step = 0

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are non-zero, e.g. ``{"BADQACC": 3}``. MuJoCo counts every physics
        step's warning (a bad acceleration makes it reset the state and carry on), so a non-empty result after a
        control step means some physics step of it went wrong, however many there were."""
        counts = self._warning_counts
        if not counts.any():  # the usual case, read after every control step
            return {}
        return {mujoco.mjtWarning(i).name.removeprefix("mjWARN_"): int(c) for i, c in enumerate(counts) if c}

    def reset(self, state: np.ndarray) -> None:
        """Put the vehicle at ``state = [p_n, h, u, w, theta, q]`` at rest in time, with no applied wrench."""
        p_n, h, u, w, theta, q = (float(v) for v in state)
        mujoco.mj_resetData(self.model, self.data)
        s, c = math.sin(theta), math.cos(theta)
        ix, iz, ip = self._qpos
        self.data.qpos[ix], self.data.qpos[iz], self.data.qpos[ip] = p_n, h, theta
        vx, vz, vp = self._qvel
        self.data.qvel[vx] = u * c + w * s  # p_n'
        self.data.qvel[vz] = u * s - w * c  # h'
        self.data.qvel[vp] = q
        self.physics_step = 0
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> np.ndarray:
        """Truth ``[p_n, h, u, w, theta, q]`` (a copy, never a view of mjData)."""
        qpos, qvel = self.data.qpos, self.data.qvel
        theta = float(qpos[self._qpos[2]])
        vx, vz = float(qvel[self._qvel[0]]), float(qvel[self._qvel[1]])
        s, c = math.sin(theta), math.cos(theta)
        return np.array([qpos[self._qpos[0]], qpos[self._qpos[1]], vx * c + vz * s, vx * s - vz * c,
                         theta, qvel[self._qvel[2]]])

    def world_velocity(self) -> tuple[float, float]:
        """``(p_n', h')``, m/s: the vehicle's velocity in the world frame (x north, z up)."""
        qvel = self.data.qvel
        return float(qvel[self._qvel[0]]), float(qvel[self._qvel[1]])

    def imu(self) -> np.ndarray:
        """``[f_x, f_z, q]`` at the current time: MuJoCo's accelerometer (specific force, m/s^2, in the paper's
        body frame: x forward, z **down**, so a level hover reads ``f_z = -g``) and gyro (pitch rate, rad/s,
        nose-up positive) at the ``imu`` site, the centre of mass. A forward pass at the current state with the
        control and applied wrench of the physics step that has just ended (the left limit; module docstring):
        the state is not changed, and the next physics step recomputes everything it needs."""
        if self._accelerometer is None:
            raise RuntimeError("this world was built without its IMU (TruthWorld(..., imu=True))")
        mujoco.mj_forward(self.model, self.data)
        data = self.data.sensordata
        a = self._accelerometer
        return np.array([data[a], data[a + 2], data[self._gyro + 1]])

    def imu_mean(self) -> np.ndarray:
        """``[f_x, f_z, q]`` averaged over the physics steps since the last call (``averaging_imu``): the mean of
        MuJoCo's accelerometer and gyro as each physics step computed them at its start, under its own forces (a
        left Riemann sum of the interval), what an IMU's anti-aliasing filter and delta-velocity integration give."""
        if not self.averaging_imu or self._imu_count == 0:
            raise RuntimeError("no IMU steps accumulated (set averaging_imu before stepping)")
        mean = self._imu_sum / self._imu_count
        self._imu_sum[:] = 0.0  # in place: compiled steps add to it where it is (``imu_accumulation``)
        self._imu_count = 0
        return mean

    def imu_accumulation(self):
        """What a hook that flies physics steps itself (``FliesSpans``) adds the averaging IMU's readings to after
        each step: ``(sensordata, accelerometer address, gyro address, sum (3,))``; None without
        ``averaging_imu`` (the world counts the steps)."""
        if not self.averaging_imu:
            return None
        return self.data.sensordata, self._accelerometer, self._gyro, self._imu_sum

    def _accumulate_imu(self) -> None:
        data, a = self.data.sensordata, self._accelerometer
        self._imu_sum += (data[a], data[a + 2], data[self._gyro + 1])
        self._imu_count += 1

    def rotor_thrusts(self, thrust_n: float, torque_nm: float) -> tuple[float, float]:
        """(front, rear) rotor commands of ``(F, tau)`` (see ``mix``); MuJoCo clips each to [0, max]."""
        return mix(thrust_n, torque_nm, self.vehicle.arm_length_m)

    def step(self, command: np.ndarray, hook: PhysicsHook | None = None, *, stops=(),
             at: PhysicsStop | None = None) -> None:
        """Hold ``command = (F, tau)`` for one control step; call ``hook`` before each physics step and ``at(j)``
        when the world reaches each physics step ``j`` of ``stops`` (ascending, strictly inside this control step:
        its end is the caller's, after this returns). Without a hook MuJoCo steps from one stop to the next in one
        call (``nstep``), as a whole control step when there are none."""
        front, rear = self.rotor_thrusts(command[0], command[1])
        ctrl = self.data.ctrl
        ctrl[self._rotors[0]], ctrl[self._rotors[1]] = front, rear
        if self.data.act.size and self.physics_step == 0:
            self.data.act[:] = ctrl  # the rotors start spun up to the first command
        model, data, mj_step = self.model, self.data, mujoco.mj_step
        start = self.physics_step
        end = start + self.substeps
        if hook is None and self.averaging_imu:
            hook = _no_wind  # every physics step on its own, to read the IMU's sensor data after each
        if hook is None:
            j = start
            for stop in stops:
                mj_step(model, data, nstep=stop - j)
                self.physics_step = j = stop
                at(j)
            mj_step(model, data, nstep=end - j)
            self.physics_step = end
            return
        stops = iter(stops)
        stop = next(stops, None)
        accumulate = self._accumulate_imu if self.averaging_imu else None
        fly_span = hook.fly_span if isinstance(hook, FliesSpans) else None
        k = start
        while k < end:
            until = end if stop is None else stop
            if fly_span is not None:  # as many steps as the hook can fly itself, then the rest one by one
                reached = fly_span(self, k, until)
                if accumulate is not None:
                    self._imu_count += reached - k
                k = reached
            while k < until:
                hook(data, k)
                mj_step(model, data)
                if accumulate is not None:  # mj_step's forward pass computed the sensors at this step's start
                    accumulate()
                k += 1
            if k == stop:
                self.physics_step = stop
                at(stop)
                stop = next(stops, None)
        self.physics_step = end
