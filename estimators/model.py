"""The paper's analytic longitudinal quadrotor model (Elgohary et al., eq. 4, Sec. III-C).

State ``x = [p_n, h, u, w, theta, q]`` (m, m, m/s, m/s, rad, rad/s): north position, altitude, forward and
downward body velocity (Beard & McLain body frame, z down), pitch angle (nose-up positive) and pitch rate.
Input ``u = [F, tau]`` (N, N m): total thrust and pitching torque (nose-up positive). The thrust acts along the
body z axis and pushes the vehicle up, towards body -z (body z points down): it accelerates w by -F/m.

One correction to the paper (``docs/reference.md``): the paper's g(x) puts -F/m on the u' row, so that
F = m g cannot hover. Thrust acts along the body z axis, so it enters w' with a minus sign::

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
import threading
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from . import kernels
from .kernels import rk4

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


# RK4 of ``f``, written out for speed (``propagate`` is the particle filter's inner loop).
#
# The arithmetic is classical RK4 on ``f`` (stages k_1..k_4, weights 1 2 2 1), arranged so that:
# * the pitch pair (theta' = q, q' = tau/J_y) is linear with a constant input, so its stage values have closed
#   forms: q_2 = q_3 = q + h a/2 and q_4 = q + h a (a = tau/J_y); theta_2 = theta + h q/2, theta_3 = theta + e,
#   theta_4 = theta + 2 e with e = h q_2/2;
# * the four stage angles then need the sine and cosine of two angles only: theta and e give theta_3 and
#   theta_4 by angle addition, and theta_2 = theta_3 - h^2 a/4 (one angle per input);
# * sin and cos come from one tangent of the half angle, t = tan(x/2): sin x = 2t/(1+t^2),
#   cos x = (1-t^2)/(1+t^2) (numpy's tan is vectorised, its sin and cos are not);
# * the u-derivative is carried negated, nk_u = q w + g sin(theta) = -u' (negation is exact).
# Results equal textbook RK4 of ``f`` to rounding. ``_rk4_step`` (one state, Python floats, the stages of
# ``estimators.kernels.rk4``) and ``_rk4_step_rows`` (arrays, ``out=`` everywhere) perform the same floating-point operations in
# the same order with the same numpy transcendental functions, so batched and single results are
# bit-identical.


def _half_tan(x):
    """tan(x/2) as a Python float, the operation of the ``sincos`` inside ``_rk4_step_rows``."""
    return float(np.tan(0.5 * x))


def _rk4_step(pn, hh, vu, vw, th, q, thrust, torque, h, params):
    """One RK4 step for one state given as Python floats; returns the new state as a tuple. The stages are
    ``estimators.kernels.rk4``'s (the compiled kernels' own arithmetic, here on Python floats)."""
    a = torque / params.pitch_inertia_kgm2
    fm = thrust / params.mass_kg
    h2 = 0.5 * h
    e = (q + h2 * a) * h2
    c = 0.25 * h * h * a  # theta_3 - theta_2
    stage = rk4.stages(q, _half_tan(th), _half_tan(e), a, h, float(np.sin(c)), float(np.cos(c)))
    return rk4.step(pn, hh, vu, vw, th, stage, h, params.gravity_mps2, fm) + (q + h * a,)


_N_WORK = 27
_SMALL_BATCH = 16  # at most this many states under inputs of their own: one Python-float step each
_workspace = threading.local()


def _work(shape: tuple) -> np.ndarray:
    """Per-thread scratch ``(_N_WORK,) + shape``, kept between calls: fresh temporaries on every step
    would cost page faults out of proportion to the step's arithmetic."""
    cache = getattr(_workspace, "arrays", None)
    if cache is None:
        cache = _workspace.arrays = {}
    w = cache.pop(shape, None)
    if w is None:
        w = np.empty((_N_WORK,) + shape)
        if len(cache) >= 4:  # a few batch shapes (filters, GA populations) reuse theirs every step
            cache.pop(next(iter(cache)))
    cache[shape] = w  # most recently used last
    return w


