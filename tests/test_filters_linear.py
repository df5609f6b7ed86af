"""On a linear-Gaussian model every filter must reproduce the Kalman filter.

EKF and UKF are exact there (a linear model has a constant Jacobian, and the unscented transform of a linear
map is exact), so they must equal a hand-written Kalman filter to rounding at every step. The particle filter
is a Monte Carlo approximation: it must agree within its Monte Carlo error.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from tests.conftest import build_filter
from estimators import FilterParams

N_STEPS = 100


class LinearModel:
    """x_{k+1} = Phi x_k + Gamma u_k: two double integrators (p1, p2, v1, v2) driven by a damped pitch-like
    pair (theta, q) through v1' = -g theta, with v2' = u_0 and q' = u_1 (the shape of the linearised
    quadrotor, so the state order and H match it)."""

    def __init__(self, dt_s: float = 0.05):
        g, w0, zeta = 9.81, 2.0, 0.3
        A = np.zeros((6, 6))
        A[0, 2] = A[1, 3] = A[4, 5] = 1.0
        A[2, 4] = -g
        A[5, 4], A[5, 5] = -w0**2, -2 * zeta * w0
        B = np.zeros((6, 2))
        B[3, 0] = 1.0
        B[5, 1] = 1.0
        # exact zero-order-hold discretisation: expm([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]]
        M = np.zeros((8, 8))
        M[:6, :6], M[:6, 6:] = A, B
        E = expm(M * dt_s)
        self.Phi, self.Gamma = E[:6, :6], E[:6, 6:]
        self.dt_s = dt_s
        self.H = np.eye(2, 6)

    def propagate(self, x, u):
        return np.asarray(x) @ self.Phi.T + np.asarray(u) @ self.Gamma.T

    def transition_matrix(self, x, u):
        return self.Phi


def kalman_reference(model, params, us, zs):
    """Textbook Kalman filter; returns the posterior means (K, 6) and covariances (K, 6, 6)."""
    x, P = params.x0.copy(), params.P0.copy()
    H, Q, R = model.H, params.Q, params.R
    xs, Ps = [], []
    for u, z in zip(us, zs):
        x = model.Phi @ x + model.Gamma @ u
        P = model.Phi @ P @ model.Phi.T + Q
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        x = x + K @ (z - H @ x)
        I_KH = np.eye(6) - K @ H
        P = I_KH @ P @ I_KH.T + K @ R @ K.T
        xs.append(x)
        Ps.append(P)
    return np.array(xs), np.array(Ps)


def simulate(model, params, rng, n_steps=N_STEPS):
    """Truth drawn from the model's own noise; returns inputs (K, 2) and measurements (K, 2)."""
    x = rng.multivariate_normal(params.x0, params.P0)
    k = np.arange(n_steps)
    us = np.column_stack([0.5 * np.sin(0.3 * k), 0.2 * np.cos(0.2 * k)])
    zs = []
    for u in us:
        x = model.propagate(x, u) + rng.multivariate_normal(np.zeros(6), params.Q)
        zs.append(model.H @ x + rng.multivariate_normal(np.zeros(2), params.R))
    return us, np.array(zs)


PARAMS = FilterParams.from_diagonals(
    q=[1e-4, 1e-4, 1e-3, 1e-3, 1e-4, 1e-3], r=[0.01, 0.01],
    x0=[0.0, 10.0, 0.0, 0.0, 0.0, 0.0], p0_diag=[0.01, 0.01, 0.01, 0.01, 1e-3, 1e-3])


@pytest.mark.parametrize("name, options", [
    ("ekf", {}),
    ("ukf", {}),  # default sigma points: alpha = 1, beta = 2, kappa = 0
    ("ukf", {"alpha": 0.4, "beta": 2.0, "kappa": 0.0}),  # the paper's (negative W_c0)
    ("ukf", {"alpha": 0.1, "beta": 2.0, "kappa": 1.0}),
])
def test_kalman_filters_equal_closed_form(name, options):
    model = LinearModel()
    params = PARAMS.replace(**options)
    us, zs = simulate(model, params, np.random.default_rng(11))
    x_ref, P_ref = kalman_reference(model, params, us, zs)
    f = build_filter(name, params, model)
    for k, (u, z) in enumerate(zip(us, zs)):
        f.predict(u)
        f.update(z)
        assert f.x.shape == (6,) and f.P.shape == (6, 6) and f.y.shape == (2,) and f.S.shape == (2, 2)
        # exact algorithms, so only rounding separates them: 1e-9 of the largest entry is ample
        np.testing.assert_allclose(f.x, x_ref[k], rtol=0, atol=1e-9 * np.abs(x_ref[k]).max(), err_msg=f"x, step {k}")
        np.testing.assert_allclose(f.P, P_ref[k], rtol=0, atol=1e-9 * np.abs(P_ref[k]).max(), err_msg=f"P, step {k}")


