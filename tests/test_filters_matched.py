"""Filters on the quadrotor model when their model is exactly right (no wind, noise drawn from their own Q, R).

Then a consistent filter's normalised estimation error squared, NEES_k = e_k^T P_k^-1 e_k (e = x_true - x),
is chi-square with 6 degrees of freedom at every step, and the innovation's NIS_k = y_k^T S_k^-1 y_k is
chi-square with 2 (Bar-Shalom, Li and Kirubarajan, Sec. 5.4).

Test statistic: ANEES = NEES averaged over R independent runs and over the K steps. At one step k, the run
average is exactly chi2(6 R) / R, so its two-sided 95% band is chi2.ppf([0.025, 0.975], 6 R) / R. Averaging
over steps keeps the mean at 6 and cannot increase the variance (Var(mean of X_k) <= max Var(X_k) whatever
their correlation), so the same band holds the time average with at least the stated confidence for a
consistent filter; an over- or under-confident filter (P off by tens of per cent) falls outside it.
"""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from scipy.stats import chi2

from tests.conftest import build_filter, paper_params
from estimators.model import QuadrotorModel

N_RUNS = 50
N_STEPS = 100
MODEL = QuadrotorModel(dt_s=0.01)
# the default Q with a stronger pitch term, so that every state moves on the scale of the test
PARAMS = paper_params(0.01, pitch_accel_radps2=1.0)


def commands(n_steps, rng):
    """Hover thrust and zero torque with small seeded variations (N, N m), (n_steps, 2)."""
    t = np.arange(n_steps) * MODEL.dt_s
    f0 = MODEL.params.hover_input()[0]
    phase = rng.uniform(0, 2 * np.pi, 2)
    return np.column_stack([f0 * (1 + 0.02 * np.sin(3.0 * t + phase[0])), 0.003 * np.sin(5.0 * t + phase[1])])


def matched_truth(params, rng, n_steps=N_STEPS):
    """x0 ~ N(x0, P0), x_{k+1} = propagate(x_k, u_k) + N(0, Q), z_k = H x_k + N(0, R)."""
    us = commands(n_steps, rng)
    x = rng.multivariate_normal(params.x0, params.P0)
    xs, zs = [], []
    for u in us:
        x = MODEL.propagate(x, u) + rng.multivariate_normal(np.zeros(6), params.Q)
        xs.append(x)
        zs.append(MODEL.H @ x + rng.multivariate_normal(np.zeros(2), params.R))
    return us, np.array(xs), np.array(zs)


def nees_nis(name, params, seed):
    rng = np.random.default_rng(seed)
    us, xs, zs = matched_truth(params, rng)
    f = build_filter(name, params, MODEL, rng=rng)
    nees, nis = [], []
    for u, x, z in zip(us, xs, zs):
        f.predict(u)
        f.update(z)
        e = x - f.x
        nees.append(e @ np.linalg.solve(f.P, e))
        nis.append(f.y @ np.linalg.solve(f.S, f.y))
    return np.array(nees), np.array(nis)


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_kalman_filters_are_consistent_on_their_own_model(name):
    runs = [nees_nis(name, PARAMS, seed) for seed in range(N_RUNS)]
    anees = np.mean([r[0] for r in runs])
    anis = np.mean([r[1] for r in runs])
    lo, hi = chi2.ppf([0.025, 0.975], 6 * N_RUNS) / N_RUNS
    assert lo < anees < hi, f"{name}: ANEES {anees:.3f} outside the 95% band [{lo:.3f}, {hi:.3f}]"
    lo, hi = chi2.ppf([0.025, 0.975], 2 * N_RUNS) / N_RUNS
    assert lo < anis < hi, f"{name}: ANIS {anis:.3f} outside the 95% band [{lo:.3f}, {hi:.3f}]"


def test_particle_filter_is_consistent_on_its_own_model():
    """The PF's P is a sample covariance and its mean carries Monte Carlo error, so its NEES is only
    approximately chi2(6). Ten runs of 2000 particles: ANEES within the chi2(60)/10 99% band widened by 30%
    for that Monte Carlo error (these runs give 5.8)."""
    params = PARAMS.replace(n_particles=2000)
    runs = [nees_nis("pf", params, seed) for seed in range(10)]
    anees = np.mean([r[0] for r in runs])
    lo, hi = chi2.ppf([0.005, 0.995], 60) / 10
    assert lo / 1.3 < anees < hi * 1.3, f"PF ANEES {anees:.3f} outside [{lo / 1.3:.3f}, {hi * 1.3:.3f}]"


def plain_filterpy_ukf(params):
    """filterpy's UKF as its documentation uses it: fx called once per sigma point."""
    points = MerweScaledSigmaPoints(6, alpha=params.alpha, beta=params.beta, kappa=params.kappa)
    kf = UnscentedKalmanFilter(dim_x=6, dim_z=2, dt=MODEL.dt_s, points=points,
                               fx=lambda x, dt, u: MODEL.propagate(x, u), hx=lambda x: x[:2])
    kf.x, kf.P, kf.Q, kf.R = params.x0.copy(), params.P0.copy(), params.Q.copy(), params.R.copy()
    return kf


