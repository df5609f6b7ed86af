"""The Rao-Blackwellised particle filter's kernels (``estimators.rbpf``), compiled.

* ``rbpf_quadrotor_predict``: each particle's Kalman prediction for the quadrotor, its mean by the RK4 step
  (``estimators.kernels.rk4``) and its covariance through the step's linear part in closed form (the numpy path
  finds it by differences of ``propagate``: the same to rounding);
* ``rbpf_linear_update``: for a linear sensor, every particle's predictive likelihood and Kalman update in one
  pass (the numpy path's numbers to rounding).
"""

from __future__ import annotations

import math

import numpy as np

from .compiler import AVAILABLE, numba
from .rk4 import stages, step

if AVAILABLE:
    @numba.njit(cache=True, error_model="numpy")
    def rbpf_quadrotor_predict(X, t1, te, xi_noise, q_lin, out, thrust, torque, h, g, mass, inertia, sc, cc):
        """The Rao-Blackwellised PF's predict for the quadrotor (``estimators.rbpf``), cloud rows
        [theta, q, p_n, h, u, w, Sigma (16, row-major over p_n, h, u, w)] (22, P, N) into out: each particle's
        Kalman mean by the RK4 step (``estimators.kernels.rk4.step``), its covariance Phi Sigma Phi^T + Q_LL
        with Phi the RK4 step's exact linear part, and the pitch pair's RK4 step plus ``xi_noise`` (2, P, N).

        Phi in closed form: the linear states' derivative is A_s x_L + b_s at stage s, A_s zero but for the
        velocity columns, B_s = [[c, s], [s, -c]] (positions) and C_s = [[0, -q], [q, 0]] (velocities) at the
        stage's pitch; RK4's stage Jacobians are then K_s = A_s X_s with velocity blocks V_1 = I,
        V_2 = I + h/2 C_1 V_1, V_3 = I + h/2 C_2 V_2, V_4 = I + h C_3 V_3, and
        Phi = [[I, h/6 sum_s w_s B_s V_s], [0, I + h/6 sum_s w_s C_s V_s]], w = (1, 2, 2, 1)."""
        a = torque / inertia
        fm = thrust / mass
        h2 = 0.5 * h
        h6 = h / 6.0
        P, N = X.shape[1], X.shape[2]
        S = np.empty((4, 4))
        F = np.zeros((4, 4))
        T = np.empty((4, 4))
        for p in range(P):
            for i in range(N):
                th, q, pn, hh, vu, vw = X[0, p, i], X[1, p, i], X[2, p, i], X[3, p, i], X[4, p, i], X[5, p, i]
                stage = stages(q, t1[p, i], te[p, i], a, h, sc, cc)
                pn_, hh_, vu_, vw_, th_ = step(pn, hh, vu, vw, th, stage, h, g, fm)
                out[2, p, i] = pn_
                out[3, p, i] = hh_
                out[4, p, i] = vu_
                out[5, p, i] = vw_
                out[0, p, i] = th_ + xi_noise[0, p, i]
                out[1, p, i] = (q + h * a) + xi_noise[1, p, i]
                (_, s1, c1), (q2, s2, c2), (_, s3, c3), (q4, s4, c4) = stage
                # Phi's blocks: accumulate sum_s w_s B_s V_s (Gp) and sum_s w_s C_s V_s (Gv) with V_s (2 x 2)
                v00, v01, v10, v11 = 1.0, 0.0, 0.0, 1.0
                gp00 = gp01 = gp10 = gp11 = 0.0
                gv00 = gv01 = gv10 = gv11 = 0.0
                for st in range(4):
                    if st == 0:
                        cs, ss, qs, wgt, dt = c1, s1, q, 1.0, h2
                    elif st == 1:
                        cs, ss, qs, wgt, dt = c2, s2, q2, 2.0, h2
                    elif st == 2:
                        cs, ss, qs, wgt, dt = c3, s3, q2, 2.0, h
                    else:
                        cs, ss, qs, wgt, dt = c4, s4, q4, 1.0, 0.0
                    # B V and C V
                    b00 = cs * v00 + ss * v10
                    b01 = cs * v01 + ss * v11
                    b10 = ss * v00 - cs * v10
                    b11 = ss * v01 - cs * v11
                    k00 = -qs * v10
                    k01 = -qs * v11
                    k10 = qs * v00
                    k11 = qs * v01
                    gp00 += wgt * b00
                    gp01 += wgt * b01
                    gp10 += wgt * b10
                    gp11 += wgt * b11
                    gv00 += wgt * k00
                    gv01 += wgt * k01
                    gv10 += wgt * k10
                    gv11 += wgt * k11
                    v00, v01, v10, v11 = 1.0 + dt * k00, dt * k01, dt * k10, 1.0 + dt * k11
                F[0, 0] = F[1, 1] = 1.0
                F[0, 2], F[0, 3], F[1, 2], F[1, 3] = h6 * gp00, h6 * gp01, h6 * gp10, h6 * gp11
                F[2, 2], F[2, 3], F[3, 2], F[3, 3] = 1.0 + h6 * gv00, h6 * gv01, h6 * gv10, 1.0 + h6 * gv11
                for r in range(4):
                    for c in range(4):
                        S[r, c] = X[6 + 4 * r + c, p, i]
                for r in range(4):  # T = Phi Sigma
                    for c in range(4):
                        acc = 0.0
                        for k in range(4):
                            acc += F[r, k] * S[k, c]
                        T[r, c] = acc
                for r in range(4):  # Phi Sigma Phi^T + Q, exactly symmetric
                    for c in range(r, 4):
                        acc1 = 0.0
                        acc2 = 0.0
                        for k in range(4):
                            acc1 += T[r, k] * F[c, k]
                            acc2 += T[c, k] * F[r, k]
                        v = 0.5 * (acc1 + acc2) + q_lin[r, c, p]
                        out[6 + 4 * r + c, p, i] = v
                        out[6 + 4 * c + r, p, i] = v
    @numba.njit(cache=True, error_model="numpy")
    def rbpf_linear_update(X, n_sampled, H_N, H_L, z, R, logdet_R, logw, mean_out, sigma_out, z_hat, S_out):
        """The Rao-Blackwellised PF's update for a linear sensor z = H_N xi + H_L x_L + v (``estimators.rbpf``),
        every particle of the cloud X (rows: the sampled states, the b linear means, Sigma's b^2 entries):
        the predicted reading z_hat (m, P, N) and its covariance S = H_L Sigma H_L^T + R (m, m, P, N), the
        log-likelihood log N(z; z_hat, S) up to the constant of R, logw (P, N) (-inf where S is not positive
        definite), and the Kalman posterior mean_out (b, P, N), sigma_out (b, b, P, N):
        m + A^T e and Sigma - A^T A with L L^T = S, e = L^-1 (z - z_hat), A = L^-1 (Sigma H_L^T)^T."""
        a = n_sampled
        m, b = H_L.shape
        P, N = X.shape[1], X.shape[2]
        Sg = np.empty((b, b))
        G = np.empty((b, m))
        S = np.empty((m, m))
        L = np.zeros((m, m))
        e = np.empty(m)
        A = np.empty((m, b))
        for p in range(P):
            for i in range(N):
                for r in range(b):
                    for c in range(b):
                        Sg[r, c] = X[a + b + b * r + c, p, i]
                for k in range(m):
                    acc = 0.0
                    for j in range(a):
                        acc += H_N[k, j] * X[j, p, i]
                    for j in range(b):
                        acc += H_L[k, j] * X[a + j, p, i]
                    z_hat[k, p, i] = acc
                for r in range(b):  # G = Sigma H_L^T
                    for k in range(m):
                        acc = 0.0
                        for j in range(b):
                            acc += Sg[r, j] * H_L[k, j]
                        G[r, k] = acc
                for k in range(m):  # S = H_L G + R, symmetric
                    for l in range(k, m):
                        acc1 = 0.0
                        acc2 = 0.0
                        for j in range(b):
                            acc1 += H_L[k, j] * G[j, l]
                            acc2 += H_L[l, j] * G[j, k]
                        v = 0.5 * (acc1 + acc2) + R[k, l, p]
                        S[k, l] = v
                        S[l, k] = v
                        S_out[k, l, p, i] = v
                        S_out[l, k, p, i] = v
                good = True
                logdet = 0.0
                for j in range(m):  # Cholesky
                    d = S[j, j]
                    for k in range(j):
                        d -= L[j, k] * L[j, k]
                    if not d > 0.0:
                        good = False
                        break
                    L[j, j] = math.sqrt(d)
                    logdet += 2.0 * math.log(L[j, j])
                    for r in range(j + 1, m):
                        v = S[r, j]
                        for k in range(j):
                            v -= L[r, k] * L[j, k]
                        L[r, j] = v / L[j, j]
                if not good:
                    logw[p, i] = -np.inf
                    for r in range(b):
                        mean_out[r, p, i] = X[a + r, p, i]
                        for c in range(b):
                            sigma_out[r, c, p, i] = Sg[r, c]
                    continue
                maha = 0.0
                for k in range(m):  # e = L^-1 (z - z_hat), A = L^-1 G^T
                    v = z[k] - z_hat[k, p, i]
                    for j in range(k):
                        v -= L[k, j] * e[j]
                    e[k] = v / L[k, k]
                    maha += e[k] * e[k]
                    for r in range(b):
                        v = G[r, k]
                        for j in range(k):
                            v -= L[k, j] * A[j, r]
                        A[k, r] = v / L[k, k]
                logw[p, i] = -0.5 * (maha + (logdet - logdet_R[p]))
                for r in range(b):
                    acc = X[a + r, p, i]
                    for k in range(m):
                        acc += A[k, r] * e[k]
                    mean_out[r, p, i] = acc
                    for c in range(r, b):
                        acc = 0.0
                        for k in range(m):
                            acc += A[k, r] * A[k, c]
                        v = Sg[r, c] - acc
                        sigma_out[r, c, p, i] = v
                        sigma_out[c, r, p, i] = v
else:
    rbpf_quadrotor_predict = rbpf_linear_update = None
