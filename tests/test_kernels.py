"""The compiled kernels (estimators.kernels) equal the plain-numpy path they replace: the particles and their
weights bit for bit, the moments (sums over particles in SIMD lanes) to rounding."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import paper_params
from estimators import ParticleFilter, RegularisedParticleFilter
from estimators import kernels
from estimators.batched import run_population
from estimators.model import QuadrotorModel
from estimators.particle import ParticlePopulation
from estimators.rbpf import RaoBlackwellisedParticleFilter

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="no compiled kernels: numba is not installed, or "
                                "QUADSIM_NO_NUMBA is set (the numpy path runs, tested by the other PF tests)")

MODEL = QuadrotorModel(dt_s=0.01)


def assert_moments_close(x, P, x_ref, P_ref, rel=1e-12):
    """Means within ``rel`` of (|x| + the spread), covariances within ``rel`` of sqrt(P_jj P_kk): rounding only."""
    spread = np.sqrt(np.diagonal(P_ref, axis1=-2, axis2=-1))
    assert np.all(np.abs(x - x_ref) <= rel * (np.abs(x_ref) + spread)), x - x_ref
    scale = spread[..., :, None] * spread[..., None, :]
    assert np.all(np.abs(P - P_ref) <= rel * scale), P - P_ref


def test_normals_equal_numpy_sfc64_bit_for_bit():
    """2,000,000 draws: ~1.1% leave the ziggurat's fast path (~22,000 wedge tests, ~600 from the tail
    beyond 3.65 sigma), so every branch is taken; the numbers and the generator's state afterwards are numpy's."""
    a = np.random.Generator(np.random.SFC64(11))
    b = np.random.Generator(np.random.SFC64(11))
    words = kernels.live_state(a)
    assert words is not None
    x = kernels.normals(a, np.empty(2_000_000), words)
    y = b.standard_normal(2_000_000)
    np.testing.assert_array_equal(x, y)
    assert np.abs(x).max() > 4.5  # the tail was reached
    sa, sb = a.bit_generator.state, b.bit_generator.state
    assert (sa["has_uint32"], sa["uinteger"]) == (sb["has_uint32"], sb["uinteger"])
    np.testing.assert_array_equal(a.bit_generator.state["state"]["state"], b.bit_generator.state["state"]["state"])
    np.testing.assert_array_equal(a.standard_normal(5), b.standard_normal(5))  # and numpy carries on from there


def test_live_state_refuses_other_generators():
    assert kernels.live_state(np.random.default_rng(0)) is None


@pytest.mark.parametrize("kind", [ParticleFilter, RegularisedParticleFilter, RaoBlackwellisedParticleFilter])
def test_a_copied_filter_draws_as_the_original_would(kind):
    """A deep copy (a trial with delayed readings copies its filters) has a generator of its own: its compiled draw
    reads that generator's state words, not the original's, and both carry on with the same numbers."""
    import copy

    f = kind(paper_params(0.01, n_particles=200), MODEL, np.random.default_rng(1))
    u = MODEL.params.hover_input()
    f.predict(u)
    g = copy.deepcopy(f)
    for h in (f, g):
        assert h._pop._noise_words.ctypes.data == h.noise_rng.bit_generator.ctypes.state_address
    for h in (f, g):
        for k in range(5):
            h.predict(u)
            h.update(np.array([0.0, 10.0]))
    np.testing.assert_array_equal(f.particles, g.particles)
    np.testing.assert_array_equal(f.noise_rng.bit_generator.state["state"]["state"],
                                  g.noise_rng.bit_generator.state["state"]["state"])


def measurements(n, seed=1):
    rng = np.random.default_rng(seed)
    return np.array([0.0, 10.0]) + 0.1 * rng.standard_normal((n, 2))


def inputs(n):
    t = np.arange(n) * MODEL.dt_s
    return np.column_stack([MODEL.params.hover_input()[0] * (1 + 0.02 * np.sin(3 * t)), 0.003 * np.sin(5 * t)])


@pytest.mark.parametrize("cls, threshold", [(ParticleFilter, 1.0), (ParticleFilter, 0.5),
                                             (RegularisedParticleFilter, 0.5)])
def test_compiled_filter_equals_numpy_filter(cls, threshold):
    """Particles and weights bit for bit, every step; the estimate and its covariance to rounding."""
    params = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=2000, resample_threshold=threshold)
    fast = cls(params, MODEL, np.random.default_rng(3), compiled=True)
    plain = cls(params, MODEL, np.random.default_rng(3), compiled=False)
    for u, z in zip(inputs(60), measurements(60)):
        for f in (fast, plain):
            f.predict(u)
            f.update(z)
        np.testing.assert_array_equal(fast.particles, plain.particles)
        np.testing.assert_array_equal(fast.weights, plain.weights)
        assert_moments_close(fast.x, fast.P, plain.x, plain.P)
        np.testing.assert_array_equal(fast.P, fast.P.T)
    assert fast.n_resamples == plain.n_resamples > 0


def test_compiled_population_equals_numpy_population():
    base = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=500)
    population = [base, base.replace(Q=base.Q * 4.0, resample_threshold=0.9), base.replace(R=base.R * 3.0)]
    zs, us = measurements(40), inputs(40)

    class Plain(ParticlePopulation):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, compiled=False, **kwargs)

    fast = run_population(ParticlePopulation, population, MODEL, us, zs, seed=np.random.default_rng(2))
    plain = run_population(Plain, population, MODEL, us, zs, seed=np.random.default_rng(2))
    assert np.all(np.abs(fast - plain) <= 1e-12 * (1 + np.abs(plain)))  # the means to rounding


def test_compiled_needs_what_it_compiles():
    params = paper_params(0.01, n_particles=100)
    with pytest.raises(ValueError, match="compiled predict needs"):
        ParticleFilter(params, QuadrotorModel(dt_s=0.01, substeps=2), np.random.default_rng(0), compiled=True)
    assert not ParticleFilter(params, QuadrotorModel(dt_s=0.01, substeps=2), np.random.default_rng(0))._pop._compiled


def test_switch_off_by_environment_gives_the_same_numbers():
    """QUADSIM_NO_NUMBA=1: no compiled kernel at all (numpy's own normals), the same estimate (to rounding)."""
    code = ("import numpy as np; from estimators import ParticleFilter, kernels; "
            "from estimators.model import QuadrotorModel; from tests.conftest import paper_params; "
            "f = ParticleFilter(paper_params(0.01, n_particles=300), QuadrotorModel(dt_s=0.01), "
            "np.random.default_rng(4)); u = QuadrotorModel().params.hover_input(); "
            "[(f.predict(u), f.update(np.array([0.01 * k, 10.0]))) for k in range(20)]; "
            "print(kernels.AVAILABLE, f._pop._compiled, repr(f.x.tolist()))")
    env = dict(os.environ, QUADSIM_NO_NUMBA="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    available, compiled, x = out.stdout.split(" ", 2)
    assert (available, compiled) == ("False", "False")
    f = ParticleFilter(paper_params(0.01, n_particles=300), MODEL, np.random.default_rng(4))
    u = MODEL.params.hover_input()
    for k in range(20):
        f.predict(u)
        f.update(np.array([0.01 * k, 10.0]))
    assert f._pop._compiled
    assert np.all(np.abs(np.array(eval(x)) - f.x) <= 1e-12 * (1 + np.abs(f.x)))


def test_compiled_rbpf_equals_numpy_rbpf_to_rounding():
    """The compiled RBPF predict forms each particle's Phi in closed form, the numpy path by differences of
    propagate: the same matrix to rounding (~1e-16 of the states' size); the compiled update sums in another
    order. Over 100 steps of two linear sensors (the position, and one reading the pitch too) the estimates
    agree to 1e-12 (resampling at every step); the pitch pair and the Kalman means come from the same RK4
    operations."""
    from estimators.rbpf import RaoBlackwellisedParticleFilter

    params = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=500, resample_threshold=1.0)
    fast = RaoBlackwellisedParticleFilter(params, MODEL, np.random.default_rng(6), compiled=True)
    plain = RaoBlackwellisedParticleFilter(params, MODEL, np.random.default_rng(6), compiled=False)
    assert fast._pop._compiled and not plain._pop._compiled
    from estimators.measurement import LinearMeasurement, Measurement

    # a second linear sensor that also reads a sampled state (pitch): H_N != 0
    tilted = LinearMeasurement("tilted", [[0.0, 1.0, 0.0, 0.0, 0.2, 0.0]], [[0.04]])
    for k, (u, z) in enumerate(zip(inputs(100), measurements(100))):
        for f in (fast, plain):
            f.predict(u)
            f.update(z)
            f.update(Measurement(k * 0.01, [z[1] + 0.01], tilted))
        assert np.all(np.abs(fast.x - plain.x) <= 1e-12 * (1 + np.abs(plain.x))), fast.x - plain.x
        np.testing.assert_allclose(fast.P, plain.P, rtol=0, atol=1e-12 * np.abs(plain.P).max())
        np.testing.assert_allclose(fast.linear_covariances, plain.linear_covariances, rtol=0,
                                   atol=1e-12 * np.abs(plain.linear_covariances).max())
    assert fast.n_resamples == plain.n_resamples == 200


@pytest.mark.parametrize("n_candidates", [1, 3])
def test_weighted_moments_equal_numpy_moments(n_candidates):
    """The compiled moments of a six-state cloud equal the numpy path's (``ParticlePopulation._moments`` with the
    kernels off) to rounding, candidate by candidate, with states of very different sizes and offsets."""
    rng = np.random.default_rng(8)
    X = rng.standard_normal((6, n_candidates, 3001)) * np.logspace(-4, 1, 6)[:, None, None]
    X += np.array([1e3, -50.0, 0.0, 3.0, 0.5, 1e-3])[:, None, None]
    W = rng.random((n_candidates, 3001)) ** 4
    W /= W.sum(axis=1, keepdims=True)
    mean, cov = np.empty((n_candidates, 6)), np.empty((n_candidates, 6, 6))
    kernels.weighted_moments(X, W, mean, cov)
    for p in range(n_candidates):
        x_ref = X[:, p] @ W[p]
        D = X[:, p] - x_ref[:, None]
        assert_moments_close(mean[p], cov[p], x_ref, (D * W[p]) @ D.T)
    np.testing.assert_array_equal(cov, cov.transpose(0, 2, 1))
    only_mean = np.empty((n_candidates, 6))
    kernels.weighted_moments(X, W, only_mean, np.empty((0, 6, 6)))
    np.testing.assert_array_equal(only_mean, mean)


def test_weighted_moments_propagate_a_diverged_particle_as_numpy_does():
    """A NaN or infinite particle (a diverged one, weight 0) makes the moments NaN on both paths: the compiled sums
    assume nothing about finiteness."""
    X = np.ones((6, 1, 100))
    W = np.full((1, 100), 0.01)
    for bad in (np.nan, np.inf):
        X[2, 0, 7], W[0, 7] = bad, 0.0
        mean, cov = np.empty((1, 6)), np.empty((1, 6, 6))
        kernels.weighted_moments(X, W, mean, cov)
        with np.errstate(invalid="ignore"):
            ref = X[:, 0] @ W[0]
        np.testing.assert_array_equal(np.isnan(mean[0]), np.isnan(ref))
        assert np.isnan(mean[0, 2]) and np.isnan(cov[0, 2, 2]) and np.isfinite(cov[0, 0, 0])
