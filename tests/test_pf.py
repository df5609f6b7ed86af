"""Particle filter behaviour that the linear and matched tests do not reach: degenerate updates, determinism,
resampling policy, and the vectorised step against a plain per-particle loop."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import build_filter, paper_params
from estimators import ParticleFilter
from estimators.measurement import LinearMeasurement, Measurement
from estimators.model import QuadrotorModel

MODEL = QuadrotorModel(dt_s=0.01)
U_HOVER = MODEL.params.hover_input()


def small_pf(seed=0, **options):
    params = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=500, **options)
    return build_filter("pf", params, MODEL, rng=np.random.default_rng(seed))


def run(f, zs):
    xs = []
    for z in zs:
        f.predict(U_HOVER)
        f.update(z)
        xs.append(f.x.copy())
    return np.array(xs)


def measurements(n, seed=1):
    rng = np.random.default_rng(seed)
    return np.array([0.0, 10.0]) + 0.1 * rng.standard_normal((n, 2))


@pytest.mark.parametrize("z", [[1e200, 1e200], [np.nan, 10.0], [np.inf, 10.0]])
def test_measurement_no_particle_can_explain_keeps_the_prior(z):
    """The squared distance overflows (or z is not finite): every log-likelihood is -inf or NaN."""
    f = small_pf()
    run(f, measurements(5))
    f.predict(U_HOVER)
    x_prior, P_prior, w_prior = f.x.copy(), f.P.copy(), f.weights.copy()
    f.update(np.array(z))
    assert f.n_degenerate_updates == 1
    assert np.all(np.isfinite(f.x)) and np.all(np.isfinite(f.P))
    np.testing.assert_array_equal(f.x, x_prior)
    np.testing.assert_array_equal(f.P, P_prior)
    np.testing.assert_array_equal(f.weights, w_prior)
    run(f, measurements(5, seed=2))  # and the filter carries on
    assert f.n_degenerate_updates == 1 and np.all(np.isfinite(f.x))


def test_far_measurement_underflows_every_likelihood_but_stays_finite():
    """1 km away with R = 0.01 m^2: every likelihood is exp(-5e7), zero in floating point. The log-domain
    update still picks the nearest particles; the event is counted."""
    f = small_pf()
    run(f, measurements(5))
    f.predict(U_HOVER)
    f.update(np.array([1000.0, 1010.0]))
    assert f.n_underflow_updates == 1 and f.n_degenerate_updates == 0
    assert np.all(np.isfinite(f.x)) and np.all(np.isfinite(f.P)) and np.all(np.isfinite(f.weights))
    assert f.weights.sum() == pytest.approx(1.0)
    assert f.ess < 2  # collapsed onto the closest particle(s)
    assert np.linalg.eigvalsh(f.P).min() >= -1e-12


def test_same_seed_same_run_different_seed_different_run():
    zs = measurements(30)
    a, b, c = run(small_pf(7), zs), run(small_pf(7), zs), run(small_pf(8), zs)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("threshold, expect", [(1.0, "every"), (0.0, "never"), (0.5, "some")])
def test_resample_threshold(threshold, expect):
    f = small_pf(resample_threshold=threshold)
    run(f, measurements(40))
    if expect == "every":
        assert f.n_resamples == 40
    elif expect == "never":
        assert f.n_resamples == 0
    else:
        assert 0 < f.n_resamples < 40


#: A measurement matrix that is not a row selector (exercises the general linear path).
TILTED_H = np.array([[1.0, 0.3, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.2, 0.0]])


@pytest.mark.parametrize("n_particles, full_q, tilted", [
    (500, False, False),
    (500, True, True),
    (9000, True, False),  # longer than one BLAS chunk (4096)
])
def test_vectorised_step_equals_per_particle_loop(n_particles, full_q, tilted):
    """One predict + update against a plain loop over particles with the same noise draws."""
    params = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=n_particles, resample_threshold=0.0)
    if full_q:
        Q = params.Q.copy()
        Q[2, 3] = Q[3, 2] = 0.5 * np.sqrt(Q[2, 2] * Q[3, 3])  # correlated u and w noise
        params = params.replace(Q=Q)
    f = build_filter("pf", params, MODEL, rng=np.random.default_rng(3))
    run(f, measurements(3))
    H = TILTED_H if tilted else MODEL.H
    X0, w0 = f.particles.copy(), f.weights.copy()
    state = f.noise_rng.bit_generator.state
    z = np.array([0.05, 9.97])
    f.predict(U_HOVER)
    f.update(Measurement(0.0, z, LinearMeasurement("tilted", H, params.R)) if tilted else z)

    rng = np.random.Generator(np.random.SFC64())
    rng.bit_generator.state = state
    normals = rng.standard_normal((6, n_particles)).T  # the PF draws state-major (6, N) from its noise stream
    L = np.linalg.cholesky(params.Q)
    R_inv = np.linalg.inv(params.R)
    X1 = np.empty_like(X0)
    logw = np.empty(n_particles)
    for i in range(n_particles):
        X1[i] = MODEL.propagate(X0[i], U_HOVER) + L @ normals[i]
        r = z - H @ X1[i]
        logw[i] = np.log(w0[i]) - 0.5 * r @ R_inv @ r
    w1 = np.exp(logw - logw.max())
    w1 /= w1.sum()
    x1 = w1 @ X1
    P1 = (X1 - x1).T @ ((X1 - x1) * w1[:, None])
    np.testing.assert_allclose(f.particles, X1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f.weights, w1, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(f.x, x1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f.P, P1, rtol=0, atol=1e-12 * np.abs(P1).max())
    x0 = w0 @ X1
    np.testing.assert_allclose(f.y, z - H @ x0, atol=1e-12)


def test_initial_cloud_and_shapes():
    params = paper_params(0.01, n_particles=20_000)
    f = ParticleFilter(params, MODEL, np.random.default_rng(0))
    assert f.particles.shape == (20_000, 6) and not f.particles.flags.writeable
    # sample mean of 20,000 draws: within 4 standard errors sqrt(P0_ii / N) of x0
    assert np.all(np.abs(f.x - params.x0) < 4 * np.sqrt(np.diag(params.P0) / 20_000))
    np.testing.assert_allclose(np.diag(f.P), np.diag(params.P0), rtol=0.05)  # sd of a variance: 1%
    assert f.y.shape == (2,) and f.S.shape == (2, 2)


def test_needs_a_generator():
    params = paper_params(0.01)
    with pytest.raises(TypeError, match="Generator"):
        ParticleFilter(params, MODEL, rng=0)
