"""The paper's analytic longitudinal quadrotor model (Elgohary et al., eq. 4, Sec. III-C).

State ``x = [p_n, h, u, w, theta, q]`` (m, m, m/s, m/s, rad, rad/s): north position, altitude, forward and
downward body velocity (Beard & McLain body frame, z down), pitch angle (nose-up positive) and pitch rate.
Input ``u = [F, tau]`` (N, N m): total thrust along the body -z axis and pitching torque.

One correction to the paper (see ``SPEC.md`` section 1): the paper's g(x) puts -F/m on the u' row, so that
F = m g cannot hover. Thrust acts along the body z axis, so it enters w'::

    p_n'   = u cos(theta) + w sin(theta)
    h'     = u sin(theta) - w cos(theta)
    u'     = -q w - g sin(theta)
    w'     =  q u + g cos(theta) - F / m
    theta' = q
    q'     = tau / J_y

Every function takes an optional leading batch axis: ``x`` of shape ``(..., 6)`` and ``u`` of shape ``(2,)`` or
``(..., 2)`` broadcast against it (particles and GA populations use this).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

N_X = 6
N_Z = 2
STATE_NAMES = ("p_n", "h", "u", "w", "theta", "q")
MEASUREMENT_NAMES = ("p_n", "h")

#: Measurement Jacobian H_k (paper Sec. III-C): the position is measured directly.
H = np.zeros((N_Z, N_X))
H[0, 0] = H[1, 1] = 1.0
H.setflags(write=False)


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical constants of the analytic model (paper Sec. III-A)."""

    mass_kg: float = 1.5
    gravity_mps2: float = 9.81
    pitch_inertia_kgm2: float = 0.057

    def hover_input(self) -> np.ndarray:
        """``(2,)`` input ``[m g, 0]`` that holds the vehicle still."""
        return np.array([self.mass_kg * self.gravity_mps2, 0.0])