@pytest.mark.parametrize("sigma_options", [{}, {"alpha": 0.4, "beta": 2.0, "kappa": 0.0}])
def test_batched_ukf_equals_filterpy_loop(sigma_options):
    params = PARAMS.replace(**sigma_options)
    us, _, zs = matched_truth(params, np.random.default_rng(21), n_steps=200)
    ours, plain = build_filter("ukf", params, MODEL), plain_filterpy_ukf(params)
    for u, z in zip(us, zs):
        ours.predict(u)
        plain.predict(u=u)
        np.testing.assert_allclose(ours.x, plain.x, rtol=1e-12, atol=1e-12)
        ours.update(z)
        plain.update(z)
        # only the order of a 13-term sum differs (vectorised cross covariance)
        np.testing.assert_allclose(ours.x, plain.x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ours.P, plain.P, rtol=0, atol=1e-12 * np.abs(plain.P).max())
        np.testing.assert_allclose(ours.S, plain.S, rtol=0, atol=1e-12 * np.abs(plain.S).max())


def test_ekf_equals_textbook_extended_kalman_filter():
    us, _, zs = matched_truth(PARAMS, np.random.default_rng(4), n_steps=200)
    f = build_filter("ekf", PARAMS, MODEL)
    x, P, H, R = PARAMS.x0.copy(), PARAMS.P0.copy(), MODEL.H, PARAMS.R
    for u, z in zip(us, zs):
        F = MODEL.transition_matrix(x, u)  # Jacobian at the previous posterior
        x = MODEL.propagate(x, u)
        P = F @ P @ F.T + PARAMS.Q
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        y = z - H @ x
        x = x + K @ y
        P = (np.eye(6) - K @ H) @ P @ (np.eye(6) - K @ H).T + K @ R @ K.T
        f.predict(u)
        f.update(z)
        np.testing.assert_allclose(f.x, x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f.P, P, rtol=0, atol=1e-12 * np.abs(P).max())
        np.testing.assert_allclose(f.y, y, rtol=1e-12, atol=1e-15)


def test_the_ukf_sigma_points_are_filterpys_bit_for_bit():
    """``estimators.ukf.SigmaPoints`` forms the points in two array operations and calls LAPACK's Cholesky directly:
    the same numbers as filterpy's ``MerweScaledSigmaPoints`` with scipy's ``cholesky``, and the same errors."""
    import scipy.linalg

    from estimators.ukf import SigmaPoints

    rng = np.random.default_rng(5)
    for alpha, beta, kappa in ((1.0, 2.0, 0.0), (0.4, 2.0, 0.0), (0.1, 1.0, 2.0)):
        ours, theirs = SigmaPoints(6, alpha, beta, kappa), MerweScaledSigmaPoints(6, alpha=alpha, beta=beta,
                                                                                  kappa=kappa)
        for _ in range(20):
            A = rng.normal(size=(6, 6))
            x, P = rng.normal(size=6), A @ A.T + 1e-6 * np.eye(6)
            np.testing.assert_array_equal(ours.sigma_points(x, P), theirs.sigma_points(x, P))
        np.testing.assert_array_equal(ours.Wm, theirs.Wm)
    not_definite = -np.eye(6)
    for points in (SigmaPoints(6, 1.0, 2.0, 0.0), MerweScaledSigmaPoints(6, alpha=1.0, beta=2.0, kappa=0.0)):
        with pytest.raises(np.linalg.LinAlgError, match="leading minor"):
            points.sigma_points(np.zeros(6), not_definite)
        with pytest.raises(ValueError, match="infs or NaNs"):
            points.sigma_points(np.zeros(6), np.full((6, 6), np.nan))
    assert issubclass(scipy.linalg.LinAlgError, np.linalg.LinAlgError)


def test_the_ukf_step_is_filterpys_step_bit_for_bit():
    """``estimators.ukf.BatchedUKF`` applies the measurement function to all sigma points at once and forms the
    unscented transform without the diagonal matrix of weights: the same numbers as filterpy's own ``predict`` and
    ``update`` of the same class (its cross covariance and batched process function), step after step."""
    from filterpy.kalman import unscented_transform as filterpy_ut

    from estimators.ukf import BatchedUKF, SigmaPoints, unscented_transform

    rng = np.random.default_rng(8)
    for _ in range(10):
        sigmas, Wm, Wc = rng.normal(size=(13, 6)), rng.normal(size=13), rng.normal(size=13)
        Q = np.diag(rng.uniform(0.1, 1.0, 6))
        for ours, theirs in zip(unscented_transform(sigmas, Wm, Wc, Q, None, np.subtract),
                                filterpy_ut(sigmas, Wm, Wc, Q, None, np.subtract)):
            np.testing.assert_array_equal(ours, theirs)
    params = PARAMS.replace(alpha=0.4)
    us, _, zs = matched_truth(params, np.random.default_rng(22), n_steps=100)

    def make():
        kf = BatchedUKF(dim_x=6, dim_z=2, dt=MODEL.dt_s, points=SigmaPoints(6, 0.4, 2.0, 0.0),
                        fx=lambda x, dt, u: MODEL.propagate(x, u), hx=lambda x: x[..., :2])
        kf.x, kf.P, kf.Q, kf.R = params.x0.copy(), params.P0.copy(), params.Q.copy(), params.R.copy()
        return kf

    ours, theirs = make(), make()
    for u, z in zip(us, zs):
        ours.predict(u=u)
        UnscentedKalmanFilter.predict(theirs, u=u)
        ours.update(z)
        UnscentedKalmanFilter.update(theirs, z)
        for name in ("x", "P", "S", "K", "y"):
            np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name))
