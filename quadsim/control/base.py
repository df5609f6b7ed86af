"""What the closed-loop controllers share: the vehicle's constants, the reference, reading the estimate and
saturating a command to what the two rotors can give."""

from __future__ import annotations

import math

import numpy as np

from estimators.kernels.compiler import jitable
from quadsim.control.contract import Controller, FeedsForwardDisturbance
from quadsim.control.references import Hold


@jitable
def clip(x: float, low: float, high: float) -> float:
    """``min(max(x, low), high)`` with Python's choice among equals (the first), in compiled code too."""
    y = low if low > x else x
    return high if high < y else y


@jitable
def world_velocity(u: float, w: float, theta: float) -> tuple[float, float]:
    """Body ``(u, w)`` (w positive down) at pitch ``theta`` as world ``(north, up)`` velocity."""
    s, c = math.sin(theta), math.cos(theta)
    return u * c + w * s, u * s - w * c


@jitable
def read_state(p_n: float, h: float, u: float, w: float, theta: float, q: float) -> tuple:
    """``(p_n, h, v_north, v_up, theta, q)`` of a ``[p_n, h, u, w, theta, q]`` estimate; a state the filter does
    not estimate (NaN) is taken as level and still (0), so a position-only filter can still fly."""
    p_n = p_n if math.isfinite(p_n) else 0.0
    h = h if math.isfinite(h) else 0.0
    u = u if math.isfinite(u) else 0.0
    w = w if math.isfinite(w) else 0.0
    theta = theta if math.isfinite(theta) else 0.0
    q = q if math.isfinite(q) else 0.0
    vn, vu = world_velocity(u, w, theta)
    return p_n, h, vn, vu, theta, q


@jitable
def saturate_rotors(thrust_n: float, torque_nm: float, mass_kg: float, g: float, arm_m: float,
                    max_rotor_n: float, torque_priority: float) -> tuple:
    """``(F, tau, saturated)``: what the rotors can give of ``(thrust_n, torque_nm)`` (``ClosedLoop.saturate``)."""
    top = 2.0 * max_rotor_n
    f = clip(thrust_n, 0.0, top) if math.isfinite(thrust_n) else mass_kg * g
    half = 0.5 * f
    diff = 0.5 * torque_nm / arm_m if math.isfinite(torque_nm) else 0.0
    room = max_rotor_n - half if max_rotor_n - half < half else half  # how far each rotor can move from its half
    saturated = f != thrust_n
    if abs(diff) > room:
        if torque_priority > 0.0:
            # the differential kept (up to the most the rotors give at all, one at 0 and one at max), in the share
            # asked, and the collective moved to make room for it
            most = min(abs(diff), 0.5 * max_rotor_n)
            kept = room + torque_priority * (most - room)
            half = clip(half, kept, max_rotor_n - kept)
            f, diff, saturated = 2.0 * half, math.copysign(kept, diff), True
        else:
            diff, saturated = math.copysign(room, diff), True
    return f, 2.0 * arm_m * diff, saturated


class ClosedLoop(Controller, FeedsForwardDisturbance):
    """Base of the closed-loop controllers: ``open_loop`` is False; ``n_saturated`` counts the control steps whose
    command the rotors could not give as asked (see :meth:`saturate`), ``n_steps`` all commands given, both since
    the last :meth:`reset` (the trial resets the controller at the start of every flight). ``internal`` is the
    controller's own state (an integral), a flat array; ``disturbance_accel`` the estimated drag acceleration, when
    the flying filter gives one."""

    open_loop = False
    #: how much of a torque the rotors cannot give around the asked collective is kept by moving the collective
    #: (``saturate``): 0 keeps the collective, 1 the torque (a controller with gains for it reads them)
    torque_priority = 0.0

    def __init__(self, config, reference=None):
        v = config.vehicle
        self.mass_kg, self.g = v.mass_kg, v.gravity_mps2
        self.inertia_kgm2, self.arm_m, self.max_rotor_n = v.pitch_inertia_kgm2, v.arm_length_m, v.max_rotor_thrust_n
        self.dt_s = config.timing.control_step_s
        self.reference = reference if reference is not None else Hold(config.initial_state.p_n,
                                                                      config.initial_state.h)
        self.n_saturated = 0
        self.n_steps = 0
        self.internal = np.zeros(0)
        #: the flying filter's estimate of the drag acceleration [north, up] (m/s^2) after its last update, set by
        #: the trial before each ``command`` when the filter provides one (``disturbance_accel``); None otherwise
        self.disturbance_accel: np.ndarray | None = None

    def reset(self) -> None:
        """Start a new flight: no internal state, no steps counted, no disturbance known."""
        self.internal = np.zeros_like(self.internal)
        self.n_saturated = self.n_steps = 0
        self.disturbance_accel = None

    @property
    def saturation_fraction(self) -> float:
        return self.n_saturated / self.n_steps if self.n_steps else 0.0

    def saturate(self, thrust_n: float, torque_nm: float) -> np.ndarray:
        """``[F, tau]`` the rotors can give, each within ``[0, max_rotor_thrust_n]`` after mixing
        (F = T_f + T_r, tau = l (T_f - T_r)). By default thrust has priority: the collective is kept (clipped to
        ``[0, 2 max]``) and the differential scaled down to fit. With ``torque_priority`` p > 0 the differential
        that does not fit is kept in the share p (at most one rotor at 0 and the other at max) and the collective
        moved to make room for it, as PX4's mixer keeps pitch authority before thrust. Counts the step in
        ``n_saturated`` when either had to change."""
        self.n_steps += 1
        f, torque, saturated = saturate_rotors(thrust_n, torque_nm, self.mass_kg, self.g, self.arm_m,
                                               self.max_rotor_n, self.torque_priority)
        if saturated:
            self.n_saturated += 1
        return np.array([f, torque])

    @staticmethod
    def read(estimate: np.ndarray) -> tuple[float, ...]:
        """``(p_n, h, v_north, v_up, theta, q)`` from a ``[p_n, h, u, w, theta, q]`` estimate (``read_state``)."""
        values = estimate.tolist() if isinstance(estimate, np.ndarray) else estimate  # Python floats, one call
        return read_state(*(float(v) for v in values))
