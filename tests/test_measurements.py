"""Measurement models: sensors of other sizes and nonlinear ones fuse in every filter without filter code, and
filters with their own state layouts (an extra state besides the vehicle's six).

The sensors here are defined in this file, as a user would define a new one: a range-like nonlinear sensor
h(x) = sqrt(p_n^2 + h^2) (m = 1) and a linear sensor of position and pitch (m = 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from tests.conftest import build_filter, paper_params
from estimators import EKF, UKF, ParticleFilter
from estimators.base import embed_measurement
from estimators.measurement import LinearMeasurement, Measurement, position_measurement
from estimators.model import STATE_NAMES, QuadrotorModel

MODEL = QuadrotorModel(dt_s=0.01)
PARAMS = paper_params(0.01, pitch_accel_radps2=1.0)


@dataclass(frozen=True, eq=False)
class RangeSensor:
    """Distance from the origin in the (p_n, h) plane, noise variance ``var`` (m^2)."""

    var: float = 0.05**2
    name: str = "range"

    @property
    def R(self):
        return np.array([[self.var]])

    def h(self, x):
        x = np.asarray(x)
        return np.sqrt(x[..., 0] ** 2 + x[..., 1] ** 2)[..., None]

    def jacobian(self, x):
        r = np.hypot(x[0], x[1])
        return np.array([[x[0] / r, x[1] / r, 0.0, 0.0, 0.0, 0.0]])


RANGE = RangeSensor()
POSITION_PITCH = LinearMeasurement("position and pitch", np.eye(6)[[0, 1, 4]], np.diag([0.01, 0.01, 1e-4]))


class WithBias:
    """The quadrotor model with a constant extra state "bias" in the middle of the vehicle's: it affects
    nothing and nothing affects it (no coupling)."""

    state_names = ("p_n", "h", "bias", "u", "w", "theta", "q")
    dt_s = MODEL.dt_s
    vehicle = np.array([0, 1, 3, 4, 5, 6])

    def propagate(self, x, u):
        x = np.asarray(x, dtype=float)
        out = np.array(x, copy=True)
        out[..., self.vehicle] = MODEL.propagate(x[..., self.vehicle], u)
        return out

    def transition_matrix(self, x, u):
        F = np.eye(7)
        F[np.ix_(self.vehicle, self.vehicle)] = MODEL.transition_matrix(np.asarray(x)[self.vehicle], u)
        return F


def with_bias(params, bias=0.3):
    """``params`` for the 7-state layout: the vehicle's blocks unchanged, the bias uncorrelated with them.
    The UKF's sigma-point spread is alpha^2 (n + kappa): kappa - 1 keeps it, and so the vehicle's sigma points
    and weights (the two extra points carry the weight the centre gives up)."""
    v = WithBias.vehicle

    def grow(M, extra):
        out = np.zeros((7, 7))
        out[np.ix_(v, v)] = M
        out[2, 2] = extra
        return out

    x0 = np.insert(params.x0, 2, bias)
    return params.replace(Q=grow(params.Q, 1e-6), P0=grow(params.P0, 0.04), x0=x0, kappa=params.kappa - 1)


def truth(n_steps, seed):
    """Commands (n, 2), true vehicle states (n, 6) from the model with process noise drawn from Q."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * MODEL.dt_s
    us = np.column_stack([MODEL.params.hover_input()[0] * (1 + 0.02 * np.sin(3 * t)), 0.003 * np.sin(5 * t)])
    x = rng.multivariate_normal(PARAMS.x0, PARAMS.P0)
    xs = []
    for u in us:
        x = MODEL.propagate(x, u) + rng.multivariate_normal(np.zeros(6), PARAMS.Q)
        xs.append(x)
    return us, np.array(xs)


def readings(xs, rng, range_every=5, pitch_every=3):
    """Per step the readings of that step: the position always, the range and the position-and-pitch sensor
    on some steps, each with noise drawn from its own R."""
    out = []
    for k, x in enumerate(xs):
        step = []
        for sensor, every in ((position_measurement(PARAMS.R), 1), (RANGE, range_every), (POSITION_PITCH, pitch_every)):
            if k % every == 0:
                z = sensor.h(x) + rng.multivariate_normal(np.zeros(len(sensor.R)), sensor.R)
                step.append(Measurement(k * MODEL.dt_s, z, sensor))
        out.append(step)
    return out


