"""The Rao-Blackwellised particle filter: on a linear-Gaussian model it reproduces the Kalman filter within its
Monte Carlo error (and exactly where the states do not depend on the sampled ones), its cloud keeps full rank
where the bootstrap cloud collapses, populations equal their members, and it runs in a trial."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import build_filter, paper_params
from tests.test_filters_linear import PARAMS, LinearModel, kalman_reference, simulate
from estimators.batched import run_population
from estimators.measurement import LinearMeasurement, Measurement
from estimators.model import QuadrotorModel
from estimators.rbpf import RaoBlackwellisedParticleFilter, RaoBlackwellisedPopulation

MODEL = QuadrotorModel(dt_s=0.01)
U_HOVER = MODEL.params.hover_input()


def measurements(n, seed=1):
    rng = np.random.default_rng(seed)
    return np.array([0.0, 10.0]) + 0.1 * rng.standard_normal((n, 2))


def run(f, zs, us=None):
    xs = []
    for k, z in enumerate(zs):
        f.predict(U_HOVER if us is None else us[k])
        f.update(z)
        xs.append(f.x.copy())
    return np.array(xs)


N_RUNS, N_PARTICLES = 8, 1000


@pytest.fixture(scope="module")
def linear_runs():
    """The last step's errors against the Kalman filter (runs, 6), the variances (runs, 6), the Kalman variances
    (6,) and every step's errors (runs, steps, 6), one run per seed 0..7 on one data set of the linear model."""
    model = LinearModel()
    params = PARAMS.replace(n_particles=N_PARTICLES, resample_threshold=0.5)
    us, zs = simulate(model, params, np.random.default_rng(3))
    x_ref, P_ref = kalman_reference(model, params, us, zs)
    errors, variances = [], []
    for seed in range(N_RUNS):
        f = RaoBlackwellisedParticleFilter(params, model, np.random.default_rng(seed))
        errors.append(run(f, zs, us) - x_ref)
        variances.append(np.diag(f.P))
        assert f.n_degenerate_updates == 0 and f.n_resamples > 0
    return np.array(errors), np.array(variances), np.diag(P_ref[-1])


#: states of the linear model that the sampled pitch pair does not reach: h and its velocity (v2' = u_0)
UNCOUPLED = [1, 3]
COUPLED = [0, 2, 4, 5]


def test_uncoupled_states_are_the_kalman_filter_exactly(linear_runs):
    """Every particle's Kalman filter of (h, v2) sees the same model and the same data: those states are the
    Kalman filter's to rounding at every step, whatever the particles do (Rao-Blackwellisation's point)."""
    errors, variances, P_kf = linear_runs
    assert np.abs(errors[:, :, UNCOUPLED]).max() < 1e-9
    np.testing.assert_allclose(variances[:, UNCOUPLED], np.tile(P_kf[UNCOUPLED], (N_RUNS, 1)), rtol=1e-9)


def test_agrees_with_kalman_within_monte_carlo_error(linear_runs):
    """1,000 particles, 8 independent runs on one data set; tolerances from the particle count N.

    Mean: t = mean_r(e_ri) / (std_r(e_ri) / sqrt(8)) of the last step's error against the Kalman mean is
    t-distributed with 7 degrees of freedom for an unbiased filter: |t| < 4 has probability 0.995 per state,
    > 0.98 for the four coupled states together.
    Size of the Monte Carlo error: a weighted cloud of N particles estimates the posterior mean with a standard
    error sqrt(P_ii / N_eff); resampling and the correlation over time it creates make N_eff smaller than N.
    16 runs of this filter at 400 and 1,600 particles gave std_r(e_i) = 1.3-2.5 sqrt(P_ii / N) (N_eff ~ N / 6):
    each run within 10 sqrt(P_ii / N) is 4 such standard deviations (a false failure in one of the 32 checks
    with probability ~0.2%).
    Variances: a variance estimated from N_eff samples has a relative sd sqrt(2 / N_eff); the same runs gave
    a per-run sd of the ratio P_RBPF / P_KF of 0.04-0.09 at 400 particles, 0.02-0.06 at 1,600
    (N_eff ~ N / 1.5), so ~0.055 at 1,000: each run within 22% (4 sd), the mean of 8 within 8% (4 of its
    standard errors 0.055 / sqrt(8))."""
    errors, variances, P_kf = linear_runs
    e = errors[:, -1, COUPLED]
    t = e.mean(axis=0) / (e.std(axis=0, ddof=1) / np.sqrt(N_RUNS))
    assert np.all(np.abs(t) < 4.0), f"RBPF mean biased: t = {t}"
    scale = np.sqrt(P_kf[COUPLED] / N_PARTICLES)
    assert np.all(np.abs(e) < 10.0 * scale), f"errors / sqrt(P / N) = {e / scale}"
    ratio = variances[:, COUPLED] / P_kf[COUPLED]
    assert np.all(np.abs(ratio - 1) < 0.22), f"P_RBPF / P_KF = {ratio}"
    assert np.all(np.abs(ratio.mean(axis=0) - 1) < 0.08), f"mean P_RBPF / P_KF = {ratio.mean(axis=0)}"