def test_innovation_is_the_kalman_innovation():
    model = LinearModel()
    us, zs = simulate(model, PARAMS, np.random.default_rng(5), n_steps=10)
    f = build_filter("ukf", PARAMS, model)
    x, P = PARAMS.x0.copy(), PARAMS.P0.copy()
    for u, z in zip(us, zs):
        x_ref, P_ref = kalman_reference(model, PARAMS.replace(x0=x, P0=P), [u], [z])
        x_pred = model.Phi @ x + model.Gamma @ u
        P_pred = model.Phi @ P @ model.Phi.T + PARAMS.Q
        f.predict(u)
        f.update(z)
        np.testing.assert_allclose(f.y, z - x_pred[:2], atol=1e-12)
        np.testing.assert_allclose(f.S, P_pred[:2, :2] + PARAMS.R, atol=1e-12)
        x, P = x_ref[0], P_ref[0]


def test_particle_filter_agrees_with_kalman_within_monte_carlo_error():
    """20,000 particles, R_RUNS independent runs (seeds 0..R_RUNS-1) on one data set.

    Monte Carlo standard error: estimated from the spread of the independent runs, SE_i = std_r(e_ri)/sqrt(R)
    for the run-average of the error e_ri = x_PF,ri - x_KF,i (the error of the PF's mean at the last step).
    If the PF is unbiased, mean_r(e_ri)/SE_i is t-distributed with R - 1 = 7 degrees of freedom:
    |t| < 4 has probability 0.995 per state, so the six states pass together with probability > 0.97.
    (sqrt(P_ii / N) would understate the error: resampling and the time correlation it creates make a
    bootstrap PF's Monte Carlo variance many times P/N; here the runs show std_r(e) ~ 8 sqrt(P_ii / N).)
    Each run must also be close in absolute terms, within 0.5 sqrt(P_ii) (the runs here: < 0.2). The PF
    variances carry the same inflated Monte Carlo error (~8% per run here, sqrt(2 * 60 / N)): each run within
    25% of the Kalman variance, and the average of the runs within 10% (~3.5 of its standard errors).
    A PF with the wrong R or Q, or one that lost track, fails these by far.
    """
    R_RUNS, N = 8, 20_000
    model = LinearModel()
    params = PARAMS.replace(n_particles=N, resample_threshold=0.5)
    us, zs = simulate(model, params, np.random.default_rng(3))
    x_ref, P_ref = kalman_reference(model, params, us, zs)
    errors, covs = [], []
    for seed in range(R_RUNS):
        f = build_filter("pf", params, model, rng=np.random.default_rng(seed))
        for u, z in zip(us, zs):
            f.predict(u)
            f.update(z)
        assert f.n_degenerate_updates == 0 and f.n_underflow_updates == 0
        errors.append(f.x - x_ref[-1])
        covs.append(np.diag(f.P))
    errors = np.array(errors)
    sd_p = np.sqrt(np.diag(P_ref[-1]))
    se = errors.std(axis=0, ddof=1) / np.sqrt(R_RUNS)
    t = errors.mean(axis=0) / se
    assert np.all(np.abs(t) < 4.0), f"PF mean biased: t = {t}"
    assert np.all(np.abs(errors) < 0.5 * sd_p), f"errors / sqrt(P) = {errors / sd_p}"
    ratio = np.array(covs) / np.diag(P_ref[-1])
    assert np.all(np.abs(ratio - 1) < 0.25), f"P_PF / P_KF = {ratio}"
    assert np.all(np.abs(ratio.mean(axis=0) - 1) < 0.10), f"mean P_PF / P_KF = {ratio.mean(axis=0)}"
