"""Rotor aerodynamics of the truth: rotor (momentum) drag, axial inflow, the motor's rate limit, and their hook.

Frames as :mod:`quadsim.world.aero`: world x north, z up; pitch theta nose-up (the hinge turns about -y). Body x
(forward) is ``e_x = (cos theta, sin theta)`` and body z (up, the rotors' axis) ``e_z = (-sin theta, cos theta)``
in world ``(x, z)``. The front and rear rotors sit at body ``(+arm, h)`` and ``(-arm, h)`` from the centre of mass
(``h`` = ``vehicle.rotor_height_m``). Each of the planar model's two rotors stands for half of the vehicle's
``rotor_count`` propellers: its disc area is ``A = (rotor_count / 2) pi R^2`` and its hover thrust
``T_ref = m g / 2``.

Air velocity at rotor i, the rotor's own velocity through the air: ``v_i = v + omega x r_i - wind`` (world frame,
``omega = (0, -q, 0)``). Along body x, the same for both rotors (:func:`rotor_air_velocity`),
``v_par = (v - wind) . e_x - q h``; along body z (climb positive: the air flows down through the disc),
``V_c,i = (v - wind) . e_z + q x_i``.

Rotor drag (:func:`rotor_drag_force`): ``F_i = -k sqrt(max(T_i, 0) / T_ref) v_par`` along body x at the rotor, with
``k = m rotor_drag_per_s / 2``: in hover the two rotors together give the specific force ``-rotor_drag_per_s v_par``
(PX4 EKF2's ``EKF2_MCOEF``, ArduPilot EKF3's ``EK3_DRAG_MCOEF``), growing as the square root of the thrust (the air
mass through the disc, momentum theory). ``T_i`` is the rotor's thrust at that physics step: MuJoCo's lagged
actuator state ``act`` with a motor lag, the (clipped) command without.

Inflow (:func:`inflow_thrust`): blade elements give ``T = a w^2 - b w (V_c + v_i)`` at rotor speed w, momentum
theory ``T = 2 rho A v_i (V_c + v_i)``. Written as ``T = kappa (V_p - V_c - v_i)`` with ``kappa = b w`` and the
pitch speed ``V_p = a w / b`` (the axial speed at which the blades stop lifting), both proportional to w; at the
hover rotor speed ``V_p`` is ``vehicle.rotor_pitch_speed_mps`` and ``kappa_h = T_ref / (V_p,h - v_h)``. The thrust
``T_i`` fixes w as the speed that gives it in still air; at ``V_c`` the quadratic for ``v_i`` is solved in closed
form. Below ``V_c = -v_0 / 4`` (``v_0`` the still-air induced velocity of ``T_i``) a rotor descends into its own
wake, the vortex ring state, where momentum theory does not hold: ``V_c`` is clipped there and the physics step
counted (:attr:`RotorAero.vortex_ring_steps`). The change ``T(V_c) - T_i`` acts along body z at the rotor.

Rate limit (:func:`rate_limited_control`): before each physics step the actuator's input becomes
``act + clip(command - act, +-rate tau)``, so that the lagged thrust's rate ``(ctrl - act) / tau`` never exceeds
``vehicle.motor_rate_limit_nps``.

:class:`RotorAero` applies them before every physics step (plain float math; its constants formed once): as the
hook of calm air, or through :class:`quadsim.world.aero.WindForce`, which hands it the wind at each step.
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING

# The one vortex-ring bound and hover calibration: the filters' inflow model (estimators layer, vectorised) and
# this hook (one float at a time) must agree on both, so the hook takes them from there.
from estimators.wind.inflow import SHALLOW_DESCENT, kappa_hover

if TYPE_CHECKING:
    import mujoco

    from quadsim.config import VehicleConfig
    from quadsim.world.truth import TruthWorld

__all__ = ["SHALLOW_DESCENT", "RotorAero", "disc_area", "hover_induced_velocity", "hover_inflow_slope",
           "inflow_slope", "inflow_thrust",
           "rate_limited_control", "rotor_aero", "rotor_air_velocity", "rotor_drag_force", "rotor_speed_ratio",
           "rotor_wrench"]



def rotor_air_velocity(vx: float, vz: float, q: float, theta: float, wind_x: float, wind_z: float, x_m: float,
                       z_m: float) -> tuple[float, float]:
    """``(v_par, V_c)``, m/s: the air-relative velocity of the rotor at body ``(x_m, z_m)`` from the centre of mass
    (x forward, z up) along body x and along body z (climb positive), ``v + omega x r - wind``.

    ``vx, vz`` the vehicle's world velocity, ``q`` its pitch rate (nose-up), ``theta`` its pitch, ``wind_x,
    wind_z`` the world wind (:func:`quadsim.world.aero.gust_to_world_wind`)."""
    s, c = math.sin(theta), math.cos(theta)
    ax, az = vx - wind_x, vz - wind_z
    return ax * c + az * s - q * z_m, az * c - ax * s + q * x_m


def rotor_drag_force(v_par: float, thrust_n: float, hover_thrust_n: float, drag_n_per_mps: float) -> float:
    """``F = -k sqrt(max(T, 0) / T_ref) v_par``, N along body x: one rotor's momentum drag at thrust ``T``, with
    ``k = m rotor_drag_per_s / 2`` (``drag_n_per_mps``) and ``T_ref = m g / 2``."""
    return -drag_n_per_mps * math.sqrt(max(thrust_n, 0.0) / hover_thrust_n) * v_par


def hover_induced_velocity(thrust_n: float, disc_area_m2: float, air_density_kgpm3: float) -> float:
    """Momentum theory's still-air induced velocity ``v_0 = sqrt(T / (2 rho A))``, m/s."""
    return math.sqrt(max(thrust_n, 0.0) / (2.0 * air_density_kgpm3 * disc_area_m2))