def _rk4_step_rows(X, thrust, torque, h, params, out):
    """``_rk4_step`` on state rows ``X`` (6, ...) into ``out`` (6, ...); ``thrust``, ``torque`` scalars or
    arrays broadcasting against a row. Same operations in the same order as ``_rk4_step``."""
    pn, hh, vu, vw, th, q = X
    g = params.gravity_mps2
    a = torque / params.pitch_inertia_kgm2
    fm = thrust / params.mass_kg
    h2 = 0.5 * h
    w = _work(out.shape[1:])
    q2, q4, e, s1, c1, se, ce, s2, c2, s3, c3, s4, c4, t, t2, u_s, w_s = w[:17]
    k1 = w[17:21]  # stage-1 derivatives (k_pn, k_h, -k_u, k_w)
    k23 = w[21:25]  # stage 2, then stage 2 + stage 3
    np.add(q, h2 * a, out=q2)
    np.add(q, h * a, out=q4)
    np.multiply(q2, h2, out=e)
    c = 0.25 * h * h * a

    def sincos(x, s_out, c_out):  # kernels.rk4's _sincos of _half_tan(x); t2 ends up holding 1/(1 + t^2)
        np.multiply(x, 0.5, out=t)
        np.tan(t, out=t)
        np.multiply(t, t, out=c_out)
        np.add(c_out, 1.0, out=t2)
        np.divide(1.0, t2, out=t2)
        np.add(t, t, out=s_out)
        s_out *= t2
        np.subtract(1.0, c_out, out=c_out)
        c_out *= t2

    def lin(res, x1, y1, x2, y2, sign):
        """res = x1*y1 + x2*y2 (sign > 0) or x1*y1 - x2*y2."""
        np.multiply(x1, y1, out=res)
        np.multiply(x2, y2, out=t)
        if sign > 0:
            res += t
        else:
            res -= t

    sincos(th, s1, c1)
    sincos(e, se, ce)
    lin(s3, s1, ce, c1, se, +1)
    lin(c3, c1, ce, s1, se, -1)
    lin(s4, s3, ce, c3, se, +1)
    lin(c4, c3, ce, s3, se, -1)
    sc, cc = np.sin(c), np.cos(c)
    lin(s2, s3, cc, c3, sc, -1)
    lin(c2, c3, cc, s3, sc, +1)
    uu, ww = vu, vw
    k_last = (w[25], w[26], out[2], out[3])  # stages 3 and 4 (out[2:4] is free until the end)
    stages = ((q, s1, c1, h2), (q2, s2, c2, h2), (q2, s3, c3, h), (q4, s4, c4, 0.0))
    for i, (q_s, s_s, c_s, step) in enumerate(stages):
        kp, kh, nku, kw = k1 if i == 0 else k23 if i == 1 else k_last
        lin(nku, q_s, ww, s_s, g, +1)
        lin(kw, q_s, uu, c_s, g, +1)
        kw -= fm
        lin(kp, uu, c_s, ww, s_s, +1)
        lin(kh, uu, s_s, ww, c_s, -1)
        if i == 2:
            for j in range(4):
                k23[j] += k_last[j]
        if i < 3:
            np.multiply(nku, step, out=u_s)
            np.subtract(vu, u_s, out=u_s)
            np.multiply(kw, step, out=w_s)
            w_s += vw
            uu, ww = u_s, w_s
    h6 = h / 6.0
    for j in range(4):
        acc = k23[j]
        acc *= 2.0
        acc += k1[j]
        acc += k_last[j]
        acc *= h6
        if j == 2:
            np.subtract(vu, acc, out=out[2])
        else:
            np.add(X[j], acc, out=out[j])
    np.multiply(q2, 4.0, out=t)
    t += q
    t += q4
    t *= h6
    np.add(th, t, out=out[4])
    np.add(q, h * a, out=out[5])
    return out