def test_every_filter_declares_its_layout_and_default_measurement():
    for f in (EKF(PARAMS, MODEL), UKF(PARAMS, MODEL), ParticleFilter(PARAMS.replace(n_particles=10), MODEL,
                                                                     np.random.default_rng(0))):
        assert f.state_names == STATE_NAMES and f.vehicle_index.tolist() == list(range(6))
        assert f.default_measurement.name == "position"
        np.testing.assert_array_equal(f.default_measurement.R, PARAMS.R)


@pytest.mark.parametrize("name", ["ekf", "ukf", "pf"])
def test_other_sizes_and_a_nonlinear_sensor_fuse_in_every_filter(name):
    """Position (m = 2), range (m = 1, nonlinear) and position-and-pitch (m = 3) readings in one run. Each
    update reports its own sensor's innovation; the pitch readings (std 0.01 rad, where the position alone
    pins pitch only through the slow horizontal drift) must bring the pitch error far below a position-only
    run's. Fixed seeds; the margins here are 3x or more."""
    us, xs = truth(300, seed=2)
    rng = np.random.default_rng(3)
    steps = readings(xs, rng)
    params = PARAMS.replace(n_particles=3000)

    def run(use_extra):
        f = build_filter(name, params, MODEL, rng=np.random.default_rng(4))
        est = []
        for u, step in zip(us, steps):
            f.predict(u)
            for meas in step if use_extra else step[:1]:
                f.update(meas)
                m = len(meas.z)
                assert f.y.shape == (m,) and f.S.shape == (m, m), meas.model.name
                assert np.all(np.linalg.eigvalsh(f.S) > 0)
                if meas.model is RANGE:  # the range innovation: z - predicted range, within 6 sigma
                    assert abs(f.y[0]) < 6 * np.sqrt(f.S[0, 0])
            est.append(f.x.copy())
        return np.array(est)

    fused, position_only = run(True), run(False)
    assert np.all(np.isfinite(fused))
    err_fused = np.sqrt(np.mean((fused - xs)[100:] ** 2, axis=0))
    err_position = np.sqrt(np.mean((position_only - xs)[100:] ** 2, axis=0))
    assert err_fused[4] < err_position[4] / 3, (err_fused, err_position)
    assert err_fused[0] < 0.1 and err_fused[1] < 0.1  # the position stays as well estimated (R: 0.1 m std)


def prior_of(f, u_steps, steps):
    """Run ``f`` through the steps, then one more predict; return it."""
    for u, step in zip(u_steps[:-1], steps):
        f.predict(u)
        for meas in step:
            f.update(meas)
    f.predict(u_steps[-1])
    return f


def range_reading(f, value=10.2):
    return Measurement(0.0, [value], RANGE)