def _kappa_h(hover_thrust_n: float, c: float, pitch_speed_mps: float) -> float:
    """Blade-element slope ``b w_h = T_ref / (V_p,h - v_h)`` at the hover rotor speed, N/(m/s): the filters'
    ``kappa_hover``, as a float for the per-step hook."""
    return float(kappa_hover(hover_thrust_n, c, pitch_speed_mps))


def _speed_ratio(thrust_n: float, c: float, kappa_h: float, pitch_speed_mps: float) -> float:
    """``s = w / w_h`` giving ``thrust_n`` in still air: ``kappa_h V_p,h s^2 - kappa_h v_0 s - T = 0``."""
    v0 = math.sqrt(thrust_n / c)
    return (v0 + math.sqrt(v0 * v0 + 4.0 * pitch_speed_mps * thrust_n / kappa_h)) / (2.0 * pitch_speed_mps)


def _inflow(thrust_n: float, v_climb: float, c: float, kappa_h: float, pitch_speed_mps: float) -> tuple[float, bool]:
    """The one inflow equation (:func:`inflow_thrust` and the hook): ``(T(V_c), clipped)``; ``c = 2 rho A``."""
    if thrust_n <= 0.0:  # a stopped rotor: no blade lift to change
        return thrust_n, False
    v0 = math.sqrt(thrust_n / c)
    s = _speed_ratio(thrust_n, c, kappa_h, pitch_speed_mps)
    kappa, v_p = kappa_h * s, pitch_speed_mps * s
    low = -SHALLOW_DESCENT * v0
    clipped = v_climb < low
    if clipped:
        v_climb = low
    # c v_i^2 + (c V_c + kappa) v_i - kappa (V_p - V_c) = 0, its positive root in the form without cancellation
    lift = kappa * (v_p - v_climb)
    if lift <= 0.0:  # climbing at the pitch speed or faster: the blades no longer lift
        return 0.0, clipped
    b = c * v_climb + kappa
    root = math.sqrt(b * b + 4.0 * c * lift)
    v_i = 2.0 * lift / (b + root) if b > 0.0 else (root - b) / (2.0 * c)
    return kappa * (v_p - v_climb - v_i), clipped


def inflow_thrust(thrust_n: float, v_climb_mps: float, *, disc_area_m2: float, air_density_kgpm3: float,
                  hover_thrust_n: float, pitch_speed_mps: float) -> tuple[float, bool]:
    """``(T, clipped)``: the thrust, N, of a rotor turning at the speed that gives ``thrust_n`` in still air when the
    air meets it at the axial speed ``v_climb_mps`` (climb positive), by blade elements and momentum theory (module
    docstring); ``clipped`` when ``V_c < -v_0 / 4``, the vortex ring state, where ``V_c`` is clipped to that bound.

    ``hover_thrust_n`` (``T_ref = m g / 2``) and ``pitch_speed_mps`` (``V_p`` at the rotor speed of ``T_ref``)
    calibrate the blade elements; ``disc_area_m2`` is the disc area A."""
    c = 2.0 * air_density_kgpm3 * disc_area_m2
    return _inflow(thrust_n, v_climb_mps, c, _kappa_h(hover_thrust_n, c, pitch_speed_mps), pitch_speed_mps)


def rotor_speed_ratio(thrust_n: float, *, disc_area_m2: float, air_density_kgpm3: float, hover_thrust_n: float,
                      pitch_speed_mps: float) -> float:
    """``w / w_h``: the rotor speed giving ``thrust_n`` in still air over the one giving ``T_ref``."""
    c = 2.0 * air_density_kgpm3 * disc_area_m2
    return _speed_ratio(thrust_n, c, _kappa_h(hover_thrust_n, c, pitch_speed_mps), pitch_speed_mps)