def propagate(x: np.ndarray, u: np.ndarray, dt_s: float, params: QuadrotorParams, *, substeps: int = 1) -> np.ndarray:
    """State after ``dt_s`` seconds with ``u`` held constant: classical RK4 in ``substeps`` equal steps.

    ``x`` is ``(..., 6)``, ``u`` is ``(2,)`` or ``(..., 2)``; the result has the broadcast shape ``(..., 6)``.
    A large batch is computed on contiguous state rows (a ``(6, ...)`` array inside), and the result is a view
    of that array with the state axis last: correct values, but not C-contiguous (copy it if you need that).
    Passing ``x`` as such a view (e.g. ``X.T`` of a C-contiguous ``(6, N)`` array) avoids a transpose copy.
    A batch under one input (the UKF's sigma points, a population's states under one command) goes through the
    particle filter's compiled step when numba is there (``estimators.kernels``), and so does a batch of states
    under inputs of their own (a population of flights). Every path performs the same
    floating-point operations: batched, compiled and one-at-a-time results are identical.
    """
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    h = dt_s / substeps
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape == (N_X,) and u.shape == (2,):
        state = x.tolist()
        thrust, torque = u.tolist()
        for _ in range(substeps):
            state = _rk4_step(*state, thrust, torque, h, params)
        return np.array(state)
    shape = np.broadcast_shapes(x.shape, u.shape[:-1] + (N_X,))
    if kernels.AVAILABLE and u.shape == (2,):
        # one input for every state (the UKF's sigma points, a population's under one command): the compiled kernel,
        # the same operations (``estimators.kernels``), far cheaper than ~130 array operations on a few hundred states
        return _compiled_steps(np.broadcast_to(x, shape), u, h, params, substeps)
    if kernels.AVAILABLE and len(shape) >= 2 and u.ndim >= 2:
        # states under inputs of their own (a population of flights, one command each, or its sigma points under
        # their member's command): one compiled pass
        xs = np.broadcast_to(x, shape).reshape(-1, N_X)
        us = np.broadcast_to(u, shape[:-1] + (2,)).reshape(-1, 2)
        return _compiled_steps_each(xs, us, h, params, substeps).reshape(shape)
    if math.prod(shape[:-1]) <= _SMALL_BATCH:
        # a few states: per-call overhead of ~130 array operations dominates, so one Python-float step per state
        xs = np.broadcast_to(x, shape).reshape(-1, N_X)
        us = np.broadcast_to(u, shape[:-1] + (2,)).reshape(-1, 2)
        return np.array([propagate(xi, ui, dt_s, params, substeps=substeps) for xi, ui in zip(xs, us)]
                        ).reshape(shape)
    rows = np.moveaxis(np.broadcast_to(x, shape), -1, 0)
    if not rows[0].flags.c_contiguous:
        rows = np.ascontiguousarray(rows)
    thrust, torque = np.moveaxis(u, -1, 0)
    for _ in range(substeps):
        rows = _rk4_step_rows(rows, thrust, torque, h, params, np.empty((N_X,) + shape[:-1]))
    return np.moveaxis(rows, 0, -1)


def _compiled_steps(x: np.ndarray, u: np.ndarray, h: float, params: QuadrotorParams, substeps: int) -> np.ndarray:
    """``substeps`` RK4 steps of ``h`` of the states ``x`` (..., 6) under one input ``u`` by the particle filter's
    compiled step (``kernels.quadrotor_step``, without noise): the numbers of ``_rk4_step_rows`` bit for bit."""
    rows = x.reshape(-1, N_X)
    n = rows.shape[0]
    X = np.empty((N_X, 1, n))
    X[:, 0, :] = rows.T
    thrust, torque = float(u[0]), float(u[1])
    inertia = params.pitch_inertia_kgm2
    c = 0.25 * h * h * (torque / inertia)
    sc, cc = float(np.sin(c)), float(np.cos(c))  # as _rk4_step
    t1, te, still, no_std = np.empty((1, n)), np.empty((1, n)), np.zeros((N_X, n)), np.zeros((N_X, 1))
    for _ in range(substeps):
        kernels.half_angle_tangents(X[4], X[5], torque, h, inertia, t1, te)
        out = np.empty_like(X)
        kernels.quadrotor_step(X, t1, te, still, no_std, out, thrust, torque, h, params.gravity_mps2,
                               params.mass_kg, inertia, sc, cc)
        X = out
    return X[:, 0, :].T.reshape(x.shape)


