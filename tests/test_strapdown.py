"""The strapdown model: the IMU as the prediction's input agrees with the vehicle's dynamics it replaces."""

from __future__ import annotations

import numpy as np
import pytest

from estimators import model
from estimators.strapdown import ImuNoise, StrapdownModel, kinematic_rates, strapdown_q_diagonal

PARAMS = model.QuadrotorParams()


@pytest.mark.parametrize("state", [(0.0, 10.0, 0.0, 0.0, 0.0, 0.0), (1.0, 12.0, 1.5, -0.8, -0.3, 0.4)])
def test_a_perfect_imu_reproduces_the_analytic_model(state):
    # With no torque q is constant, so the gyro's rate over the step is q; the accelerometer reads the thrust alone
    # (no drag in the analytic model): f = [0, -F/m]. The two RK4 steps then integrate the same equations.
    thrust = 1.1 * PARAMS.mass_kg * PARAMS.gravity_mps2
    x6 = np.array(state)
    x9 = np.concatenate([x6, np.zeros(4)])
    imu = np.array([0.0, -thrust / PARAMS.mass_kg, x6[5]])
    sd = StrapdownModel(dt_s=0.01, gravity_mps2=PARAMS.gravity_mps2)
    for _ in range(100):
        x6 = model.propagate(x6, np.array([thrust, 0.0]), 0.01, PARAMS)
        x9 = sd.propagate(x9, imu)
    np.testing.assert_allclose(x9[:6], x6, rtol=0, atol=1e-12)


def test_biases_are_subtracted_from_the_readings():
    sd = StrapdownModel(dt_s=0.01)
    x = np.array([0, 10, 0.2, -0.1, 0.05, 0, 0.3, -0.2, 0.01, 0.4])
    imu = np.array([0.5, -9.0, 0.1])
    unbiased = sd.propagate(np.concatenate([x[:6], np.zeros(4)]), imu - x[6:9])
    np.testing.assert_allclose(sd.propagate(x, imu)[:6], unbiased[:6], rtol=0, atol=1e-15)
    assert sd.propagate(x, imu)[5] == pytest.approx(0.1 - 0.01)


def test_batched_propagation_equals_one_at_a_time():
    sd = StrapdownModel(dt_s=0.01)
    X = np.random.default_rng(0).normal(0, 0.3, (7, 10))
    imu = np.array([0.2, -9.5, 0.05])
    np.testing.assert_allclose(sd.propagate(X, imu), np.array([sd.propagate(x, imu) for x in X]), rtol=0, atol=0)


def _central_differences(fn, x, eps=1e-6):
    return np.stack([(fn(x + d) - fn(x - d)) / (2 * eps) for d in np.eye(len(x)) * eps], axis=1)


def test_jacobian_and_transition_matrix_match_central_differences():
    sd = StrapdownModel(dt_s=0.01)
    x = np.array([1.0, 9.0, 1.2, -0.7, 0.4, 0.0, 0.2, -0.1, 0.03, 0.5])
    imu = np.array([0.4, -9.2, 0.3])

    def rates(x):  # the kinematic rows' time derivative: p_n, h, u, w, theta
        return kinematic_rates(np.concatenate([x[:5], imu - x[6:9]]), sd.gravity_mps2)

    np.testing.assert_allclose(sd.jacobian(x, imu)[:5], _central_differences(rates, x), rtol=0, atol=1e-8)
    # The transition matrix is the Taylor series of expm(A dt) with A frozen at the step's start; the RK4 step's
    # own derivative also sees A change along the step, O(dt^2 |dA/dt|) (measured 1.7e-4 here, where the pitch
    # turns by 3e-3 rad and the velocities by 0.1 m/s over the step). The q row is exact.
    step = _central_differences(lambda x: sd.propagate(x, imu), x)
    Phi = sd.transition_matrix(x, imu)
    np.testing.assert_allclose(Phi, step, rtol=0, atol=5e-4)
    np.testing.assert_array_equal(Phi[5], np.round(step[5], 9))


def test_process_noise_follows_the_datasheet_densities():
    noise = ImuNoise(accel_noise_density=1e-3, gyro_noise_density=1e-4, accel_bias_random_walk=1e-4,
                     gyro_bias_random_walk=1e-5)
    q = strapdown_q_diagonal(noise, 0.01)
    np.testing.assert_allclose(q[2:6], [1e-8, 1e-8, 1e-10, 1e-6])
    np.testing.assert_allclose(q[6:9], [1e-10, 1e-10, 1e-12])
    assert q[9] == 1e-12  # no barometer bias walk given: the floor
