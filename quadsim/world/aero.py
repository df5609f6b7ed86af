"""Aerodynamics of the wind on the vehicle: world-frame wind velocity, quadratic drag, and the MuJoCo hook.

Frames: world x = north = +p_n, world z = up (MuJoCo). A gust record is ``[u_g, w_g]`` (:mod:`quadsim.wind`) with
u_g along world x and w_g positive **down**, so the world-z wind velocity is ``-w_g`` (:func:`gust_to_world_wind`).
Drag acts per world axis on the air-relative velocity ``v_air = v_vehicle - v_wind``:
``F_i = -1/2 rho CdA_i |v_air,i| v_air,i`` (:func:`drag_force` for arrays, :func:`drag_xz` for the per-step hook,
the same equation). :class:`WindForce` writes that force into ``xfrc_applied`` before every physics step.
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING

import numpy as np

from quadsim.world import substeps
from quadsim.world.substeps import FliesSpans

if TYPE_CHECKING:
    import mujoco

    from quadsim.world.rotors import RotorAero
    from quadsim.world.truth import TruthWorld

__all__ = ["WindForce", "drag_force", "drag_xz", "gust_to_world_wind"]


def gust_to_world_wind(gusts: np.ndarray, *, mean_wind_x_mps: float = 0.0) -> np.ndarray:
    """World-frame wind velocity ``[wind_x, wind_z] = [mean_wind_x + u_g, -w_g]``.

    World x is north (+p_n, the direction of u_g); world z is up while w_g is positive down, hence the sign.

    Parameters
    ----------
    gusts : (..., 2) ndarray, m/s
        ``[u_g, w_g]`` as a gust model's ``generate`` returns them (:class:`quadsim.wind.Turbulence`).
    mean_wind_x_mps : float, m/s
        Mean wind along world x (blowing towards +p_n), added to u_g.  0 in the paper's scenario, which applies
        only the gusts.

    Returns
    -------
    (..., 2) ndarray, m/s
    """
    gusts = np.asarray(gusts, dtype=float)
    if gusts.shape[-1:] != (2,):
        raise ValueError(f"gusts must have shape (..., 2), got {gusts.shape}")
    wind = np.empty_like(gusts)
    wind[..., 0] = gusts[..., 0] + mean_wind_x_mps
    wind[..., 1] = -gusts[..., 1]
    return wind


def _quadratic_drag(v_air, half_rho_cda):
    """The one drag equation, per axis: ``F = -(1/2 rho CdA) |v_air| v_air``.

    Written with ``abs`` and ``*`` only, so the same line serves Python floats (:func:`drag_xz`) and numpy arrays
    (:func:`drag_force`).
    """
    return -half_rho_cda * abs(v_air) * v_air


def drag_force(v_air: np.ndarray, rho_kgpm3: float, cda_m2: np.ndarray) -> np.ndarray:
    """Quadratic drag per world axis, ``F_i = -1/2 rho CdA_i |v_air,i| v_air,i``.

    Each axis has its own CdA and sees only its own air-relative velocity component (a per-axis model, not
    ``|v_air|_2 v_air``).

    Parameters
    ----------
    v_air : (..., 2) ndarray, m/s
        Air-relative velocity ``v_vehicle - v_wind`` in the world frame, ``[x, z]`` (x north, z up).
    rho_kgpm3 : float, kg/m^3
        Air density (1.225 at sea level).
    cda_m2 : (2,) array_like, m^2
        Drag coefficient times area along x and along z.

    Returns
    -------
    (..., 2) ndarray, N, world frame
    """
    v_air = np.asarray(v_air, dtype=float)
    cda = np.asarray(cda_m2, dtype=float)
    if v_air.shape[-1:] != (2,) or cda.shape != (2,):
        raise ValueError(f"v_air must be (..., 2) and cda_m2 (2,), got {v_air.shape} and {cda.shape}")
    return _quadratic_drag(v_air, 0.5 * rho_kgpm3 * cda)


def drag_xz(
    vx: float, vz: float, wind_x: float, wind_z: float, rho: float, cda_x: float, cda_z: float
) -> tuple[float, float]:
    """Scalar :func:`drag_force` for the per-physics-step hook: plain float math, no numpy.

    Parameters
    ----------
    vx, vz : float, m/s
        Vehicle velocity in the world frame (x north, z up).
    wind_x, wind_z : float, m/s
        Wind velocity in the world frame (:func:`gust_to_world_wind`).
    rho : float, kg/m^3
    cda_x, cda_z : float, m^2

    Returns
    -------
    (fx, fz) : float, N, world frame
    """
    return (_quadratic_drag(vx - wind_x, 0.5 * rho * cda_x), _quadratic_drag(vz - wind_z, 0.5 * rho * cda_z))


class WindForce(FliesSpans):
    """Physics hook: drag of the air-relative velocity (:func:`drag_xz`), written into ``xfrc_applied`` before
    each physics step.

    ``wind`` is the world-frame wind velocity at the physics steps (x north, z up, :func:`gust_to_world_wind`):
    the whole flight's, ``(n_physics, 2)``, whose applied force of every step is then kept in ``force_xz``
    ``(n_physics, 2)``, N, for the recording; or a source of it in chunks (a streamed wind,
    ``quadsim.experiment.air``): ``chunk_at(step) -> (first_step, wind_x, wind_z)`` (lists of floats, the chunk
    that holds ``step``) and ``substeps``, whose force is kept only as each control step's mean
    (:meth:`control_step_forces`), chunk by chunk. With a centre-of-pressure offset ``cop_offset_m`` along the body
    z axis the drag also pitches the vehicle. ``rotors`` (:class:`quadsim.world.rotors.RotorAero`, None when its
    effects are off) adds the rotors' wrench in the wind of the step.

    With ``compiled`` and without the rotors' effects it flies a run of physics steps itself (``fly_span``),
    compiled (``quadsim.world.substeps``): the same numbers as being called before each step.
    """

    def __init__(self, world: "TruthWorld", wind, *, air_density_kgpm3: float, cda_x_m2: float,
                 cda_z_m2: float, cop_offset_m: float = 0.0, rotors: RotorAero | None = None,
                 compiled: bool = False):
        self._air = None if isinstance(wind, np.ndarray) else wind
        if self._air is None:  # the whole flight's wind: one chunk from step 0
            self._wind_x = wind[:, 0].tolist()  # plain floats: this runs once per millisecond of simulated time
            self._wind_z = wind[:, 1].tolist()
            self._wind_arrays = None  # the same as arrays, for the compiled steps, formed when first flown
            self.force_xz = np.zeros((len(wind), 2))
            self._force = self.force_xz
        else:  # a chunk at a time, from the first step's
            self._wind_x = self._wind_z = ()
            self._wind_arrays = None
            self._force = np.zeros((0, 2))
            self._means: list[np.ndarray] = []  # each finished chunk's control steps' mean force
        self._first, self._count = 0, len(self._wind_x)
        # drag_xz's 1/2 rho CdA per axis, formed once (the same numbers)
        self._half_rho_cda = (0.5 * air_density_kgpm3 * cda_x_m2, 0.5 * air_density_kgpm3 * cda_z_m2)
        self._cop = cop_offset_m
        self._body = world.body_id
        self._data = world.data
        self._wrench = world.data.xfrc_applied[self._body]  # a view into MuJoCo's buffer, which does not move
        self._vx, self._vz = world._qvel[0], world._qvel[1]
        self._pitch = world._qpos[2]
        self.rotors = rotors
        self.compiled = compiled
        self._views = None  # what the compiled steps read of the world (``fly_span``), once it first flies

    def __call__(self, data: "mujoco.MjData", step: int) -> None:
        i = step - self._first
        if i >= self._count:  # the wind's next chunk (the whole flight's is one, read at construction)
            i = self._reach(step)
        qvel = data.qvel
        kx, kz = self._half_rho_cda
        wind_x, wind_z = self._wind_x[i], self._wind_z[i]
        fx = _quadratic_drag(qvel[self._vx] - wind_x, kx)  # drag_xz, without its call
        fz = _quadratic_drag(qvel[self._vz] - wind_z, kz)
        wrench = self._wrench if data is self._data else data.xfrc_applied[self._body]
        wrench[0], wrench[2] = fx, fz
        if self._cop:
            # Force at r = d (-sin theta, 0, cos theta) from the centre of mass: world moment (r x F)_y, which is
            # nose-down for a push along +x above the centre of mass (theta turns about -y).
            theta = data.qpos[self._pitch]
            wrench[4] = self._cop * (math.cos(theta) * fx + math.sin(theta) * fz)
        self._force[i] = fx, fz
        if self.rotors is not None:
            rx, rz, rm = self.rotors.apply(data, step, wind_x, wind_z)
            wrench[0] += rx
            wrench[2] += rz
            wrench[4] = (wrench[4] if self._cop else 0.0) + rm

    def fly_span(self, world: "TruthWorld", start: int, stop: int) -> int:
        """Physics steps ``start`` to ``stop - 1`` of ``world`` (this hook's) in the compiled loop
        (``quadsim.world.substeps.fly_drag_span``), chunk by chunk; none (the step reached is ``start``) unless
        ``compiled``, without numba, or with the rotors' effects on."""
        if not self.flies_compiled or world.data is not self._data:
            return start  # (a hook flies its own world: ``sibling`` gives another world one)
        imu = world.imu_accumulation()
        sensordata, accel, gyro, imu_sum = imu if imu is not None else (self._no_imu, -1, -1, self._no_imu)
        if self._views is None:  # views into mjData (which does not move) and the structs' addresses, taken once
            data = world.data
            self._views = (world.model._address, data._address, data.qvel, data.qpos)
        model_address, data_address, qvel, qpos = self._views
        k = start
        while k < stop:
            i, wind_x, wind_z, force = self.span(k)
            count = min(stop - k, len(wind_x) - i)
            substeps.fly_drag_span(model_address, data_address, qvel, qpos, self._wrench, wind_x, wind_z, force, i,
                                   count, *self.drag_constants, self._vx, self._vz, self._pitch, sensordata, accel,
                                   gyro, imu_sum)
            k += count
        return k

    def span(self, step: int) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """What the compiled steps read and write from physics step ``step`` on: ``(i, wind_x, wind_z, force)``,
        the arrays of the wind's chunk that holds ``step`` (m/s, world x and z) and of its applied force, and
        ``step``'s index in them."""
        i = step - self._first
        if i >= self._count:
            i = self._reach(step)
        if self._wind_arrays is None:
            self._wind_arrays = (np.array(self._wind_x), np.array(self._wind_z))
        return i, self._wind_arrays[0], self._wind_arrays[1], self._force

    @property
    def drag_constants(self) -> tuple[float, float, float]:
        """``(1/2 rho CdA_x, 1/2 rho CdA_z, centre-of-pressure offset)`` as the compiled steps take them."""
        return self._half_rho_cda[0], self._half_rho_cda[1], float(self._cop)

    @property
    def flies_compiled(self) -> bool:
        """Whether ``fly_span`` flies its own world's steps compiled (else the world calls the hook step by step)."""
        return self.compiled and substeps.AVAILABLE and self.rotors is None

    _no_imu = np.zeros(3)  # the IMU arguments of a world that does not average its IMU (unread)

    def _reach(self, step: int) -> int:
        """Move on to the chunk of the wind that holds ``step`` (steps come in order); its index there."""
        if self._air is None:
            raise IndexError(f"physics step {step} is beyond the wind record's {self._count} steps")
        if self._count:  # every step of the chunk before has been flown
            self._means.append(_step_means(self._force, self._air.substeps))
        self._first, self._wind_x, self._wind_z = self._air.chunk_at(step)
        self._wind_arrays = None
        self._count = len(self._wind_x)
        self._force = np.zeros((self._count, 2))
        return step - self._first

    def control_step_forces(self, n: int, substeps: int) -> np.ndarray:
        """``(n, 2)``, N: the mean force over each of the first ``n`` control steps of ``substeps`` physics steps."""
        if self._air is None:
            return self.force_xz[: n * substeps].reshape(n, substeps, 2).mean(axis=1)
        flown = n * substeps - self._first  # of the current chunk
        done = self._means + ([_step_means(self._force[:flown], substeps)] if flown > 0 else [])
        return np.concatenate(done)[:n] if done else np.zeros((0, 2))

    def sibling(self, world: "TruthWorld") -> WindForce:
        """The same hook for ``world``, another vehicle of the population, which shares the wind and the model's
        indices and keeps its own force and rotors; taken before any step."""
        own = copy.copy(self)
        own._data, own._wrench, own._views = world.data, world.data.xfrc_applied[self._body], None
        if self._air is None:
            own.force_xz = own._force = np.zeros_like(self.force_xz)
        else:
            own._means, own._force = [], np.zeros((0, 2))
        if self.rotors is not None:
            own.rotors = self.rotors.sibling(world)
        return own


def _step_means(force: np.ndarray, substeps: int) -> np.ndarray:
    """Each control step's mean of a chunk's per-physics-step force ``(k substeps, 2)``: ``(k, 2)``, summed in
    step order whatever k, so that a shorter flight's means are the start of a longer one's."""
    steps = force.reshape(-1, substeps, 2)
    total = steps[:, 0].copy()
    for j in range(1, substeps):
        total += steps[:, j]
    return total / substeps