def test_fewer_particles_than_the_bootstrap_filter_for_the_same_error(linear_runs):
    """The RBPF's Monte Carlo error (RMS over the runs of the last step's error against the Kalman mean) against
    the regularised PF's with as many particles, same data and seeds: sampling 2 dimensions instead of 6 and
    integrating the rest exactly gives a smaller error in every coupled state. If the RBPF were no better
    than sampling everything, each ratio would be ~1 (and fail about half the time); here the RPF's is 2.6-4.8
    times the RBPF's."""
    errors, _, _ = linear_runs
    model = LinearModel()
    params = PARAMS.replace(n_particles=N_PARTICLES, resample_threshold=0.5)
    us, zs = simulate(model, params, np.random.default_rng(3))
    x_ref, _ = kalman_reference(model, params, us, zs)
    rpf = np.array([run(build_filter("rpf", params, model, rng=np.random.default_rng(s)), zs, us)[-1] - x_ref[-1]
                    for s in range(N_RUNS)])
    spread_rb = np.sqrt(np.mean(errors[:, -1, COUPLED] ** 2, axis=0))
    spread_rpf = np.sqrt(np.mean(rpf[:, COUPLED] ** 2, axis=0))
    assert np.all(spread_rb < spread_rpf), f"RMS error RBPF {spread_rb} vs RPF {spread_rpf}"


def test_sharp_measurement_does_not_collapse_the_cloud():
    """The update that collapses the bootstrap cloud to one particle (tests/test_rpf.py: R = 1e-14 m^2 at one
    particle's position) leaves the RBPF's cloud spread out: each particle's predictive covariance S^i holds
    its own position uncertainty, so no particle explains z by far better than the rest. The sampled states keep
    rank 2, every particle's Kalman covariance and the mixture's P stay positive definite."""
    params = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=1000)
    f = build_filter("rbpf", params, MODEL, rng=np.random.default_rng(4))
    run(f, measurements(30))
    f.predict(U_HOVER)
    sharp = LinearMeasurement("sharp", MODEL.H, 1e-14 * np.eye(2))
    f.update(Measurement(0.31, f.particles[17, :2].copy(), sharp))
    assert f.ess > 0.5 * params.n_particles
    run(f, measurements(20, seed=2))
    assert np.linalg.matrix_rank(np.cov(f.particles[:, 4:].T)) == 2
    assert np.linalg.eigvalsh(f.linear_covariances).min() > 0
    assert np.linalg.eigvalsh(f.P).min() > 0 and np.all(np.isfinite(f.x))


def test_population_equals_its_members_bit_for_bit():
    base = paper_params(0.01, pitch_accel_radps2=1.0, n_particles=300)
    population = [base, base.replace(Q=base.Q * 3.0, resample_threshold=0.9), base.replace(R=base.R * 2.0)]
    zs = measurements(30)
    us = np.tile(U_HOVER, (len(zs), 1))
    together = run_population(RaoBlackwellisedPopulation, population, MODEL, us, zs, seed=np.random.default_rng(5))
    for i, params in enumerate(population):
        alone = run(RaoBlackwellisedParticleFilter(params, MODEL, np.random.default_rng(5)), zs)
        np.testing.assert_array_equal(together[i], alone)
    assert not np.array_equal(together[0], together[1])


