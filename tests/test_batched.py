"""Batched population filters (GA tuning) against the single filters run one candidate at a time.

Data: the analytic model around hover, pushed by a random (Ornstein-Uhlenbeck) acceleration like a gust,
with a small pitching torque, measured with the true 0.1 m noise. Fixed seeds throughout.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

from tests.conftest import paper_params
from estimators import EKF, UKF, ParticleFilter
from estimators.batched import BatchedEKF, BatchedUKF, run_population
from estimators.measurement import LinearMeasurement, Measurement
from estimators.particle import ParticlePopulation
from estimators.model import QuadrotorModel

KINDS = {"ekf": BatchedEKF, "ukf": BatchedUKF, "pf": ParticlePopulation}

MODEL = QuadrotorModel(dt_s=0.01)


def hover_data(n_steps, seed=0):
    """(commands (n, 2), measurements (n, 2)): hover thrust, torque 1.1e-3 cos(2t) N m, gusts of 2 m/s^2 (1 s)."""
    rng = np.random.default_rng(seed)
    dt = MODEL.dt_s
    t = np.arange(n_steps) * dt
    commands = np.column_stack([np.full(n_steps, MODEL.params.hover_input()[0]), 1.14e-3 * np.cos(2 * t)])
    x, a = np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0]), np.zeros(2)
    decay = np.exp(-dt / 1.0)
    z = np.empty((n_steps, 2))
    for k in range(n_steps):
        a = decay * a + 2.0 * np.sqrt(1 - decay**2) * rng.standard_normal(2)
        x = MODEL.propagate(x, commands[k])
        x[2:4] += a * dt
        z[k] = x[:2] + 0.1 * rng.standard_normal(2)
    return commands, z


def population(n, *, ukf=False, seed=5, **options):
    """The default tuning and n - 1 others with Q and R scaled by up to 10x (UKF: alpha, beta, kappa too)."""
    base = paper_params(MODEL.dt_s, **options)
    rng = np.random.default_rng(seed)
    out = [base]
    for i in range(n - 1):
        q = np.diag(base.Q) * 10.0 ** rng.uniform(-1, 1, 6)
        r = np.diag(base.R) * 10.0 ** rng.uniform(-0.5, 0.5, 2)
        extra = {}
        if ukf:  # alpha = 0.4 (the paper's) and 1 (the default) among them
            extra = {"alpha": (0.4, 1.0)[i] if i < 2 else rng.uniform(0.3, 1.0), "beta": rng.uniform(0, 3),
                     "kappa": rng.uniform(-1, 2)}
        out.append(base.replace(Q=np.diag(q), R=np.diag(r), **extra))
    return out


def run_single(f, commands, measurements):
    xs = np.empty((len(commands), 6))
    for k, (u, z) in enumerate(zip(commands, measurements)):
        f.predict(u)
        f.update(z)
        xs[k] = f.x
    return xs


@pytest.fixture(scope="module")
def data():
    return hover_data(1000)


@pytest.mark.parametrize("name, cls", [("ekf", EKF), ("ukf", UKF)])
def test_kalman_batched_equals_single(data, name, cls):
    commands, z = data
    pop = population(5, ukf=name == "ukf")
    batched = run_population(KINDS[name], pop, MODEL, commands, z)
    assert batched.shape == (5, len(commands), 6)
    for i, params in enumerate(pop):
        single = run_single(cls(params, MODEL), commands, z)
        # relative 1e-9 of each state's range over the run, at every step (velocities and pitch cross zero)
        scale = np.abs(single).max(axis=0)
        np.testing.assert_allclose(batched[i], single, rtol=1e-9, atol=1e-9 * scale.max(), err_msg=f"candidate {i}")
        assert np.all(np.abs(batched[i] - single) <= 1e-9 * scale), f"candidate {i}"


def test_failing_ukf_candidate_gets_nan_and_leaves_the_others_alone(data):
    """Q = 1e8 I blows the sigma points up until P is no longer positive definite: filterpy raises there."""
    commands, z = data[0][:100], data[1][:100]
    good = population(2, ukf=True)
    bad = good[0].replace(Q=np.eye(6) * 1e8)
    batched = run_population(BatchedUKF, [good[0], bad, good[1]], MODEL, commands, z)
    f = UKF(bad, MODEL)
    with pytest.raises(np.linalg.LinAlgError):
        for k, (u, zk) in enumerate(zip(commands, z)):
            f.predict(u)
            f.update(zk)
    # The step at which a Cholesky first fails depends on the last bits of P (BLAS, SIMD width), so the batched
    # candidate may fail one step either side of filterpy's: the property is NaN from its first failure on, finite
    # before it, and the others untouched.
    finite = np.all(np.isfinite(batched[1]), axis=1)
    first_nan = int(np.argmin(finite)) if not finite.all() else len(finite)
    assert abs(first_nan - k) <= 1, (first_nan, k)
    assert np.all(np.isnan(batched[1, first_nan:])) and finite[:first_nan].all()
    for i, params in ((0, good[0]), (2, good[1])):
        np.testing.assert_allclose(batched[i], run_single(UKF(params, MODEL), commands, z), rtol=1e-9, atol=1e-9)


def pf_population(scheme, threshold, n_particles=1000):
    pop = population(4, n_particles=n_particles, resampling=scheme, resample_threshold=threshold)
    pop[3] = pop[3].replace(x0=pop[3].x0 + 0.05)  # x0 may differ too
    return pop


@pytest.mark.parametrize("scheme", ["systematic", "stratified", "residual", "multinomial"])
@pytest.mark.parametrize("threshold", [0.5, 1.0])
def test_pf_batched_equals_single_bit_for_bit(data, scheme, threshold):
    commands, z = data[0][:300], data[1][:300]
    pop = pf_population(scheme, threshold)
    batched = run_population(ParticlePopulation, pop, MODEL, commands, z, seed=11)
    resample_steps = []
    for i, params in enumerate(pop):
        f = ParticleFilter(params, MODEL, np.random.default_rng(11))
        xs, steps = np.empty((len(commands), 6)), []
        for k, (u, zk) in enumerate(zip(commands, z)):
            f.predict(u)
            f.update(zk)
            xs[k] = f.x
            if f.resampled:
                steps.append(k)
        np.testing.assert_array_equal(batched[i], xs, err_msg=f"candidate {i}")
        resample_steps.append(steps)
    if threshold == 1.0:
        assert all(len(s) == len(commands) for s in resample_steps)
    else:  # the case that matters: candidates resample at different steps
        assert len({tuple(s) for s in resample_steps}) == len(pop)
        assert all(0 < len(s) < len(commands) for s in resample_steps)


#: A measurement matrix that is not a row selector (the general linear measurement path).
TILTED_H = np.array([[1.0, 0.3, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.2, 0.0]])


@pytest.mark.parametrize("case", ["chunked reductions", "full Q and R, tilted H", "degenerate updates"])
def test_pf_bit_for_bit_on_the_other_paths(data, case):
    commands, z = data[0][:60].copy(), data[1][:60].copy()
    if case == "chunked reductions":  # more particles than one BLAS chunk (4096)
        pop = pf_population("systematic", 0.5, n_particles=4500)
    else:
        pop = pf_population("systematic", 0.5, n_particles=300)
    readings = z
    if case == "full Q and R, tilted H":
        Q, R = pop[1].Q.copy(), pop[1].R.copy()
        Q[2, 3] = Q[3, 2] = 0.5 * np.sqrt(Q[2, 2] * Q[3, 3])
        R[0, 1] = R[1, 0] = 0.3 * np.sqrt(R[0, 0] * R[1, 1])
        pop[1] = pop[1].replace(Q=Q)  # mixed with diagonal candidates
        sensor = LinearMeasurement("tilted", TILTED_H, R)  # one sensor (its R) for every candidate
        readings = [Measurement(k * MODEL.dt_s, zk, sensor) for k, zk in enumerate(z)]
    if case == "degenerate updates":
        z[20] = [np.nan, 10.0]  # no particle explains it: every candidate keeps its prior
        z[40] = [1000.0, 1010.0]  # every likelihood underflows
    batched = run_population(ParticlePopulation, pop, MODEL, commands, readings, seed=4)
    for i, params in enumerate(pop):
        f = ParticleFilter(params, MODEL, np.random.default_rng(4))
        np.testing.assert_array_equal(batched[i], run_single(f, commands, readings), err_msg=f"candidate {i}")
        if case == "degenerate updates":
            assert f.n_degenerate_updates == 1 and f.n_underflow_updates == 1


def test_pf_seed_may_be_a_generator_which_is_not_advanced(data):
    commands, z = data[0][:50], data[1][:50]
    pop = pf_population("systematic", 0.5, n_particles=200)
    rng = np.random.default_rng(np.random.SeedSequence(3, spawn_key=(7,)))
    state = copy.deepcopy(rng.bit_generator.state)
    batched = run_population(ParticlePopulation, pop, MODEL, commands, z, seed=rng)
    assert rng.bit_generator.state == state
    f = ParticleFilter(pop[2], MODEL, np.random.default_rng(np.random.SeedSequence(3, spawn_key=(7,))))
    np.testing.assert_array_equal(batched[2], run_single(f, commands, z))
    again = run_population(ParticlePopulation, pop, MODEL, commands, z, seed=rng)
    np.testing.assert_array_equal(again, batched)
    other = run_population(ParticlePopulation, pop, MODEL, commands, z, seed=4)
    assert not np.array_equal(other, batched)


def test_pf_process_noise_does_not_depend_on_resampling(data):
    """Common random numbers: the process-noise stream advances the same whether a filter resamples or not,
    so two tunings of one seed see the same noise at every step."""
    commands, z = data[0][:30], data[1][:30]
    base = paper_params(MODEL.dt_s, n_particles=200)
    always = ParticleFilter(base.replace(resample_threshold=1.0), MODEL, np.random.default_rng(1))
    never = ParticleFilter(base.replace(resample_threshold=0.0), MODEL, np.random.default_rng(1))
    run_single(always, commands, z)
    run_single(never, commands, z)
    assert always.n_resamples == 30 and never.n_resamples == 0
    assert always.rng.bit_generator.state == never.rng.bit_generator.state


def test_errors(data):
    commands, z = data[0][:5], data[1][:5]
    base = paper_params(MODEL.dt_s, n_particles=100)
    with pytest.raises(ValueError, match="n_particles"):
        run_population(ParticlePopulation, [base, base.replace(n_particles=200)], MODEL, commands, z, seed=0)
    with pytest.raises(ValueError, match="resampling"):
        run_population(ParticlePopulation, [base, base.replace(resampling="residual")], MODEL, commands, z, seed=0)
    with pytest.raises(ValueError, match="seed"):
        run_population(ParticlePopulation, [base], MODEL, commands, z)
    with pytest.raises(ValueError, match="kind must be"):
        run_population(dict, [base], MODEL, commands, z)
    with pytest.raises(ValueError, match="empty"):
        run_population(BatchedEKF, [], MODEL, commands, z)
    with pytest.raises(ValueError, match="one length"):
        run_population(BatchedEKF, [base], MODEL, commands, z[:4])


def test_pf_population_with_covariance_equals_its_members_bit_for_bit(data):
    """The single filter's extra outputs (P, the predicted moments, y, S) formed for several candidates at once
    are each member's own, bit for bit: one core, whatever the population size."""
    commands, z = data[0][:80], data[1][:80]
    pop = pf_population("systematic", 0.5, n_particles=600)
    Q = pop[2].Q.copy()
    Q[2, 3] = Q[3, 2] = 0.5 * np.sqrt(Q[2, 2] * Q[3, 3])
    pop[2] = pop[2].replace(Q=Q)  # a full Q among diagonal ones
    together = ParticlePopulation(pop, MODEL, np.random.default_rng(9), covariance=True)
    alone = [ParticleFilter(p, MODEL, np.random.default_rng(9)) for p in pop]
    for u, zk in zip(commands, z):
        together.predict(u)
        for f in alone:
            f.predict(u)
        for i, f in enumerate(alone):
            np.testing.assert_array_equal(together.x[i], f.x)
            np.testing.assert_array_equal(together.P[i], f.P)
        together.update(zk)
        for i, f in enumerate(alone):
            f.update(zk)
            for name in ("x", "P", "x_prior", "P_prior", "y", "S", "weights"):
                np.testing.assert_array_equal(getattr(together, name)[i], getattr(f, name), err_msg=name)
            np.testing.assert_array_equal(together.particles(i), f.particles)
            assert (together.ess[i], together.resampled[i], together.n_resamples[i]) == (f.ess, f.resampled,
                                                                                          f.n_resamples)
    assert len(set(together.n_resamples.tolist())) > 1  # the candidates resampled at different steps


