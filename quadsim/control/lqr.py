"""A linear-quadratic regulator about hover, on the analytic model's linearisation (``estimators.model``).

The continuous linearisation at hover (theta = 0, still, F = m g) is discretised with the control step under a
zero-order hold and the discrete Riccati equation solved by scipy; the weights follow Bryson's rule, each the
inverse square of the largest deviation the gains should allow. The state error is taken about the reference:
its position and velocity, and the pitch its acceleration needs (the thrust vector's direction); the reference's
acceleration is fed forward through the thrust and that pitch, and the thrust is divided by the cosine of the
pitch error (tilt compensation). The command is saturated to the rotors' limits
after mixing, keeping the collective (``ClosedLoop.saturate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from estimators.model import QuadrotorParams, jacobian
from quadsim.control.base import ClosedLoop
from quadsim.registry import CONTROLLERS


@dataclass(frozen=True)
class LqrGains:
    """Bryson's-rule weights: the deviation of each state and input that costs as much as any other."""

    position_m: float = 0.1
    velocity_mps: float = 0.5
    pitch_rad: float = 0.5
    rate_rps: float = 3.0
    thrust_n: float = 5.0
    torque_nm: float = 0.5

    def __post_init__(self):
        for name, value in vars(self).items():
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")


def hover_linearisation(mass_kg: float, gravity_mps2: float, inertia_kgm2: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(A, B)`` of ``[p_n, h, u, w, theta, q]`` and ``[F, tau]`` at hover."""
    A = jacobian(np.zeros(6), QuadrotorParams(mass_kg=mass_kg, gravity_mps2=gravity_mps2,
                                              pitch_inertia_kgm2=inertia_kgm2))
    B = np.zeros((6, 2))
    B[3, 0] = -1.0 / mass_kg
    B[5, 1] = 1.0 / inertia_kgm2
    return A, B


def zoh(A: np.ndarray, B: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u`` over ``dt_s``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * dt_s)
    return E[:n, :n], E[:n, n:]


@CONTROLLERS.register("lqr")
class Lqr(ClosedLoop):
    """Discrete LQR about hover: ``[F, tau] = [F_ref, 0] - K (x - x_ref)``, F tilt-compensated."""

    Gains = LqrGains

    def __init__(self, config, gains: LqrGains | None = None, reference=None):
        super().__init__(config, reference)
        self.gains = k = gains or LqrGains()
        self.A, self.B = hover_linearisation(self.mass_kg, self.g, self.inertia_kgm2)
        Ad, Bd = zoh(self.A, self.B, self.dt_s)
        Q = np.diag(1.0 / np.array([k.position_m, k.position_m, k.velocity_mps, k.velocity_mps, k.pitch_rad,
                                    k.rate_rps]) ** 2)
        R = np.diag(1.0 / np.array([k.thrust_n, k.torque_nm]) ** 2)
        P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
        self.K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        self.internal = np.zeros(0)  # no state of its own

    def command(self, t_s: float, estimate: np.ndarray | None) -> np.ndarray:
        if estimate is None:  # before the first estimate: hover
            return self.saturate(self.mass_kg * self.g, 0.0)
        p_n, h, vn, vu, theta, q = self.read(estimate)
        ref = self.reference.at(t_s)
        # the thrust vector that gives the reference's acceleration: its size and its pitch
        north, up = ref.acceleration[0], ref.acceleration[1] + self.g
        theta_ref = math.atan2(-north, up)
        thrust_ref = self.mass_kg * math.hypot(north, up)
        # errors in the hover linearisation's coordinates (u ~ north, w ~ -up at theta = 0)
        error = np.array([p_n - ref.position[0], h - ref.position[1], vn - ref.velocity[0],
                          -(vu - ref.velocity[1]), theta - theta_ref, q])
        thrust, torque = np.array([thrust_ref, 0.0]) - self.K @ error
        # tilt compensation (second order at hover, so the linearisation is unchanged): a vehicle tilted away
        # from the pitch it should have loses cos of that angle of its thrust along the axis it should push
        thrust /= max(math.cos(theta - theta_ref), 0.5)
        return self.saturate(float(thrust), float(torque))
