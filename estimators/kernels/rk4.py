"""The quadrotor's RK4 step, compiled: one copy of the stage arithmetic (the model derivative and the RK4
combination) for every kernel that steps the vehicle (``quadrotor_step`` here, ``rbpf_quadrotor_predict`` in
``estimators.kernels.rbpf``).

The operations are those of ``estimators.model._rk4_step_rows``, in its order: the pitch pair's stage values in
closed form, the four stage angles' sines and cosines from two half-angle tangents by angle addition, the
u-derivative carried negated. The two tangents per particle come from numpy's vectorised ``tan``
(``half_angle_tangents``: ``t1 = tan(theta / 2)``, ``te = tan(e / 2)``), so the results equal the numpy path bit
for bit. The stage helpers are plain Python functions, inlined into each kernel that calls them (a kernel's loop
compiles as one body) and called as they are by the one-state step ``estimators.model._rk4_step``.
"""

from __future__ import annotations

import numpy as np

from .compiler import AVAILABLE, numba

if AVAILABLE:
    import numba.extending


def half_angle_tangents(theta: np.ndarray, q: np.ndarray, torque: float, h: float, inertia: float, t1: np.ndarray,
                        te: np.ndarray):
    """``tan(theta / 2)`` and ``tan(e / 2)``, ``e = (q + h a / 2) h / 2``, of the particles' pitch and pitch rate
    (P, N) into t1, te (P, N): the operations of ``_rk4_step_rows`` (numpy's vectorised tan) for the kernels."""
    a = torque / inertia
    h2 = 0.5 * h
    np.multiply(theta, 0.5, out=t1)
    np.tan(t1, out=t1)
    np.add(q, h2 * a, out=te)
    np.multiply(te, h2, out=te)
    np.multiply(te, 0.5, out=te)
    np.tan(te, out=te)


def _jitable(fn):
    """``fn`` as it is for Python callers (``estimators.model._rk4_step``), and inlined into the kernels that call
    it (numba's ``register_jitable``)."""
    return numba.extending.register_jitable(inline="always")(fn) if AVAILABLE else fn


@_jitable
def _sincos(t):
    """(sin x, cos x) from t = tan(x / 2)."""
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return (t + t) * inv, (1.0 - t2) * inv


@_jitable
def stages(q, t1, te, a, h, sc, cc):
    """The four RK4 stages' pitch rate, pitch sine and cosine, ``((q_s, sin theta_s, cos theta_s), ...)``,
    from the pitch rate q, t1 = tan(theta / 2), te = tan(e / 2), a = tau / J_y and sc, cc = sin, cos of
    h^2 a / 4: q_2 = q_3 = q + h a / 2, q_4 = q + h a; theta_3 = theta + e and theta_4 = theta + 2 e by
    angle addition, theta_2 = theta_3 - h^2 a / 4."""
    q2 = q + (0.5 * h) * a
    q4 = q + h * a
    s1, c1 = _sincos(t1)
    se, ce = _sincos(te)
    s3 = s1 * ce + c1 * se
    c3 = c1 * ce - s1 * se
    s4 = s3 * ce + c3 * se
    c4 = c3 * ce - s3 * se
    s2 = s3 * cc - c3 * sc
    c2 = c3 * cc + s3 * sc
    return (q, s1, c1), (q2, s2, c2), (q2, s3, c3), (q4, s4, c4)


@_jitable
def _derivative(vu, vw, stage, g, fm):
    """The model's derivative of ``[p_n, h, u, w]`` at one stage, ``(p_n', h', -u', w')``, for the stage's
    velocities and ``stage = (q_s, sin theta_s, cos theta_s)``; fm = F / m."""
    q_s, s_s, c_s = stage
    return vu * c_s + vw * s_s, vu * s_s - vw * c_s, q_s * vw + s_s * g, (q_s * vu + c_s * g) - fm