def test_diverging_filters_raise_no_numpy_warnings(data):
    """A measurement far beyond float range makes every filter diverge (overflow, then inf - inf): the filters
    handle or report it (NaN estimates, failed candidates, kept priors), never as numpy RuntimeWarnings. The
    single Kalman filters may raise instead, as filterpy does once the covariance is no longer finite or
    positive definite (scipy's finite check, Cholesky)."""
    commands, z = data[0][:30].copy(), data[1][:30].copy()
    z[10] = [1e300, -1e300]
    base = paper_params(MODEL.dt_s, n_particles=200)
    pop = [base, base.replace(Q=base.Q * 10)]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        for name in ("ekf", "ukf", "pf"):
            run_population(KINDS[name], pop, MODEL, commands, z, seed=0)
        wild = base.replace(Q=np.eye(6) * 1e300)  # particles overflow in the model at the first step
        run_population(ParticlePopulation, [base, wild], MODEL, commands, z, seed=0)
        f = ParticleFilter(wild, MODEL, np.random.default_rng(0))
        run_single(f, commands, z)
        assert not np.all(np.isfinite(f.particles)) and f.n_degenerate_updates > 0
        for f in (EKF(base, MODEL), UKF(base, MODEL), ParticleFilter(base, MODEL, np.random.default_rng(0))):
            try:
                run_single(f, commands, z)
            except (np.linalg.LinAlgError, ValueError):
                assert f.name in ("ekf", "ukf")
        for f in (BatchedEKF(pop, MODEL), BatchedUKF(pop, MODEL)):
            run_population_steps = [(f.predict(u), f.update(zk)) for u, zk in zip(commands, z)]
            assert len(run_population_steps) == len(z) and f.failed.all()