@pytest.mark.parametrize("layout", ["vehicle", "with bias"])
def test_ekf_range_update_is_the_textbook_update(layout):
    us, xs = truth(20, seed=5)
    steps = readings(xs, np.random.default_rng(6))
    params, model = (PARAMS, MODEL) if layout == "vehicle" else (with_bias(PARAMS), WithBias())
    f = prior_of(EKF(params, model), us, steps)
    x, P = f.x.copy(), f.P.copy()
    v = f.vehicle_index
    H = np.zeros((1, len(x)))
    H[:, v] = RANGE.jacobian(x[v])
    S = H @ P @ H.T + RANGE.R
    K = P @ H.T @ np.linalg.inv(S)
    y = 10.2 - RANGE.h(x[v])
    f.update(range_reading(f))
    I_KH = np.eye(len(x)) - K @ H
    np.testing.assert_allclose(f.y, y, rtol=1e-12)
    np.testing.assert_allclose(f.S, S, rtol=1e-12)
    np.testing.assert_allclose(f.x, x + K @ y, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(f.P, I_KH @ P @ I_KH.T + K @ RANGE.R @ K.T, rtol=0, atol=1e-12 * np.abs(P).max())


@pytest.mark.parametrize("layout", ["vehicle", "with bias"])
def test_ukf_range_update_is_the_textbook_unscented_update(layout):
    """Sigma points (van der Merwe) of the prior written out here: x, x +- rows of the upper Cholesky factor
    of (n + lambda) P, through h, the unscented transform, and the Kalman update with the cross covariance."""
    us, xs = truth(20, seed=5)
    steps = readings(xs, np.random.default_rng(6))
    params, model = (PARAMS.replace(alpha=0.4), MODEL) if layout == "vehicle" else (with_bias(PARAMS), WithBias())
    f = prior_of(UKF(params, model), us, steps)
    x, P = f.x.copy(), f.P.copy()
    n, v = len(x), f.vehicle_index
    lam = params.alpha**2 * (n + params.kappa) - n
    U = np.linalg.cholesky((n + lam) * P).T
    sig = np.vstack([x, x + U, x - U])
    Wm = np.full(2 * n + 1, 0.5 / (n + lam))
    Wc = Wm.copy()
    Wm[0] = lam / (n + lam)
    Wc[0] = lam / (n + lam) + 1 - params.alpha**2 + params.beta
    Z = RANGE.h(sig[:, v])
    zp = Wm @ Z
    S = (Z - zp).T @ (Wc[:, None] * (Z - zp)) + RANGE.R
    Pxz = (sig - x).T @ (Wc[:, None] * (Z - zp))
    K = Pxz @ np.linalg.inv(S)
    f.update(range_reading(f))
    np.testing.assert_allclose(f.y, 10.2 - zp, rtol=1e-12)
    np.testing.assert_allclose(f.S, S, rtol=1e-12)
    np.testing.assert_allclose(f.x, x + K @ (10.2 - zp), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(f.P, P - K @ S @ K.T, rtol=0, atol=1e-12 * np.abs(P).max())


@pytest.mark.parametrize("layout", ["vehicle", "with bias"])
def test_pf_range_update_is_the_per_particle_likelihood(layout):
    """Weights w_i ~ w_i exp(-(z - h(X_i))^2 / 2R) particle by particle; y and S from the predicted readings'
    weighted moments."""
    us, xs = truth(20, seed=5)
    steps = readings(xs, np.random.default_rng(6))
    params, model = (PARAMS, MODEL) if layout == "vehicle" else (with_bias(PARAMS), WithBias())
    f = prior_of(ParticleFilter(params.replace(n_particles=2000, resample_threshold=0.0), model,
                                np.random.default_rng(7)), us, steps)
    X, w0 = f.particles.copy(), f.weights.copy()
    v = f.vehicle_index
    f.update(range_reading(f))
    h = np.array([RANGE.h(p[v])[0] for p in X])
    with np.errstate(divide="ignore"):  # weights that underflowed to 0 stay 0
        logw = np.log(w0) - 0.5 * (10.2 - h) ** 2 / RANGE.var
    w = np.exp(logw - logw.max())
    w /= w.sum()
    z_hat = w0 @ h
    np.testing.assert_allclose(f.weights, w, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(f.x, w @ X, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f.y, [10.2 - z_hat], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(f.S, [[w0 @ (h - z_hat) ** 2 + RANGE.var]], rtol=1e-10)


@pytest.mark.parametrize("cls", [EKF, UKF])
def test_an_uncoupled_extra_state_leaves_the_vehicle_estimates_alone(cls):
    """A 7-state filter (vehicle + a constant bias, uncorrelated, in the middle of the layout) fed the same
    readings as the 6-state filter gives the same vehicle estimates, up to the rounding of the larger
    products (1e-12 of each state's range over 300 steps), and leaves the bias where it started."""
    us, xs = truth(300, seed=8)
    steps = readings(xs, np.random.default_rng(9))
    six, seven = cls(PARAMS, MODEL), cls(with_bias(PARAMS), WithBias())
    assert seven.state_names == WithBias.state_names
    assert seven.vehicle_index.tolist() == [0, 1, 3, 4, 5, 6]
    est6, est7, bias = [], [], []
    for u, step in zip(us, steps):
        for f in (six, seven):
            f.predict(u)
            for meas in step:
                f.update(meas)
        est6.append(six.x.copy())
        est7.append(seven.x[seven.vehicle_index])
        bias.append(seven.x[2])
        np.testing.assert_allclose(seven.P[np.ix_(seven.vehicle_index, seven.vehicle_index)], six.P,
                                   rtol=1e-8, atol=1e-12 * np.abs(six.P).max())
    est6, est7 = np.array(est6), np.array(est7)
    scale = np.abs(est6).max(axis=0)
    assert np.all(np.abs(est7 - est6) <= 1e-12 * scale), np.abs(est7 - est6).max(axis=0) / scale
    np.testing.assert_allclose(bias, 0.3, rtol=0, atol=1e-12)


def test_embedding_scatters_the_jacobian_and_picks_the_vehicle_states():
    v = WithBias.vehicle
    x = np.array([3.0, 4.0, 99.0, 0.1, 0.2, 0.3, 0.4])
    sensor = embed_measurement(RANGE, v, 7)
    assert sensor.h(x).tolist() == [5.0]
    np.testing.assert_array_equal(sensor.jacobian(x), [[0.6, 0.8, 0, 0, 0, 0, 0]])
    np.testing.assert_array_equal(sensor.h(np.stack([x, x])), [[5.0], [5.0]])
    pitch = embed_measurement(POSITION_PITCH, v, 7)
    assert pitch.rows.tolist() == [0, 1, 5] and pitch.h(x).tolist() == [3.0, 4.0, 0.3]
    np.testing.assert_array_equal(pitch.H @ x, pitch.h(x))


def test_linear_measurement_index_path_equals_the_product():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((50, 6)) * 10.0 ** rng.integers(-5, 5, (50, 6))
    for sensor in (position_measurement(PARAMS.R), POSITION_PITCH):
        assert sensor.rows is not None
        np.testing.assert_array_equal(sensor.h(X), X @ sensor.H.T)
        for x in X[:5]:
            np.testing.assert_array_equal(sensor.h(x), sensor.H @ x)
    tilted = LinearMeasurement("tilted", [[1.0, 0.3, 0, 0, 0, 0]], [[0.01]])
    assert tilted.rows is None
    np.testing.assert_array_equal(tilted.h(X[0]), tilted.H @ X[0])


def test_bad_sensors_and_layouts_are_refused_by_name():
    with pytest.raises(ValueError, match="'bad': H must be a finite"):
        LinearMeasurement("bad", np.eye(2, 5), np.eye(2))
    with pytest.raises(ValueError, match="'bad': R must be positive definite"):
        LinearMeasurement("bad", np.eye(2, 6), np.diag([1.0, -1.0]))
    with pytest.raises(ValueError, match="'range': z must have shape"):
        Measurement(0.0, [1.0, 2.0], RANGE)
    f = EKF(PARAMS, MODEL)
    with pytest.raises(ValueError, match="'position' and must have shape"):
        f.update(np.array([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="names 6 states .* but Q has 7"):
        EKF(with_bias(PARAMS), MODEL)

    class Anonymous:  # a model of 7 states that does not name them
        dt_s = MODEL.dt_s
        propagate = WithBias.propagate

    with pytest.raises(ValueError, match="names none"):
        ParticleFilter(with_bias(PARAMS), Anonymous(), np.random.default_rng(0))

    class Unnamed(WithBias):
        state_names = ("p_n", "h", "bias", "u", "w", "pitch", "q")

    with pytest.raises(ValueError, match="lack the vehicle state"):
        UKF(with_bias(PARAMS), Unnamed())


def test_a_bias_state_adds_to_the_reading_only_in_a_filter_that_carries_it():
    from estimators.base import embed_measurement

    baro = LinearMeasurement("barometer", np.eye(1, 6, 1), [[0.01]], bias_state="b_baro")
    names = ("p_n", "h", "u", "w", "theta", "q", "b_baro")
    with_bias = embed_measurement(baro, np.arange(6), 7, names)
    x = np.array([1.0, 10.0, 0.1, 0.2, 0.0, 0.0, 0.3])
    assert with_bias.h(x).tolist() == [10.3] and with_bias.h(np.stack([x, x])).shape == (2, 1)
    np.testing.assert_array_equal(with_bias.jacobian(x), [[0, 1, 0, 0, 0, 0, 1]])
    without = embed_measurement(baro, np.arange(6), 6, names[:6])
    assert without.h(x[:6]).tolist() == [10.0] and without.rows is not None
