"""The truth world: the MuJoCo planar quadrotor, stepped under a zero-order-hold command.

Coordinates: MuJoCo's world x is north (p_n) and z is up (h); the pitch hinge turns about -y (nose-up positive).
The truth state is reported in the paper's coordinates ``[p_n, h, u, w, theta, q]`` with body velocities
``u = vx cos(theta) + vz sin(theta)`` and ``w = vx sin(theta) - vz cos(theta)`` (w positive down;
docs/reference.md, "Conventions").

A command ``(F, tau)`` is mixed into the front and rear rotor thrusts, held for one control step of
``substeps`` physics steps, and a hook may write an external wrench into ``data.xfrc_applied`` before each
physics step (that is how wind enters).
"""

from __future__ import annotations

import collections
import math
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

from quadsim.config import MODEL_PATH, TimingConfig, VehicleConfig, compute_substeps

BODY = "quadrotor"
ROTORS = ("front_rotor", "rear_rotor")

#: MuJoCo's own warning texts, newest last. MuJoCo would print them to the terminal; here they become the truth
#: status of the run ("unstable", from the warning counters) and its detail, in one line.
MUJOCO_MESSAGES: collections.deque[str] = collections.deque(maxlen=8)
mujoco.set_mju_user_warning(MUJOCO_MESSAGES.append)


class PhysicsHook(Protocol):
    """Called before every physics step with the step index since reset; writes ``data.xfrc_applied``."""

    def __call__(self, data: mujoco.MjData, step: int) -> None: ...


def mix(thrust_n: float, torque_nm: float, arm_length_m: float) -> tuple[float, float]:
    """Mix ``(F, tau)`` into (front, rear) thrusts: F = T_f + T_r, tau = l (T_f - T_r) (nose-up positive)."""
    half = 0.5 * thrust_n
    diff = 0.5 * torque_nm / arm_length_m
    return half + diff, half - diff


def build_model(vehicle: VehicleConfig, physics_step_s: float, *, model_path: Path = MODEL_PATH) -> mujoco.MjModel:
    """Compile the MJCF with the configured mass, inertia, gravity, thrust limits, motor lag and time step."""
    spec = mujoco.MjSpec.from_file(str(model_path))
    spec.option.timestep = physics_step_s
    spec.option.gravity = [0.0, 0.0, -vehicle.gravity_mps2]
    body = spec.body(BODY)
    body.mass = vehicle.mass_kg
    # MuJoCo compiles a body only if its principal inertias obey the triangle inequality (A + B >= C in every order).
    # The planar vehicle never turns about roll or yaw, so those two keep the MJCF's ratio to pitch: any pitch
    # inertia compiles, and the MJCF's own value leaves them exactly as written.
    scale = vehicle.pitch_inertia_kgm2 / body.inertia[1]
    body.inertia = [body.inertia[0] * scale, vehicle.pitch_inertia_kgm2, body.inertia[2] * scale]
    arm = vehicle.arm_length_m
    for name, sign in zip(ROTORS, (1.0, -1.0)):
        spec.site(name).pos = [sign * arm, 0.0, 0.0]
        actuator = spec.actuator(name)
        actuator.ctrlrange = [0.0, vehicle.max_rotor_thrust_n]
        if vehicle.motor_time_constant_s > 0:
            # First-order lag: thrust' = (command - thrust) / T, integrated exactly by MuJoCo.
            actuator.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            actuator.dynprm[0] = vehicle.motor_time_constant_s
    return spec.compile()


class TruthWorld:
    """MuJoCo truth for one vehicle. ``state()`` returns a fresh ``(6,)`` array in the paper's coordinates."""

    def __init__(self, vehicle: VehicleConfig, timing: TimingConfig, *, model_path: Path = MODEL_PATH):
        self.vehicle = vehicle
        self.model = build_model(vehicle, timing.physics_step_s, model_path=model_path)
        self.data = mujoco.MjData(self.model)
        self.substeps = compute_substeps(timing.control_step_s, self.model.opt.timestep)
        self.body_id = self.model.body(BODY).id
        self._qpos = [self.model.joint(n).qposadr[0] for n in ("x", "z", "pitch")]
        self._qvel = [self.model.joint(n).dofadr[0] for n in ("x", "z", "pitch")]
        self._rotors = [self.model.actuator(n).id for n in ROTORS]
        self.physics_step = 0

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are non-zero, e.g. ``{"BADQACC": 3}``. MuJoCo counts every physics
        step's warning (a bad acceleration makes it reset the state and carry on), so a non-empty result after a
        control step means some physics step of it went wrong, however many there were."""
        counts = self.data.warning.number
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

    def rotor_thrusts(self, thrust_n: float, torque_nm: float) -> tuple[float, float]:
        """(front, rear) rotor commands of ``(F, tau)`` (see ``mix``); MuJoCo clips each to [0, max]."""
        return mix(thrust_n, torque_nm, self.vehicle.arm_length_m)

    def step(self, command: np.ndarray, hook: PhysicsHook | None = None) -> None:
        """Hold ``command = (F, tau)`` for one control step; call ``hook`` before each physics step."""
        front, rear = self.rotor_thrusts(command[0], command[1])
        ctrl = self.data.ctrl
        ctrl[self._rotors[0]], ctrl[self._rotors[1]] = front, rear
        if self.data.act.size and self.physics_step == 0:
            self.data.act[:] = ctrl  # the rotors start spun up to the first command
        if hook is None:
            mujoco.mj_step(self.model, self.data, nstep=self.substeps)
            self.physics_step += self.substeps
            return
        model, data, mj_step = self.model, self.data, mujoco.mj_step
        k = self.physics_step
        for k in range(k, k + self.substeps):
            hook(data, k)
            mj_step(model, data)
        self.physics_step = k + 1