@_jitable
def _combine(k1, k2, k3, k4, h6):
    """RK4's weighted sum of the stage derivatives, ``(k1 + 2 k2 + 2 k3 + k4) h / 6`` (h6 = h / 6)."""
    return (((k2 + k3) * 2.0 + k1) + k4) * h6


@_jitable
def step(pn, hh, vu, vw, th, stage, h, g, fm):
    """One RK4 step of ``[p_n, h, u, w, theta]`` for the ``stages`` of its pitch (the pitch rate's own step,
    ``q + h a``, is the caller's)."""
    h2 = 0.5 * h
    h6 = h / 6.0
    st1, st2, st3, st4 = stage
    kp1, kh1, nku1, kw1 = _derivative(vu, vw, st1, g, fm)
    kp2, kh2, nku2, kw2 = _derivative(vu - nku1 * h2, vw + kw1 * h2, st2, g, fm)
    kp3, kh3, nku3, kw3 = _derivative(vu - nku2 * h2, vw + kw2 * h2, st3, g, fm)
    kp4, kh4, nku4, kw4 = _derivative(vu - nku3 * h, vw + kw3 * h, st4, g, fm)
    q, q2, q4 = st1[0], st2[0], st4[0]
    return (pn + _combine(kp1, kp2, kp3, kp4, h6), hh + _combine(kh1, kh2, kh3, kh4, h6),
            vu - _combine(nku1, nku2, nku3, nku4, h6), vw + _combine(kw1, kw2, kw3, kw4, h6),
            th + ((q2 * 4.0 + q) + q4) * h6)


if AVAILABLE:
    @numba.njit(cache=True, error_model="numpy")
    def quadrotor_step(X, t1, te, noise, q_std, out, thrust, torque, h, g, mass, inertia, sc, cc):
        """One RK4 step of every particle X (6, P, N) into out (6, P, N), plus noise (6, N) * q_std (6, P);
        t1 = tan(theta / 2), te = tan(e / 2) (P, N); sc, cc = sin, cos of h^2 a / 4."""
        a = torque / inertia
        fm = thrust / mass
        P, N = X.shape[1], X.shape[2]
        for p in range(P):
            s0, s1, s2, s3, s4, s5 = q_std[0, p], q_std[1, p], q_std[2, p], q_std[3, p], q_std[4, p], q_std[5, p]
            for i in range(N):
                q = X[5, p, i]
                pn, hh, vu, vw, th = step(X[0, p, i], X[1, p, i], X[2, p, i], X[3, p, i], X[4, p, i],
                                          stages(q, t1[p, i], te[p, i], a, h, sc, cc), h, g, fm)
                out[0, p, i] = pn + noise[0, i] * s0
                out[1, p, i] = hh + noise[1, i] * s1
                out[2, p, i] = vu + noise[2, i] * s2
                out[3, p, i] = vw + noise[3, i] * s3
                out[4, p, i] = th + noise[4, i] * s4
                out[5, p, i] = (q + h * a) + noise[5, i] * s5

    @numba.njit(cache=True, error_model="numpy")
    def quadrotor_step_each(X, t1, te, thrust, torque, out, h, g, mass, inertia, sc, cc):
        """One RK4 step of states X (6, N) into out (6, N), state i under its own input ``(thrust[i],
        torque[i])``; t1 = tan(theta / 2), te = tan(e / 2) and sc, cc = sin, cos of h^2 a / 4, per state."""
        for i in range(X.shape[1]):
            a = torque[i] / inertia
            fm = thrust[i] / mass
            q = X[5, i]
            pn, hh, vu, vw, th = step(X[0, i], X[1, i], X[2, i], X[3, i], X[4, i],
                                      stages(q, t1[i], te[i], a, h, sc[i], cc[i]), h, g, fm)
            out[0, i], out[1, i], out[2, i], out[3, i], out[4, i], out[5, i] = pn, hh, vu, vw, th, q + h * a
else:
    quadrotor_step = quadrotor_step_each = None
