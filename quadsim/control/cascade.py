"""A cascaded controller with the structure of PX4's multicopter position and attitude controllers.

position (P) -> velocity setpoint (+ the reference's velocity) -> velocity (PI) -> acceleration setpoint (+ the
reference's acceleration, minus ``feed_forward`` times the estimated drag acceleration when the flying filter gives
one) -> thrust vector -> pitch setpoint, within a tilt limit -> pitch (P) -> pitch-rate setpoint -> pitch rate (P)
-> torque.

As in PX4, the thrust vector keeps a minimum upward component (``min_thrust_fraction`` of the weight) and its
horizontal part is cut to the tilt limit, so holding height has priority over moving sideways; the collective is
the thrust vector projected on the vehicle's current thrust axis. The command is saturated to the rotors' limits
after mixing, keeping the collective or, in the share ``torque_priority``, the torque (``ClosedLoop.saturate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from estimators.kernels.compiler import jitable, numba
from quadsim.control.base import ClosedLoop, clip, read_state, saturate_rotors
from quadsim.control.contract import Commands, CommandsTogether
from quadsim.registry import CONTROLLERS


@dataclass(frozen=True)
class CascadeGains:
    """Gains of each loop, fastest innermost (each loop 2-3x faster than the one around it). The inner loops are
    no faster than they need be: a position-only filter's pitch and pitch-rate estimates are noisy, and a stiffer
    rate loop turns that noise into torque saturation without tracking any better."""

    position_p: float = 1.5  # 1/s: velocity setpoint per m of position error
    max_velocity_mps: float = 5.0  # the velocity setpoint's bound on each axis
    velocity_p: float = 4.0  # 1/s: acceleration setpoint per m/s of velocity error
    velocity_i: float = 0.5  # 1/s^2: integral action on the velocity error (rejects a mean wind's drag)
    max_integral_mps2: float = 3.0  # anti-windup: bound on the integral's acceleration
    tilt_max_rad: float = 0.7  # 40 deg
    min_thrust_fraction: float = 0.1  # of the weight: the least upward thrust asked for
    pitch_p: float = 8.0  # 1/s: pitch-rate setpoint per rad of pitch error
    max_rate_rps: float = 4.0  # the pitch-rate setpoint's bound
    rate_p: float = 20.0  # 1/s: angular acceleration (per J) per rad/s of rate error
    # Disturbance feed-forward: the fraction of the flying filter's estimated drag acceleration subtracted from the
    # acceleration setpoint (1: all of it, 0: off). Used only with a filter that estimates it (ekf_wind, ukf_wind).
    feed_forward: float = 1.0
    # Saturation: the share of a torque the rotors cannot give around the asked collective that is kept by moving
    # the collective (``ClosedLoop.saturate``). 0 keeps the collective; 1 keeps the pitch authority first, as PX4's
    # mixer does: with the collective at a rotor limit, keeping it leaves no torque at all, and in gusts that ask
    # for full thrust the pitch then runs past the tilt limit unchecked.
    torque_priority: float = 0.0

    def __post_init__(self):
        for name in ("position_p", "max_velocity_mps", "velocity_p", "tilt_max_rad", "pitch_p", "max_rate_rps",
                     "rate_p", "max_integral_mps2"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not (0 <= self.velocity_i < math.inf):
            raise ValueError(f"velocity_i must be a non-negative finite number, got {self.velocity_i!r}")
        if not self.tilt_max_rad < math.pi / 2:
            raise ValueError(f"tilt_max_rad must be below pi/2 (90 deg), got {self.tilt_max_rad!r}")
        if not 0 <= self.feed_forward <= 1:
            raise ValueError(f"feed_forward must be between 0 and 1, got {self.feed_forward!r}")
        if not 0 <= self.torque_priority <= 1:
            raise ValueError(f"torque_priority must be between 0 and 1, got {self.torque_priority!r}")
        if not 0 < self.min_thrust_fraction < 1:
            raise ValueError(f"min_thrust_fraction must be between 0 and 1, got {self.min_thrust_fraction!r}")


@CONTROLLERS.register("cascade")
class Cascade(ClosedLoop, CommandsTogether):
    """Cascaded position -> pitch and thrust -> pitch rate -> torque control (PX4's structure)."""

    Gains = CascadeGains

    def __init__(self, config, gains: CascadeGains | None = None, reference=None):
        super().__init__(config, reference)
        self.gains = gains or CascadeGains()
        self.internal = np.zeros(2)  # the velocity integral's acceleration [north, up], m/s^2

    def command(self, t_s: float, estimate: np.ndarray | None) -> np.ndarray:
        if estimate is None:  # before the first estimate: hover
            return self.saturate(self.mass_kg * self.g, 0.0)
        ref = self.reference.at(t_s)
        d = self.disturbance_accel
        feed = d is not None and self.gains.feed_forward != 0  # the thrust need not give what the air already gives
        d_n, d_u = (float(d[0]), float(d[1])) if feed else (0.0, 0.0)
        internal = self.internal
        thrust, torque, i_n, i_u = cascade_command(
            *self.read(estimate), float(internal[0]), float(internal[1]), feed, d_n, d_u,
            *ref.position.tolist(), *ref.velocity.tolist(), *ref.acceleration.tolist(), self._gains, self._vehicle)
        self.internal = np.array([i_n, i_u])
        return self.saturate(thrust, torque)

    @classmethod
    def together(cls, controllers: list) -> Commands | None:
        first = controllers[0]
        alike = all(type(c) is cls and c.gains == first.gains and c.reference == first.reference
                    and c._vehicle == first._vehicle and c._rotors == first._rotors for c in controllers)
        return CascadeCommands(controllers) if alike and _commands_compiled is not None else None

    @property
    def torque_priority(self) -> float:
        return self.gains.torque_priority

    @property
    def _rotors(self) -> tuple:
        """``(arm, the most a rotor gives, torque priority)``, as ``saturate_rotors`` reads them."""
        return self.arm_m, self.max_rotor_n, self.torque_priority

    @property
    def _gains(self) -> tuple:
        """The gains in ``cascade_command``'s order."""
        k = self.gains
        return (k.position_p, k.max_velocity_mps, k.velocity_p, k.velocity_i, k.max_integral_mps2, k.tilt_max_rad,
                k.min_thrust_fraction, k.pitch_p, k.max_rate_rps, k.rate_p, k.feed_forward)

    @property
    def _vehicle(self) -> tuple:
        """``(mass, g, pitch inertia, control step)``, as ``cascade_command`` reads them."""
        return self.mass_kg, self.g, self.inertia_kgm2, self.dt_s


@jitable
def cascade_command(p_n, h, vn, vu, theta, q, i_n, i_u, feed, d_n, d_u, ref_n, ref_h, ref_vn, ref_vu, ref_an, ref_au,
                    gains, vehicle):
    """One command of the cascade before saturation, in Python floats (a few operations each: numpy's per-call
    overhead would dominate) and in compiled code alike: ``(thrust, torque, integral north, integral up)`` from the
    world-frame state (``read_state``), the velocity integral, the drag acceleration to feed forward (``feed``), the
    reference's position, velocity and acceleration ``[north, up]``, the gains (``Cascade._gains``) and the vehicle
    (``Cascade._vehicle``)."""
    (position_p, v_max, velocity_p, velocity_i, i_max, tilt_max, min_thrust_fraction, pitch_p, max_rate, rate_p,
     feed_forward) = gains
    mass, g, inertia, dt = vehicle
    gain_i = velocity_i * dt
    a_n, i_n = _axis(p_n, vn, i_n, d_n, ref_n, ref_vn, ref_an, feed, position_p, v_max, velocity_p, gain_i, i_max,
                     feed_forward)
    a_u, i_u = _axis(h, vu, i_u, d_u, ref_h, ref_vu, ref_au, feed, position_p, v_max, velocity_p, gain_i, i_max,
                     feed_forward)
    # thrust per unit mass in world (north, up); its direction is (-sin theta, cos theta)
    least = min_thrust_fraction * g
    up = least if least > a_u + g else a_u + g
    side = math.tan(tilt_max) * up
    north = clip(a_n, -side, side)
    theta_sp = math.atan2(-north, up)
    thrust = mass * (-north * math.sin(theta) + up * math.cos(theta))
    q_sp = clip(pitch_p * (theta_sp - theta), -max_rate, max_rate)
    torque = inertia * rate_p * (q_sp - q)
    return thrust, torque, i_n, i_u


@jitable
def _axis(x, v, integral, d, ref_x, ref_v, ref_a, feed, position_p, v_max, velocity_p, gain_i, i_max, feed_forward):
    """The position and velocity loops of one axis: ``(acceleration setpoint, velocity integral)``."""
    v_sp = clip(position_p * (ref_x - x) + ref_v, -v_max, v_max)
    error = v_sp - v
    integral = clip(integral + gain_i * error, -i_max, i_max)
    a = velocity_p * error + integral + ref_a
    if feed:
        a = a - feed_forward * d
    return a, integral


def _commands(rows, estimates, has_estimate, internal, feed, disturbance, ref, gains, vehicle, rotors, out, tally):
    """``Cascade.command`` and ``ClosedLoop.saturate`` of each vehicle of ``rows``, with the same functions in the
    same order: row i of ``estimates`` (where ``has_estimate``; else hover), of the integrals ``internal`` (updated)
    and of the drag accelerations (where ``feed``), the reference ``ref`` (its position, velocity and acceleration,
    north then up) shared; the command into ``out``'s row i and ``[saturated, steps]`` counted in ``tally``'s."""
    mass, g = vehicle[0], vehicle[1]
    arm, max_rotor, torque_priority = rotors
    for i in rows:
        if has_estimate[i]:
            p_n, h, vn, vu, theta, q = read_state(estimates[i, 0], estimates[i, 1], estimates[i, 2],
                                                  estimates[i, 3], estimates[i, 4], estimates[i, 5])
            thrust, torque, i_n, i_u = cascade_command(p_n, h, vn, vu, theta, q, internal[i, 0], internal[i, 1],
                                                       feed[i], disturbance[i, 0], disturbance[i, 1], ref[0], ref[1],
                                                       ref[2], ref[3], ref[4], ref[5], gains, vehicle)
            internal[i, 0] = i_n
            internal[i, 1] = i_u
        else:  # before the first estimate: hover
            thrust, torque = mass * g, 0.0
        f, tau, saturated = saturate_rotors(thrust, torque, mass, g, arm, max_rotor, torque_priority)
        out[i, 0] = f
        out[i, 1] = tau
        tally[i, 1] += 1
        if saturated:
            tally[i, 0] += 1


_commands_compiled = numba.njit(cache=True)(_commands) if numba is not None else None


class CascadeCommands(Commands):
    """The commands of cascades alike (``Cascade.together``) in one compiled call (``_commands``); their integrals
    and counts are kept here during the flight and handed back to each controller at its end (``finish``)."""

    def __init__(self, controllers: list):
        first = self.first = controllers[0]
        self.controllers, n = controllers, len(controllers)
        self.internal = np.array([c.internal for c in controllers], dtype=float).reshape(n, 2)
        self.tally = np.array([[c.n_saturated, c.n_steps] for c in controllers], dtype=np.int64)
        self.estimates, self.has_estimate = np.zeros((n, 6)), np.zeros(n, dtype=bool)
        self.feed, self.disturbance = np.zeros(n, dtype=bool), np.zeros((n, 2))
        self.out = np.zeros((n, 2))
        self.fed = first.gains.feed_forward != 0
        self.constants = (first._gains, first._vehicle, first._rotors)
        self._flying, self._rows = None, None

    def commands(self, t_s, estimates, flying):
        if flying is not self._flying:  # the loop's list changes only when a vehicle stops
            self._flying, self._rows = flying, np.array(flying, dtype=np.int64)
        has, feed = self.has_estimate, self.feed
        for i in flying:
            estimate = estimates[i]
            has[i] = estimate is not None
            if estimate is not None:
                self.estimates[i] = estimate
            if self.fed:
                d = self.controllers[i].disturbance_accel
                feed[i] = d is not None
                if d is not None:
                    self.disturbance[i] = d
        ref = self.first.reference.at(t_s)
        reference = (*ref.position.tolist(), *ref.velocity.tolist(), *ref.acceleration.tolist())
        _commands_compiled(self._rows, self.estimates, has, self.internal, feed, self.disturbance, reference,
                           *self.constants, self.out, self.tally)
        return self.out

    def finish(self):
        for c, internal, (saturated, steps) in zip(self.controllers, self.internal, self.tally.tolist()):
            c.internal = internal.copy()
            c.n_saturated, c.n_steps = saturated, steps
