"""The regularised particle filter: the kernel keeps the cloud at full rank, populations equal their members bit
for bit, and on a linear-Gaussian model it reproduces the Kalman filter within its Monte Carlo error."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import build_filter, paper_params
from tests.test_filters_linear import PARAMS, LinearModel, kalman_reference, simulate
from estimators import ParticleFilter, RegularisedParticleFilter, RegularisedParticlePopulation
from estimators.batched import run_population
from estimators.measurement import LinearMeasurement, Measurement
from estimators.model import QuadrotorModel
from estimators.particle import optimal_bandwidth

MODEL = QuadrotorModel(dt_s=0.01)
U_HOVER = MODEL.params.hover_input()


def measurements(n, seed=1):
    rng = np.random.default_rng(seed)
    return np.array([0.0, 10.0]) + 0.1 * rng.standard_normal((n, 2))


def run(f, zs):
    for z in zs:
        f.predict(U_HOVER)
        f.update(z)


def test_optimal_bandwidth():
    # (4 / (N (n + 2)))^(1 / (n + 4)): N = 1000, n = 6 gives 5e-4 ** 0.1
    assert optimal_bandwidth(1000, 6) == pytest.approx(5e-4 ** 0.1, rel=1e-15)
    f = RegularisedParticleFilter(paper_params(0.01, n_particles=1000, bandwidth_scale=0.5), MODEL,
                                  np.random.default_rng(0))
    assert f.bandwidth == pytest.approx(0.5 * 5e-4 ** 0.1, rel=1e-15) and f.name == "rpf"


def test_regularisation_keeps_full_rank_where_the_bootstrap_cloud_collapses():
    """An update that one particle explains (R = 1e-14 m^2 at that particle's position: every other
    likelihood is exp(-1e9) or less, exactly 0) gives it all the weight; ESS = 1, so both filters resample.
    The bootstrap cloud is then N copies of that particle: covariance exactly zero. The regularised filter's
    weighted covariance is zero too (not positive definite), so its kernel takes the predicted cloud's
    covariance P_prior: the cloud has full rank, its covariance is h^2 P_prior and its mean the kept particle.
    Tolerances, N = 4000: the sample variance of N normals has relative sd sqrt(2 / N) = 2.2%, so each
    diagonal within 12% is > 5 sd; each mean within 5 standard errors h sqrt(P_prior,ii / N)."""
    N = 4000
    params = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=N)
    clouds = {}
    for name in ("pf", "rpf"):
        f = build_filter(name, params, MODEL, rng=np.random.default_rng(4))
        run(f, measurements(5))
        f.predict(U_HOVER)
        j = 17
        kept = f.particles[j].copy()
        P_prior = f.P.copy()
        sharp = LinearMeasurement("sharp", MODEL.H, 1e-14 * np.eye(2))
        f.update(Measurement(0.06, kept[:2].copy(), sharp))
        assert f.ess == pytest.approx(1.0) and f.resampled
        clouds[name] = (f, kept, P_prior, np.cov(f.particles.T))
    f, kept, _, _ = clouds["pf"]
    assert np.all(f.particles == kept)  # N copies of one particle: zero spread in every direction
    f, kept, P_prior, C = clouds["rpf"]
    assert f.n_kernel_fallbacks == 1
    assert np.linalg.matrix_rank(C) == 6
    h2 = f.bandwidth ** 2
    np.testing.assert_allclose(np.diag(C) / (h2 * np.diag(P_prior)), 1.0, atol=0.12)
    se = np.sqrt(h2 * np.diag(P_prior) / N)
    assert np.all(np.abs(f.particles.mean(axis=0) - kept) < 5 * se)
    run(f, measurements(5, seed=2))  # and it carries on from there
    assert np.linalg.matrix_rank(np.cov(f.particles.T)) == 6 and np.all(np.isfinite(f.x))


def test_zero_bandwidth_is_the_bootstrap_filter():
    params = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=300, bandwidth_scale=0.0)
    a = ParticleFilter(params, MODEL, np.random.default_rng(2))
    b = RegularisedParticleFilter(params, MODEL, np.random.default_rng(2))
    for f in (a, b):
        run(f, measurements(30))
    assert a.n_resamples > 0
    np.testing.assert_array_equal(a.particles, b.particles)
    np.testing.assert_array_equal(a.P, b.P)


def test_population_equals_its_members_bit_for_bit():
    """Candidates differing in bandwidth, Q and threshold (so they resample at different steps, each drawing
    from its own copy of the kernel stream); the population (no covariance, as in tuning) against each
    candidate run alone, and a population of one against the single filter."""
    base = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=400)
    population = [base,
                  base.replace(bandwidth_scale=0.3, resample_threshold=0.9),
                  base.replace(Q=base.Q * 2.0, bandwidth_scale=1.7, resample_threshold=0.2),
                  base.replace(bandwidth_scale=0.0)]
    zs = measurements(40)
    us = np.tile(U_HOVER, (len(zs), 1))
    rng = np.random.default_rng(11)
    together = run_population(RegularisedParticlePopulation, population, MODEL, us, zs, seed=rng)
    alone = run_population(RegularisedParticlePopulation, population[1:2], MODEL, us, zs, seed=rng)
    resamples = []
    for i, params in enumerate(population):
        f = RegularisedParticleFilter(params, MODEL, np.random.default_rng(11))
        xs = []
        for u, z in zip(us, zs):
            f.predict(u)
            f.update(z)
            xs.append(f.x.copy())
        np.testing.assert_array_equal(together[i], np.array(xs))
        if i == 1:
            np.testing.assert_array_equal(alone[0], np.array(xs))
        resamples.append(f.n_resamples)
    assert len(set(resamples)) > 1, resamples  # the candidates did resample at different steps
    assert not np.array_equal(together[0], together[3])  # and the kernel changed the estimates


def linear_runs(params, runs, **options):
    """The last step's mean errors against the Kalman filter (runs, 6), variances (runs, 6) and the Kalman
    variances (6,), one run per seed 0..runs-1 on one data set of the linear-Gaussian model."""
    model = LinearModel()
    us, zs = simulate(model, params, np.random.default_rng(3))
    x_ref, P_ref = kalman_reference(model, params, us, zs)
    errors, variances = [], []
    for seed in range(runs):
        f = RegularisedParticleFilter(params, model, np.random.default_rng(seed), **options)
        for u, z in zip(us, zs):
            f.predict(u)
            f.update(z)
        assert f.n_degenerate_updates == 0 and f.n_kernel_fallbacks == 0 and f.n_resamples > 10
        errors.append(f.x - x_ref[-1])
        variances.append(np.diag(f.P))
    return np.array(errors), np.array(variances), np.diag(P_ref[-1])


def test_regularised_filter_agrees_with_kalman_within_monte_carlo_error():
    """Linear-Gaussian model (tests/test_filters_linear.py), 5,000 particles, the optimal bandwidth
    (bandwidth_scale 1), 8 independent runs (seeds 0..7) on one data set.

    Criteria as for the bootstrap PF there: t = mean_r(e_ri) / SE_i of the last step's error against the
    Kalman mean, SE_i = std_r(e_ri) / sqrt(8), t-distributed with 7 degrees of freedom for an unbiased filter:
    |t| < 4 has probability 0.995 per state, > 0.97 for the six together; each run within 0.5 sqrt(P_ii)
    (the runs here: < 0.2); the variances within 25% of the Kalman filter's per run, 10% on average over the
    runs (here: within 15% and 2%)."""
    params = PARAMS.replace(n_particles=5000, resample_threshold=0.5, bandwidth_scale=1.0)
    errors, variances, P_kf = linear_runs(params, 8)
    t = errors.mean(axis=0) / (errors.std(axis=0, ddof=1) / np.sqrt(len(errors)))
    assert np.all(np.abs(t) < 4.0), f"RPF mean biased: t = {t}"
    assert np.all(np.abs(errors) < 0.5 * np.sqrt(P_kf)), f"errors / sqrt(P) = {errors / np.sqrt(P_kf)}"
    ratio = variances / P_kf
    assert np.all(np.abs(ratio - 1) < 0.25), f"P_RPF / P_KF = {ratio}"
    assert np.all(np.abs(ratio.mean(axis=0) - 1) < 0.10), f"mean P_RPF / P_KF = {ratio.mean(axis=0)}"


def test_plain_kernel_inflates_the_covariance():
    """Without shrinkage the kernel adds h^2 S (h^2 = 0.16 at 5,000 particles) at each of the ~36
    resamplings, and the measurements take only part of it back: every state's variance comes out well
    above the Kalman filter's (here 1.35-2.0 times on average over 4 runs, each run > 1.24), where the
    shrunk kernel is within 2%. A plain kernel that added nothing would give ~1.0 +- 0.05."""
    params = PARAMS.replace(n_particles=5000, resample_threshold=0.5, bandwidth_scale=1.0)
    _, variances, P_kf = linear_runs(params, 4, shrink=False)
    assert np.all(variances / P_kf > 1.15), f"P_RPF / P_KF = {variances / P_kf}"


def test_rpf_is_registered_with_its_bandwidth_in_the_search_space():
    from quadsim.filters import resolve

    entry = resolve("rpf")
    assert entry.particles and entry.colour not in {resolve(n).colour for n in ("ekf", "ukf", "pf")}
    block = [b for b in entry.tunable if b.name == "bandwidth_scale"]
    assert len(block) == 1
    params = paper_params(0.01)
    assert block[0].put(params, np.array([0.4])).bandwidth_scale == 0.4
    with pytest.raises(ValueError, match="bandwidth_scale"):
        params.replace(bandwidth_scale=-1.0)


def test_tuned_bandwidth_is_written_to_and_read_from_a_params_file(tmp_path):
    from quadsim.config import FilterParamsFile, load
    from quadsim.tune import params_yaml

    params = paper_params(0.01, n_particles=700, bandwidth_scale=0.37)
    path = tmp_path / "rpf.yaml"
    path.write_text(params_yaml("rpf", params, comment="tuned"))
    read = load(FilterParamsFile, path).apply(paper_params(0.01))
    assert read.bandwidth_scale == 0.37 and read.n_particles == 700
    path.write_text("filter: rpf\nbandwidth_scale: -0.5\n")
    with pytest.raises(Exception, match="bandwidth_scale"):
        load(FilterParamsFile, path)