def inflow_slope(thrust_n: float, *, disc_area_m2: float, air_density_kgpm3: float, hover_thrust_n: float,
                 pitch_speed_mps: float) -> float:
    """``(1/T) dT/dV_c`` at ``V_c = 0``, 1/(m/s), for a rotor of still-air thrust ``thrust_n``:
    ``-1 / (2 s V_p,h - v_0)`` (``s`` the :func:`rotor_speed_ratio`); at hover ``-1 / (2 V_p,h - v_h)``."""
    s = rotor_speed_ratio(thrust_n, disc_area_m2=disc_area_m2, air_density_kgpm3=air_density_kgpm3,
                          hover_thrust_n=hover_thrust_n, pitch_speed_mps=pitch_speed_mps)
    return -1.0 / (2.0 * s * pitch_speed_mps - hover_induced_velocity(thrust_n, disc_area_m2, air_density_kgpm3))


def disc_area(vehicle: VehicleConfig) -> float:
    """The disc area of each of the model's two rotors, m^2: each stands for half of ``rotor_count`` propellers."""
    return 0.5 * vehicle.rotor_count * math.pi * vehicle.rotor_radius_m ** 2


def hover_inflow_slope(vehicle: VehicleConfig, air_density_kgpm3: float) -> float:
    """The vehicle's :func:`inflow_slope` at hover thrust (``m g / 2`` per rotor), 1/(m/s); 0 without
    ``rotor_inflow``: what a filter's linearised inflow model takes from the scenario."""
    if not vehicle.rotor_inflow:
        return 0.0
    hover = 0.5 * vehicle.mass_kg * vehicle.gravity_mps2
    return inflow_slope(hover, disc_area_m2=disc_area(vehicle), air_density_kgpm3=air_density_kgpm3,
                        hover_thrust_n=hover, pitch_speed_mps=vehicle.rotor_pitch_speed_mps)


def rate_limited_control(command_n: float, act_n: float, rate_nps: float, time_constant_s: float) -> float:
    """The actuator input ``act + clip(command - act, +-rate tau)`` that keeps the lagged thrust's rate
    ``(ctrl - act) / tau`` within ``rate_nps``."""
    step = rate_nps * time_constant_s
    return act_n + min(max(command_n - act_n, -step), step)


def rotor_wrench(theta: float, drag_front_n: float, drag_rear_n: float, dthrust_front_n: float,
                 dthrust_rear_n: float, arm_m: float, height_m: float) -> tuple[float, float, float]:
    """``(f_x, f_z, m_y)``: the world force (N) and the world y moment about the centre of mass (N m, as
    ``xfrc_applied[4]``: positive is nose-down) of forces along body x (drag) and body z (thrust changes) at the
    rotors, body ``(+-arm, height)``: ``m_y = height (D_f + D_r) - arm (dT_f - dT_r)`` (r x F)."""
    s, c = math.sin(theta), math.cos(theta)
    drag, lift = drag_front_n + drag_rear_n, dthrust_front_n + dthrust_rear_n
    return drag * c - lift * s, drag * s + lift * c, height_m * drag - arm_m * (dthrust_front_n - dthrust_rear_n)