def _compiled_steps_each(x: np.ndarray, u: np.ndarray, h: float, params: QuadrotorParams,
                         substeps: int) -> np.ndarray:
    """``substeps`` RK4 steps of ``h`` of the states ``x`` (n, 6), state i under ``u[i]``, by
    ``kernels.quadrotor_step_each``: ``_rk4_step``'s operations (numpy's tan, sin and cos of each state's angles),
    so each state's numbers are its own single step's bit for bit."""
    X = np.ascontiguousarray(x.T)
    thrust, torque = np.ascontiguousarray(u[:, 0]), np.ascontiguousarray(u[:, 1])
    inertia = params.pitch_inertia_kgm2
    a = torque / inertia
    h2 = 0.5 * h
    c = 0.25 * h * h * a
    sc, cc = np.sin(c), np.cos(c)  # as _rk4_step's float(np.sin(c)), per state
    for _ in range(substeps):
        t1 = np.tan(0.5 * X[4])
        te = np.tan(0.5 * ((X[5] + h2 * a) * h2))
        out = np.empty_like(X)
        kernels.quadrotor_step_each(X, t1, te, thrust, torque, out, h, params.gravity_mps2, params.mass_kg,
                                    inertia, sc, cc)
        X = out
    return X.T


def transition_matrix(x: np.ndarray, dt_s: float, params: QuadrotorParams) -> np.ndarray:
    """Discrete transition ``Phi ~ expm(A dt)`` of the Jacobian at ``x``, shape ``(..., 6, 6)``.

    Fourth-order Taylor series: exactly what one RK4 step does to a linear system, so the EKF's covariance
    propagation matches its RK4 mean propagation to the same order. Cheap and batchable (no expm call).
    """
    return taylor_transition(jacobian(x, params) * dt_s)


def taylor_transition(Ad: np.ndarray) -> np.ndarray:
    """``I + Ad + Ad^2/2 + Ad^3/6 + Ad^4/24`` of ``Ad = A dt`` ``(..., n, n)``: expm(A dt) to the order of RK4."""
    term = Ad
    Phi = np.eye(Ad.shape[-1]) + Ad
    for k in (2, 3, 4):
        term = term @ Ad / k
        Phi = Phi + term
    return Phi


def rk4_step(derivative, x: np.ndarray, h: float) -> np.ndarray:
    """One textbook RK4 step of ``x' = derivative(s, x)``, ``s`` the stage's time offset (0, h/2, h/2, h).

    The reference form of the step ``propagate`` performs (its fast paths equal it to rounding); models whose
    dynamics extend ``f`` (the wind-augmented model, ``estimators.wind``) integrate with it.
    """
    h2 = 0.5 * h
    k1 = derivative(0.0, x)
    k2 = derivative(h2, x + h2 * k1)
    k3 = derivative(h2, x + h2 * k2)
    k4 = derivative(h, x + h * k3)
    return x + (h / 6.0) * (((k1 + 2.0 * (k2 + k3)) + k4))



@dataclass(frozen=True)
class QuadrotorModel:
    """The analytic model bound to a filter step: what every filter in ``estimators`` propagates.

    A process model is anything with ``propagate(x, u)`` (batched), ``transition_matrix(x, u)`` (the discrete
    Jacobian, for the EKF), the step ``dt_s`` and optionally ``state_names``; tests swap in a linear one. ``H``
    is the position sensor's matrix (what ``estimators.measurement.position_measurement`` reads); the filters
    take their sensors from the measurements, not from the model.
    """

    state_names: ClassVar[tuple[str, ...]] = STATE_NAMES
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