class NotConditionallyLinear(LinearModel):
    """The linear model with a pitch rate driven by the velocity v1: the sampled states then depend on a linear
    one, so a Kalman filter per particle given the pitch path is not exact."""

    def propagate(self, x, u):
        out = super().propagate(x, u)
        out[..., 5] += 0.1 * np.asarray(x)[..., 2]
        return out


def test_refuses_a_model_that_is_not_conditionally_linear():
    f = RaoBlackwellisedParticleFilter(PARAMS.replace(n_particles=50), NotConditionallyLinear(),
                                       np.random.default_rng(0))
    with pytest.raises(ValueError, match="not conditionally linear.*move with the others"):
        f.predict(np.zeros(2))


def test_refuses_noise_correlated_between_the_sampled_and_the_linear_states():
    Q = PARAMS.Q.copy()
    Q[2, 4] = Q[4, 2] = 0.5 * np.sqrt(Q[2, 2] * Q[4, 4])
    with pytest.raises(ValueError, match="block-diagonal"):
        RaoBlackwellisedParticleFilter(PARAMS.replace(Q=Q), LinearModel(), np.random.default_rng(0))


def test_nonlinear_sensor_is_linearised_per_particle():
    """A range sensor (distance to a point 30 m north at ground level) fused after the position: every state
    finite, the innovation covariance S positive, NIS well defined; the linearisation by central differences
    matches the sensor's analytic Jacobian."""

    class Range:
        name = "range"
        R = np.array([[0.04]])

        def h(self, x):
            return np.sqrt((np.asarray(x)[..., :1] - 30.0) ** 2 + np.asarray(x)[..., 1:2] ** 2)

        def jacobian(self, x):
            d = self.h(x)[0]
            J = np.zeros((1, 6))
            J[0, 0], J[0, 1] = (x[0] - 30.0) / d, x[1] / d
            return J

    params = paper_params(0.01, n_particles=300)
    f = RaoBlackwellisedParticleFilter(params, MODEL, np.random.default_rng(1))
    sensor = Range()
    for k, z in enumerate(measurements(20)):
        f.predict(U_HOVER)
        f.update(z)
        f.update(Measurement(k * 0.01, [np.hypot(30.0, 10.0) + 0.2 * np.sin(k)], sensor))
        assert f.S.shape == (1, 1) and f.S[0, 0] > sensor.R[0, 0]
    assert np.all(np.isfinite(f.x)) and np.linalg.eigvalsh(f.P).min() > 0
    pop = f._pop
    _, H_L = pop._linearised(pop.embedded(sensor), pop._X)
    J = np.array([sensor.jacobian(x) for x in f.particles])[:, :, pop._lin]  # (N, 1, 4)
    np.testing.assert_allclose(np.moveaxis(H_L[:, :, 0], -1, 0), J, rtol=1e-6, atol=1e-9)


def test_runs_in_a_trial_and_is_registered():
    from quadsim.config import CONFIG_DIR
    from quadsim.loading import load_scenario
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_filter_params
    from quadsim.filters import resolve

    entry = resolve("rbpf")
    assert entry.particles and entry.population is not None
    assert entry.colour not in {resolve(n).colour for n in ("ekf", "ukf", "pf", "rpf")}
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    params = default_filter_params(config).replace(n_particles=200)
    result = run_trial(config, seed=0, duration_s=2.0, filters={"rbpf": params})
    status = result.statuses["rbpf"]
    assert status[0].value == "ok", status
    estimate = result.filters["rbpf"]
    assert np.all(np.isfinite(estimate.x))
    # position within a few measurement sigmas of the truth over the run (R = 0.01 m^2)
    assert result.scores["rbpf"].rmse_position < 0.3
