"""Multi-rate and delayed fusion: the Kalman filter's answer, whatever the sensors' rates and delays.

On a linear-Gaussian model the EKF and UKF are the Kalman filter, so every fusion schedule has a closed form: the
posterior of the last state given every reading, from the joint Gaussian of the whole trajectory. A reading that
arrives late is fused where it belongs (``EstimatorRun``: back to the filter of its own step, forward again), so
the filter at each step equals one that had every reading delivered on time, less those not yet arrived.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest

from estimators import (EKF, UKF, FilterParams, LinearMeasurement, Measurement, ParticleFilter,
                        RegularisedParticleFilter, position_measurement)
from estimators.model import QuadrotorModel
from estimators.rbpf import RaoBlackwellisedParticleFilter
from quadsim.experiment.estimator_run import EstimatorRun
from quadsim.world.sensors import Sensor
from quadsim.filters import FilterEntry
from quadsim.seeding import stream
from tests.test_filters_linear import LinearModel

DT = 0.01
N = 40
#: a "gyro" on q and a velocity sensor on [u, w]: the rates and sizes differ from the position fix's
RATE = LinearMeasurement("rate", np.eye(1, 6, 5), [[0.02**2]])
VELOCITY = LinearMeasurement("velocity", np.eye(2, 6, 2), np.diag([0.05**2, 0.08**2]))


def _params() -> FilterParams:
    return FilterParams.from_diagonals([1e-6, 1e-6, 1e-4, 2e-4, 1e-5, 3e-4], [0.1**2, 0.15**2],
                                       x0=np.zeros(6), p0_diag=[0.2, 0.3, 0.1, 0.1, 0.01, 0.02])


def _schedule(rng):
    """Per step, the (model, z) read: the position every 4th step, the rate every step, the velocity every 3rd."""
    model = LinearModel(DT)
    x, us, readings = rng.normal(0, 0.2, 6), [], []
    for k in range(N):
        u = np.array([0.3 * np.sin(0.5 * k), 0.1 * np.cos(0.3 * k)])
        x = model.propagate(x, u) + rng.normal(0, 1e-3, 6)
        now = [(RATE, x[5:6] + rng.normal(0, 0.02, 1))]
        if k % 4 == 0:
            now.append((position_measurement(np.diag([0.1**2, 0.15**2])), x[:2] + rng.normal(0, 0.1, 2)))
        if k % 3 == 1:
            now.append((VELOCITY, x[2:4] + rng.normal(0, [0.05, 0.08])))
        us.append(u)
        readings.append(now)
    return model, us, readings


def closed_form_last(model, params, us, readings):
    """Mean and covariance of x_N given every reading: the joint Gaussian of x_1..x_N conditioned at once."""
    n = 6
    Phi, Gam, Q = model.Phi, model.Gamma, params.Q
    # x_k = Phi^k x0 + sum Phi^(k-j) (Gam u_j + w_j): mean and covariance of the stacked trajectory
    mean = []
    m, T = params.x0.copy(), []
    A0 = np.eye(n)
    for k in range(N):
        m = Phi @ m + Gam @ us[k]
        mean.append(m)
        A0 = Phi @ A0
        T.append(A0)
    mean = np.concatenate(mean)
    C = np.zeros((N * n, N * n))
    for i in range(N):
        for j in range(N):
            c = T[i] @ params.P0 @ T[j].T
            for l in range(min(i, j) + 1):  # the process noises both states share
                c = c + np.linalg.matrix_power(Phi, i - l) @ Q @ np.linalg.matrix_power(Phi, j - l).T
            C[i * n:(i + 1) * n, j * n:(j + 1) * n] = c
    rows, zs, Rs = [], [], []
    for k, now in enumerate(readings):
        for sensor, z in now:
            H = np.zeros((len(z), N * n))
            H[:, k * n:(k + 1) * n] = sensor.H
            rows.append(H), zs.append(z), Rs.append(np.asarray(sensor.R))
    H, z = np.vstack(rows), np.concatenate(zs)
    R = np.zeros((len(z), len(z)))
    i = 0
    for r in Rs:
        R[i:i + len(r), i:i + len(r)] = r
        i += len(r)
    S = H @ C @ H.T + R
    K = np.linalg.solve(S, H @ C).T
    post_mean = mean + K @ (z - H @ mean)
    post_cov = C - K @ H @ C
    return post_mean[-n:], post_cov[-n:, -n:]


@pytest.mark.parametrize("kind", [EKF, UKF])
def test_multi_rate_kalman_filter_equals_the_closed_form(kind):
    model, us, readings = _schedule(np.random.default_rng(3))
    params = _params()
    f = kind(params, model)
    for k in range(N):
        f.predict(us[k])
        for sensor, z in readings[k]:
            f.update(Measurement((k + 1) * DT, z, sensor))
    mean, cov = closed_form_last(model, params, us, readings)
    # two exact computations of one Gaussian: they differ by rounding only (measured ~1e-15)
    np.testing.assert_allclose(f.x, mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(f.P, cov, rtol=0, atol=1e-10)


@dataclass(frozen=True)
class DelayedFix(Sensor):
    """A position fix that describes the vehicle ``latency_s`` before it is delivered."""

    latency_s: float
    name: str = "fix"
    R = np.diag([0.1**2, 0.15**2])

    def measurement_model(self, R=None):
        return position_measurement(self.R if R is None else R)


@pytest.mark.parametrize("kind", [EKF, UKF])
def test_a_delayed_fix_is_fused_as_if_it_had_arrived_on_time(kind, hover_config):
    model, us, _ = _schedule(np.random.default_rng(5))
    rng = np.random.default_rng(6)
    params, lag = _params(), 5  # 50 ms latency: delivered five control steps after its sample
    fixes = {j: rng.normal(0, 0.3, 2) for j in range(0, N, 2)}  # sampled at the end of step j
    sensor = DelayedFix(latency_s=lag * DT)
    entry = FilterEntry("linear", lambda p, m, r: kind(p, model))
    run = EstimatorRun("linear", entry, params, hover_config, 0, N, sensors=[sensor])
    for k in range(N):
        arrived = [("fix", fixes[j], (j + 1) * DT) for j in fixes if j + lag == k]
        run.step(k, (k + 1) * DT, us[k], arrived)
        # the reference: every fix sampled at least `lag` steps ago, fused at its own step
        ref = kind(params, model)
        for i in range(k + 1):
            ref.predict(us[i])
            if i in fixes and i + lag <= k:
                ref.update(Measurement((i + 1) * DT, fixes[i], sensor.measurement_model()))
        assert run.error is None, run.error
        np.testing.assert_allclose(run.x[k], ref.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.P[k], ref.P, rtol=0, atol=1e-12)
    assert run.error is None
    nis, dof = run.record().nis_by_sensor["fix"]
    assert dof == 2 and np.isfinite(nis[lag::2]).all()  # each late fix's NIS is recorded when it was fused
    assert np.isnan(nis[:lag]).all()


@pytest.mark.parametrize("kind", [ParticleFilter, RegularisedParticleFilter, RaoBlackwellisedParticleFilter])
def test_a_particle_filter_fuses_a_delayed_fix_with_the_numbers_it_would_have_drawn_on_time(kind, hover_config):
    """The particle filters draw from random streams: going back to a copy of the filter and predicting forward
    again must draw what the filter would have drawn had the fix arrived on time, so the run equals, bit for bit,
    a filter of the same seed fed every fix at its own step (less those not yet arrived)."""
    model = QuadrotorModel(dt_s=DT)
    hover = model.params.hover_input()
    rng = np.random.default_rng(7)
    us = [hover + rng.normal(0, [0.05, 1e-4]) for _ in range(N)]
    params, lag = _params().replace(n_particles=300, resample_threshold=1.0), 5  # resamples at every fix
    fixes = {j: rng.normal(0, 0.3, 2) for j in range(0, N, 2)}
    sensor = DelayedFix(latency_s=lag * DT)
    entry = FilterEntry("particles", lambda p, m, r: kind(p, model, r))
    run = EstimatorRun("particles", entry, params, hover_config, 0, N, sensors=[sensor])
    resampled = 0
    for k in range(N):
        arrived = [("fix", fixes[j], (j + 1) * DT) for j in fixes if j + lag == k]
        run.step(k, (k + 1) * DT, us[k], arrived)
        ref = kind(params, model, stream(0, "particles"))
        for i in range(k + 1):
            ref.predict(us[i])
            if i in fixes and i + lag <= k:
                ref.update(Measurement((i + 1) * DT, fixes[i], sensor.measurement_model()))
        assert run.error is None, run.error
        np.testing.assert_array_equal(run.x[k], ref.x)
        np.testing.assert_array_equal(run.P[k], ref.P)
        resampled = max(resampled, int(ref.n_resamples))
    assert resampled >= 10  # the resampling stream was replayed too
    # the filter the run carries on with is a copy: its compiled draw (with numba) reads its own generator
    words = run.filter._pop._noise_words
    assert words is None or words.ctypes.data == run.filter.noise_rng.bit_generator.ctypes.state_address


def test_the_oracle_stays_the_truth_with_a_late_fix():
    # the oracle is handed each step's truth; a late GNSS fix must not make it go back to an older one
    from quadsim.config import CONFIG_DIR, with_sensor_preset
    from quadsim.loading import load_scenario
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_params_for

    config = with_sensor_preset(load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"), "px4_like")
    result = run_trial(config, seed=1, duration_s=1.0, filters={"oracle": default_params_for("oracle", config)})
    np.testing.assert_array_equal(result.filters["oracle"].x, result.truth.state[1:])


# --- readings taken inside a control step ------------------------------------------------------------------------

@pytest.mark.parametrize("averaging", [True, False])
def test_an_imu_reading_at_the_end_of_its_step_is_the_rate_there_and_the_specific_force_less_the_thrust(averaging):
    """The pitch rate changes within a control step (q' = tau / I_yy, the torque held over the step), so a gyro
    reading taken before the step's end, or averaged over an interval that began in the step before, reads another
    rate than the one the filter holds at the end. Carried by the commanded torques, a noise-free reading is the
    truth's rate at the end of the step it was taken in, to rounding (1e-9 against |q| up to 0.3 rad/s); in calm air
    its specific force less the commanded thrust (a new one every step) is zero, the drag's part, to 1e-9."""
    from quadsim.config import CONFIG_DIR
    from quadsim.loading import load_scenario
    from quadsim.control.open_loop import Schedule
    from quadsim.experiment.loop import fly_one
    from quadsim.filters import model_params
    from quadsim.world.sensors import ImuSensor
    from tests.test_sensors import carrying

    calm = load_scenario(CONFIG_DIR / "paper_hover.yaml")  # no wind
    assert calm.wind.model == "none"
    exact = dataclasses.replace(ImuSensor(accel_noise_mps2_per_rthz=0.0, gyro_noise_rps_per_rthz=0.0,
                                          accel_bias_walk_mps3_per_rthz=0.0, gyro_bias_walk_rps2_per_rthz=0.0,
                                          averaging=averaging), name="exact_imu")
    rng = np.random.default_rng(4)
    commands = np.column_stack([rng.uniform(12.0, 17.0, 200), rng.uniform(-0.05, 0.05, 200)])
    with carrying(calm, exact) as config:
        schedule = Schedule(lambda t, k: commands[k], config.timing.control_step_s)
        truth, records = fly_one(config, schedule, duration_s=0.5)
    imu, dt, h = records["exact_imu"], config.timing.control_step_s, config.timing.physics_step_s
    assert np.ptp(truth.state[:, 5]) > 0.05
    seen, moved = [], []
    for z, t, k in zip(imu.z, imu.time_s, imu.step):
        held = [(j * dt, truth.command[j]) for j in range(max(k - 3, 0), k + 1)]
        seen.append(exact.at_step_end(z, t, (k + 1) * dt, held, model_params(config), h)[0]
                    - [0.0, 0.0, truth.state[k + 1, 5]])
        moved.append(z[2] - truth.state[k + 1, 5])
    assert np.max(np.abs(moved)) > 1e-3  # as read, the rate is off by more than a real gyro's noise
    np.testing.assert_allclose(seen, 0.0, rtol=0, atol=1e-9)


def test_several_readings_of_one_step_are_fused_as_one_after_another():
    """Three rate readings in one step, fused as their mean with R / 3, give the posterior of three sequential
    updates (the information form of the Kalman update: the same numbers to rounding)."""
    from quadsim.config import CONFIG_DIR
    from quadsim.loading import load_scenario

    @dataclass(frozen=True)
    class Rate(Sensor):
        name: str = "rate"
        latency_s: float = 0.0
        R = RATE.R

        def measurement_model(self, R=None):
            return RATE

    config = load_scenario(CONFIG_DIR / "paper_hover.yaml")
    model, us, _ = _schedule(np.random.default_rng(8))
    params = _params()
    entry = FilterEntry("linear", lambda p, m, r: EKF(p, model))
    run = EstimatorRun("linear", entry, params, config, 0, N, sensors=[Rate()])
    ref = EKF(params, model)
    rng = np.random.default_rng(9)
    for k in range(N):
        zs = rng.normal(0, 0.05, (3, 1))
        run.step(k, (k + 1) * DT, us[k], [("rate", z, k * DT + (i + 1) * DT / 3) for i, z in enumerate(zs)])
        ref.predict(us[k])
        for i, z in enumerate(zs):
            ref.update(Measurement(k * DT + (i + 1) * DT / 3, z, RATE))
        np.testing.assert_allclose(run.x[k], ref.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.P[k], ref.P, rtol=0, atol=1e-12)
    assert run.error is None


@pytest.mark.parametrize("name", ["ekf", "ekf_strapdown"])
def test_the_pitch_rate_stays_consistent_in_a_closed_loop_that_pitches_hard(name):
    """Holding against severe gusts on the px4_like sensors the cascade turns the pitch rate by more than the gyro's
    noise within one control step. With its readings carried to the step's end the pitch rate's normalised error
    squared averages about 1, as a consistent filter's does (measured 0.87 for ekf, 1.03 for ekf_strapdown over these
    5 s); fused as read it was 8e4 and 5e3. The bound 3 is far from both."""
    from quadsim.config import CONFIG_DIR, with_sensor_preset
    from quadsim.loading import load_scenario
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_params_for

    config = with_sensor_preset(load_scenario(CONFIG_DIR / "hold_mil_severe.yaml"), "px4_like")
    result = run_trial(config, seed=0, duration_s=5.0, filters={name: default_params_for(name, config)})
    record, truth = result.filters[name], result.truth_of(name)
    error = record.x[:, 5] - truth.state[1:, 5]
    assert np.ptp(truth.state[:, 5]) > 0.5  # it pitched
    assert np.mean(error**2 / record.P[:, 5, 5]) < 3.0
