"""A cascaded controller with the structure of PX4's multicopter position and attitude controllers.

position (P) -> velocity setpoint (+ the reference's velocity) -> velocity (PI) -> acceleration setpoint (+ the
reference's acceleration, minus ``feed_forward`` times the estimated drag acceleration when the flying filter gives
one) -> thrust vector -> pitch setpoint, within a tilt limit -> pitch (P) -> pitch-rate setpoint -> pitch rate (P)
-> torque.

As in PX4, the thrust vector keeps a minimum upward component (``min_thrust_fraction`` of the weight) and its
horizontal part is cut to the tilt limit, so holding height has priority over moving sideways; the collective is
the thrust vector projected on the vehicle's current thrust axis. The command is saturated to the rotors' limits
after mixing, keeping the collective (``ClosedLoop.saturate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim.control.base import ClosedLoop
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
        if not 0 < self.min_thrust_fraction < 1:
            raise ValueError(f"min_thrust_fraction must be between 0 and 1, got {self.min_thrust_fraction!r}")


@CONTROLLERS.register("cascade")
class Cascade(ClosedLoop):
    """Cascaded position -> pitch and thrust -> pitch rate -> torque control (PX4's structure)."""

    Gains = CascadeGains

    def __init__(self, config, gains: CascadeGains | None = None, reference=None):
        super().__init__(config, reference)
        self.gains = gains or CascadeGains()
        self.internal = np.zeros(2)  # the velocity integral's acceleration [north, up], m/s^2

    def command(self, t_s: float, estimate: np.ndarray | None) -> np.ndarray:
        if estimate is None:  # before the first estimate: hover
            return self.saturate(self.mass_kg * self.g, 0.0)
        k, g = self.gains, self.g
        p_n, h, vn, vu, theta, q = self.read(estimate)
        ref = self.reference.at(t_s)
        # per axis [north, up] in Python floats (a few operations each: numpy's per-call overhead would dominate)
        v_max, i_max, gain_i = k.max_velocity_mps, k.max_integral_mps2, k.velocity_i * self.dt_s
        d = self.disturbance_accel
        feed = d is not None and k.feed_forward  # the thrust need not give what the air already gives
        a_sp, internal = [], []
        for axis, x, v in ((0, p_n, vn), (1, h, vu)):
            v_sp = min(max(k.position_p * (float(ref.position[axis]) - x) + float(ref.velocity[axis]), -v_max), v_max)
            error = v_sp - v
            i = min(max(float(self.internal[axis]) + gain_i * error, -i_max), i_max)
            a = k.velocity_p * error + i + float(ref.acceleration[axis])
            a_sp.append(a - k.feed_forward * float(d[axis]) if feed else a)
            internal.append(i)
        self.internal = np.array(internal)
        # thrust per unit mass in world (north, up); its direction is (-sin theta, cos theta)
        up = max(a_sp[1] + g, k.min_thrust_fraction * g)
        side = math.tan(k.tilt_max_rad) * up
        north = min(max(a_sp[0], -side), side)
        theta_sp = math.atan2(-north, up)
        thrust = self.mass_kg * (-north * math.sin(theta) + up * math.cos(theta))
        q_sp = min(max(k.pitch_p * (theta_sp - theta), -k.max_rate_rps), k.max_rate_rps)
        torque = self.inertia_kgm2 * k.rate_p * (q_sp - q)
        return self.saturate(thrust, torque)