def f(x: np.ndarray, u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Time derivative ``x'`` of the state, shape like ``x``."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    _, _, vu, vw, th, q = np.moveaxis(x, -1, 0)
    thrust, torque = np.moveaxis(u, -1, 0)
    s, c = np.sin(th), np.cos(th)
    g = params.gravity_mps2
    xdot = np.empty(np.broadcast_shapes(x.shape, u.shape[:-1] + (N_X,)))
    xdot[..., 0] = vu * c + vw * s
    xdot[..., 1] = vu * s - vw * c
    xdot[..., 2] = -q * vw - g * s
    xdot[..., 3] = q * vu + g * c - thrust / params.mass_kg
    xdot[..., 4] = q
    xdot[..., 5] = torque / params.pitch_inertia_kgm2
    return xdot


def jacobian(x: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Continuous Jacobian ``A = df/dx`` (paper's F_k, Sec. III-C), shape ``(..., 6, 6)``.

    The input enters linearly and does not depend on the state, so A does not depend on u.
    """
    x = np.asarray(x, dtype=float)
    _, _, vu, vw, th, q = np.moveaxis(x, -1, 0)
    s, c = np.sin(th), np.cos(th)
    g = params.gravity_mps2
    A = np.zeros(x.shape[:-1] + (N_X, N_X))
    A[..., 0, 2] = c
    A[..., 0, 3] = s
    A[..., 0, 4] = -vu * s + vw * c
    A[..., 1, 2] = s
    A[..., 1, 3] = -c
    A[..., 1, 4] = vu * c + vw * s
    A[..., 2, 3] = -q
    A[..., 2, 4] = -g * c
    A[..., 2, 5] = -vw
    A[..., 3, 2] = q
    A[..., 3, 4] = -g * s
    A[..., 3, 5] = vu
    A[..., 4, 5] = 1.0
    return A


def _rk4_step(pn, hh, vu, vw, th, q, thrust, torque, h, params, sin, cos):
    """One classical RK4 step of ``f`` written out per state row (scalars or equal-shape arrays).

    The same arithmetic as RK4 on ``f`` (stage k_i, weights 1 2 2 1), arranged for speed:

    * the pitch pair (theta' = q, q' = tau/J_y) is linear with constant input, so its stage values are exact
      closed forms: q_2 = q_3 = q + h a/2, q_4 = q + h a (a = tau/J_y), theta_2 = theta + h q/2,
      theta_3 = theta + e, theta_4 = theta + 2 e with e = h q_2 / 2;
    * the four stage angles need only two sin/cos pairs: sin/cos(theta) and sin/cos(e) give theta_3 and
      theta_4 by the angle-addition formulas, and theta_2 = theta_3 - h^2 a / 4 (a per-input constant).

    Results equal the textbook RK4 of ``f`` to rounding (~1e-16 relative); trigonometric calls dominate
    the cost for particle clouds, so this halves them.
    """
    g = params.gravity_mps2
    a = torque / params.pitch_inertia_kgm2
    fm = thrust / params.mass_kg
    h2 = 0.5 * h
    q2 = q + h2 * a  # = q_3
    q4 = q + h * a
    e = h2 * q2
    c = 0.25 * h * h * a  # theta_3 - theta_2
    s1, c1 = sin(th), cos(th)
    se, ce = sin(e), cos(e)
    s3 = s1 * ce + c1 * se
    c3 = c1 * ce - s1 * se
    s4 = s3 * ce + c3 * se
    c4 = c3 * ce - s3 * se
    sc, cc = sin(c), cos(c)
    s2 = s3 * cc - c3 * sc
    c2 = c3 * cc + s3 * sc
    # stage 1
    ku1 = -(q * vw) - g * s1
    kw1 = q * vu + g * c1 - fm
    kp = vu * c1 + vw * s1
    kh = vu * s1 - vw * c1
    # stage 2
    u_s = vu + h2 * ku1
    w_s = vw + h2 * kw1
    ku2 = -(q2 * w_s) - g * s2
    kw2 = q2 * u_s + g * c2 - fm
    kp2 = u_s * c2 + w_s * s2
    kh2 = u_s * s2 - w_s * c2
    # stage 3
    u_s = vu + h2 * ku2
    w_s = vw + h2 * kw2
    ku3 = -(q2 * w_s) - g * s3
    kw3 = q2 * u_s + g * c3 - fm
    kp2 = kp2 + (u_s * c3 + w_s * s3)
    kh2 = kh2 + (u_s * s3 - w_s * c3)
    # stage 4
    u_s = vu + h * ku3
    w_s = vw + h * kw3
    ku4 = -(q4 * w_s) - g * s4
    kw4 = q4 * u_s + g * c4 - fm
    kp = kp + (u_s * c4 + w_s * s4)
    kh = kh + (u_s * s4 - w_s * c4)
    h6 = h / 6.0
    return (
        pn + h6 * (kp + 2.0 * kp2),
        hh + h6 * (kh + 2.0 * kh2),
        vu + h6 * (ku1 + 2.0 * (ku2 + ku3) + ku4),
        vw + h6 * (kw1 + 2.0 * (kw2 + kw3) + kw4),
        th + h6 * (q + 4.0 * q2 + q4),
        q + h * a,
    )


def propagate(x: np.ndarray, u: np.ndarray, dt_s: float, params: QuadrotorParams, *, substeps: int = 1) -> np.ndarray:
    """State after ``dt_s`` seconds with ``u`` held constant: classical RK4 in ``substeps`` equal steps.

    ``x`` is ``(..., 6)``, ``u`` is ``(2,)`` or ``(..., 2)``; the result has the broadcast shape ``(..., 6)``.
    A batch is computed on contiguous state rows (``(6, ...)`` layout inside), so a batched result is a
    view with the state axis last but not necessarily C-contiguous; a ``(6,)`` state with a ``(2,)`` input
    takes a scalar path (Python floats, same arithmetic, bit-identical to the batched path).
    """
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    h = dt_s / substeps
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape == (N_X,) and u.shape == (2,):
        rows = x.tolist()
        thrust, torque = u.tolist()
        for _ in range(substeps):
            rows = _rk4_step(*rows, thrust, torque, h, params, math.sin, math.cos)
        return np.array(rows)
    shape = np.broadcast_shapes(x.shape, u.shape[:-1] + (N_X,))
    # state rows, contiguous when x is (6, N)-ordered in memory (the particle filter's layout)
    rows = np.moveaxis(x, -1, 0)
    if not rows[0].flags.c_contiguous:
        rows = np.ascontiguousarray(rows)
    thrust, torque = np.moveaxis(u, -1, 0)
    for _ in range(substeps):
        rows = _rk4_step(*rows, thrust, torque, h, params, np.sin, np.cos)
    out = np.empty((N_X,) + shape[:-1])
    for i, r in enumerate(rows):
        out[i] = r
    return np.moveaxis(out, 0, -1)


def transition_matrix(x: np.ndarray, dt_s: float, params: QuadrotorParams) -> np.ndarray:
    """Discrete transition ``Phi ~ expm(A dt)`` of the Jacobian at ``x``, shape ``(..., 6, 6)``.

    Fourth-order Taylor series: exactly what one RK4 step does to a linear system, so the EKF's covariance
    propagation matches its RK4 mean propagation to the same order. Cheap and batchable (no expm call).
    """
    Ad = jacobian(x, params) * dt_s
    eye = np.eye(N_X)
    term = Ad
    Phi = eye + Ad
    for k in (2, 3, 4):
        term = term @ Ad / k
        Phi = Phi + term
    return Phi


def measure(x: np.ndarray) -> np.ndarray:
    """Noise-free measurement ``h(x) = [p_n, h]``, shape ``(..., 2)``."""
    return np.asarray(x)[..., :N_Z]


@dataclass(frozen=True)
class QuadrotorModel:
    """The analytic model bound to a filter step: what every filter in ``estimators`` propagates.

    A process model is anything with ``propagate(x, u)`` (batched), ``transition_matrix(x, u)`` (the discrete
    Jacobian, for the EKF), the linear measurement matrix ``H`` and the step ``dt_s``; tests swap in a linear one.
    """

    params: QuadrotorParams = QuadrotorParams()
    dt_s: float = 0.01
    substeps: int = 1

    @property
    def H(self) -> np.ndarray:
        return H

    def propagate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return propagate(x, u, self.dt_s, self.params, substeps=self.substeps)

    def transition_matrix(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return transition_matrix(x, self.dt_s, self.params)