class Range:
    """A nonlinear sensor of another size: the distance sqrt(p_n^2 + h^2) (m = 1), std 0.05 m."""

    name = "range"
    R = np.array([[0.05**2]])

    def h(self, x):
        return np.hypot(x[..., 0], x[..., 1])[..., None]

    def jacobian(self, x):
        r = np.hypot(x[0], x[1])
        return np.array([[x[0] / r, x[1] / r, 0.0, 0.0, 0.0, 0.0]])


@pytest.mark.parametrize("name, cls", [("ekf", EKF), ("ukf", UKF), ("pf", ParticleFilter)])
def test_populations_fuse_other_sensors_as_their_members_do(data, name, cls):
    """Two updates in some steps (the position as a bare z with each candidate's R, then a range reading with
    the sensor's R): every candidate of the population follows its own single filter, bit for bit for the
    particle filter, to the batched products' rounding for the Kalman filters."""
    commands, z = data[0][:150], data[1][:150]
    sensor = Range()
    ranges = [Measurement(k * MODEL.dt_s, [np.hypot(*zk) + 0.01], sensor) for k, zk in enumerate(z)]
    if name == "pf":
        pop = pf_population("systematic", 0.5, n_particles=400)
        together = ParticlePopulation(pop, MODEL, np.random.default_rng(2))
    else:
        pop = population(3, ukf=name == "ukf")
        together = (BatchedEKF if name == "ekf" else BatchedUKF)(pop, MODEL)
    alone = [cls(p, MODEL, np.random.default_rng(2)) if name == "pf" else cls(p, MODEL) for p in pop]
    for k, (u, zk) in enumerate(zip(commands, z)):
        for f in [together, *alone]:
            f.predict(u)
            f.update(zk)
            if k % 4 == 0:
                f.update(ranges[k])
        for i, f in enumerate(alone):
            if name == "pf":
                np.testing.assert_array_equal(together.x[i], f.x, err_msg=f"step {k}, candidate {i}")
            else:
                np.testing.assert_allclose(together.x[i], f.x, rtol=1e-9, atol=1e-9, err_msg=f"step {k}, candidate {i}")
    if name != "pf":
        assert not together.failed.any()