class RotorAero:
    """Physics hook of the rotors' effects (module docstring): before each physics step, the rate limit on the
    actuators' input and the rotor drag and inflow forces, returned by :meth:`apply` as a world wrench about the
    centre of mass (``WindForce`` adds it to the drag) or, as the hook of calm air (``__call__``), written into
    ``xfrc_applied``. ``vortex_ring_steps`` counts the physics steps in which a rotor's inflow was clipped.

    The command of a control step is read from ``data.ctrl`` at the step's first physics step, where
    ``TruthWorld.step`` has just written it; with a rate limit ``ctrl`` then carries the limited input."""

    def __init__(self, world: TruthWorld, vehicle: VehicleConfig, *, air_density_kgpm3: float):
        model = world.model
        self._body, self._data = world.body_id, world.data
        self._wrench = world.data.xfrc_applied[self._body]
        self._vx, self._vz, self._vq = world._qvel
        self._pitch = world._qpos[2]
        self._front, self._rear = world._rotors
        lag = vehicle.motor_time_constant_s > 0
        self._act = (int(model.actuator_actadr[self._front]), int(model.actuator_actadr[self._rear])) if lag else None
        self._max = vehicle.max_rotor_thrust_n
        self._substeps = world.substeps
        self._arm, self._height = vehicle.arm_length_m, vehicle.rotor_height_m
        hover = 0.5 * vehicle.mass_kg * vehicle.gravity_mps2
        self.hover_thrust_n = hover
        self.drag_n_per_mps = 0.5 * vehicle.mass_kg * vehicle.rotor_drag_per_s
        self._inv_hover = 1.0 / hover
        self.inflow = vehicle.rotor_inflow
        self.disc_area_m2 = disc_area(vehicle)
        self._c = 2.0 * air_density_kgpm3 * self.disc_area_m2
        self._pitch_speed = vehicle.rotor_pitch_speed_mps
        self._kappa_h = _kappa_h(hover, self._c, self._pitch_speed) if self.inflow else 0.0
        self._rate_step = vehicle.motor_rate_limit_nps * vehicle.motor_time_constant_s  # rate * tau, N
        self._command = (0.0, 0.0)
        self.vortex_ring_steps = 0

    @property
    def rotors(self) -> RotorAero:
        """Itself: the rotors' part of a hook (``WindForce.rotors`` for a hook with wind)."""
        return self

    def sibling(self, world=None) -> RotorAero:
        """The same rotors for another vehicle of the population, ``world`` (its own command and count; the
        rotors read the world they are applied to)."""
        own = copy.copy(self)
        own._command, own.vortex_ring_steps = (0.0, 0.0), 0
        return own

    def apply(self, data: mujoco.MjData, step: int, wind_x: float, wind_z: float) -> tuple[float, float, float]:
        """Limit the actuators' input (with a rate limit) and return the rotors' world wrench ``(f_x, f_z, m_y)`` at
        physics step ``step`` in the world wind ``(wind_x, wind_z)`` (:func:`rotor_wrench`)."""
        front, rear = self._front, self._rear
        ctrl = data.ctrl
        if self._act is not None:
            act = data.act
            t_f, t_r = act[self._act[0]], act[self._act[1]]
            if self._rate_step:
                if step % self._substeps == 0:  # a new command: TruthWorld.step has just written it
                    top = self._max
                    self._command = (min(max(ctrl[front], 0.0), top), min(max(ctrl[rear], 0.0), top))
                lim = self._rate_step
                cmd_f, cmd_r = self._command
                ctrl[front] = t_f + min(max(cmd_f - t_f, -lim), lim)  # rate_limited_control, without its call
                ctrl[rear] = t_r + min(max(cmd_r - t_r, -lim), lim)
        else:
            top = self._max
            t_f, t_r = min(max(ctrl[front], 0.0), top), min(max(ctrl[rear], 0.0), top)
        k, inflow = self.drag_n_per_mps, self.inflow
        if not (k or inflow):
            return 0.0, 0.0, 0.0
        qvel = data.qvel
        theta = data.qpos[self._pitch]
        s, c = math.sin(theta), math.cos(theta)
        ax, az, q = qvel[self._vx] - wind_x, qvel[self._vz] - wind_z, qvel[self._vq]
        drag = d_f = d_r = 0.0
        if k:  # rotor_drag_force of each rotor; v_par is the same for both (one rotor height)
            v_par = ax * c + az * s - q * self._height
            inv = self._inv_hover
            drag = -k * (math.sqrt(t_f * inv if t_f > 0.0 else 0.0) + math.sqrt(t_r * inv if t_r > 0.0 else 0.0)) \
                * v_par
        if inflow:
            w_air, arm = az * c - ax * s, self._arm
            cc, kh, vp = self._c, self._kappa_h, self._pitch_speed
            new_f, clip_f = _inflow(t_f, w_air + q * arm, cc, kh, vp)
            new_r, clip_r = _inflow(t_r, w_air - q * arm, cc, kh, vp)
            d_f, d_r = new_f - t_f, new_r - t_r
            if clip_f or clip_r:
                self.vortex_ring_steps += 1
        lift = d_f + d_r
        return drag * c - lift * s, drag * s + lift * c, self._height * drag - self._arm * (d_f - d_r)

    def __call__(self, data: mujoco.MjData, step: int) -> None:
        fx, fz, my = self.apply(data, step, 0.0, 0.0)
        wrench = self._wrench if data is self._data else data.xfrc_applied[self._body]
        wrench[0], wrench[2], wrench[4] = fx, fz, my


def rotor_aero(world: TruthWorld, vehicle: VehicleConfig, *, air_density_kgpm3: float) -> RotorAero | None:
    """The rotors' hook for ``world``; None when every effect is off (rotor drag, inflow, rate limit), so that such
    a vehicle flies exactly as before (in calm air without a hook, MuJoCo stepping a control step at a time)."""
    if not (vehicle.rotor_drag_per_s or vehicle.rotor_inflow or vehicle.motor_rate_limit_nps):
        return None
    return RotorAero(world, vehicle, air_density_kgpm3=air_density_kgpm3)
