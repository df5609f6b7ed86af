"""MuJoCo truth against the paper's analytic model and against closed-form motion."""

import dataclasses

import mujoco
import numpy as np
import pytest

from estimators import model
from quadsim.config import InitialState, compute_substeps
from quadsim.world.truth import TruthWorld
from quadsim.experiment.loop import simulate_truth
from quadsim.filters import model_params
from tests.conftest import with_timing

PARAMS = model.QuadrotorParams()


def test_hover_holds(hover_config):
    # The paper's Fig. 1: F = m g, tau = 0 keeps every state constant. 300 s (3e5 RK4 steps) shows it; the
    # paper's full 5000 s is benchmarks/hover_5000s.py. A 1 s control step holds the same constant command as
    # 10 ms would, with fewer Python round trips.
    config = with_timing(hover_config, control_step_s=1.0, duration_s=300.0)
    truth = simulate_truth(config)
    assert truth.time_s[-1] == pytest.approx(300.0)
    assert np.abs(truth.state - truth.state[0]).max() <= 1e-9


def smooth_command(t_s: float, k: int) -> np.ndarray:
    """A varying (F, tau) that pitches the vehicle both ways and changes its thrust by 15%."""
    thrust = PARAMS.mass_kg * PARAMS.gravity_mps2 * (1.0 + 0.15 * np.sin(2 * np.pi * t_s / 1.7))
    torque = 0.02 * np.sin(2 * np.pi * t_s / 1.1) + 0.01 * np.cos(2 * np.pi * t_s / 0.6)
    return np.array([thrust, torque])


@pytest.mark.parametrize("initial", [
    (0.0, 10.0, 0.0, 0.0, 0.2, 0.0),
    (1.0, 12.0, 1.5, -0.8, -0.3, 0.4),
    (-2.0, 8.0, -2.0, 1.2, 0.6, -0.7),
])
def test_mujoco_agrees_with_analytic_model(hover_config, initial):
    config = dataclasses.replace(with_timing(hover_config, duration_s=5.0),
                                 initial_state=InitialState(*initial))
    truth = simulate_truth(config, command=smooth_command)
    x = np.array(initial)
    dt, substeps = config.timing.control_step_s, config.timing.substeps
    for k in range(truth.n_steps):
        x = model.propagate(x, truth.command[k], dt, PARAMS, substeps=substeps)
        # RK4 at the physics step on both sides: they agree to rounding (measured: 2e-13 to 5e-12 over these 5 s).
        np.testing.assert_allclose(truth.state[k + 1], x, rtol=0, atol=1e-9)
    assert np.abs(truth.state[-1, 4] - initial[4]) > 0.05  # the test did exercise pitch


def test_jacobian_matches_central_differences():
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.normal(size=6) * np.array([5, 5, 3, 3, 0.8, 1.0])
        u = np.array([rng.uniform(5, 25), rng.normal(scale=0.1)])
        A = model.jacobian(x, PARAMS)
        eps = 1e-6
        numeric = np.empty((6, 6))
        for j in range(6):
            dx = np.zeros(6)
            dx[j] = eps
            numeric[:, j] = (model.f(x + dx, u, PARAMS) - model.f(x - dx, u, PARAMS)) / (2 * eps)
        np.testing.assert_allclose(A, numeric, rtol=1e-6, atol=1e-6 * np.abs(numeric).max())


def test_batched_model_equals_one_at_a_time():
    rng = np.random.default_rng(3)
    xs = rng.normal(size=(7, 6))
    us = rng.normal(size=(7, 2)) + [14.7, 0.0]
    batched = model.propagate(xs, us, 0.01, PARAMS, substeps=2)
    single = np.array([model.propagate(x, u, 0.01, PARAMS, substeps=2) for x, u in zip(xs, us)])
    np.testing.assert_array_equal(batched, single)
    np.testing.assert_array_equal(model.jacobian(xs, PARAMS)[3], model.jacobian(xs[3], PARAMS))


def test_free_fall(hover_config):
    config = with_timing(hover_config, duration_s=2.0)
    truth = simulate_truth(config, command=lambda t, k: np.zeros(2))
    g = config.vehicle.gravity_mps2
    expected_h = 10.0 - 0.5 * g * truth.time_s**2
    np.testing.assert_allclose(truth.state[:, 1], expected_h, rtol=0, atol=1e-9)
    np.testing.assert_allclose(truth.state[:, 0], 0.0, atol=1e-12)


def test_pure_torque_gives_theta_double_dot_tau_over_J(hover_config):
    # Thrust m g keeps both rotors inside their limits; only the pitch axis is checked.
    config = with_timing(hover_config, duration_s=1.0)
    tau = 0.01
    truth = simulate_truth(config, command=lambda t, k: np.array([15.0, tau]))
    J = config.vehicle.pitch_inertia_kgm2
    np.testing.assert_allclose(truth.state[:, 4], tau * truth.time_s**2 / (2 * J), rtol=0, atol=1e-9)
    np.testing.assert_allclose(truth.state[:, 5], tau * truth.time_s / J, rtol=0, atol=1e-9)


def test_truth_reading_from_known_qpos_qvel(hover_config):
    world = TruthWorld(hover_config.vehicle, hover_config.timing)
    theta, vx, vz = 0.3, 2.0, -1.0  # climbing nose-up would be vz > 0: here the vehicle sinks
    world.data.joint("pitch").qpos[0] = theta
    world.data.joint("x").qvel[0] = vx
    world.data.joint("z").qvel[0] = vz
    state = world.state()
    assert state[2] == pytest.approx(vx * np.cos(theta) + vz * np.sin(theta))
    assert state[3] == pytest.approx(vx * np.sin(theta) - vz * np.cos(theta))
    world.data.joint("x").qvel[0] = 0.0
    world.data.joint("pitch").qpos[0] = 0.0
    assert world.state()[3] == pytest.approx(1.0)  # sinking at 1 m/s level: w = +1, positive down
    state[0] = 99.0
    assert world.data.joint("x").qpos[0] != 99.0  # a copy, not a view


def test_reset_round_trips_paper_state(hover_config):
    world = TruthWorld(hover_config.vehicle, hover_config.timing)
    x0 = np.array([1.0, 7.0, 2.5, -0.7, 0.4, -0.2])
    world.reset(x0)
    np.testing.assert_allclose(world.state(), x0, atol=1e-15)


def test_rotor_mixing_and_thrust_limits(hover_config):
    world = TruthWorld(hover_config.vehicle, hover_config.timing)
    front, rear = world.rotor_thrusts(14.0, 0.4)
    assert front + rear == pytest.approx(14.0)
    assert (front - rear) * hover_config.vehicle.arm_length_m == pytest.approx(0.4)
    lo, hi = world.model.actuator_ctrlrange[0]
    assert (lo, hi) == (0.0, hover_config.vehicle.max_rotor_thrust_n)


def test_motor_lag_delays_thrust(hover_config):
    lagged = dataclasses.replace(hover_config, vehicle=dataclasses.replace(hover_config.vehicle,
                                                                           motor_time_constant_s=0.05))
    step_up = lambda t, k: np.array([15.0 if k == 0 else 20.0, 0.0])
    fast = simulate_truth(with_timing(hover_config, duration_s=0.2), command=step_up)
    slow = simulate_truth(with_timing(lagged, duration_s=0.2), command=step_up)
    # Without lag the extra 5 N acts at once; with a 50 ms lag the vehicle has climbed less after 0.2 s.
    assert slow.state[-1, 1] < fast.state[-1, 1] - 1e-4
    assert slow.state[1, 1] == pytest.approx(fast.state[1, 1], abs=1e-12)  # the first command is held spun up


def test_control_step_must_be_multiple_of_physics_step():
    assert compute_substeps(0.01, 0.001) == 10
    with pytest.raises(ValueError, match="integer multiple"):
        compute_substeps(0.0105, 0.001)


def test_hook_writes_wrench_each_physics_step(hover_config):
    world = TruthWorld(hover_config.vehicle, hover_config.timing)
    world.reset(hover_config.initial_state.as_array())
    seen = []

    def push(data: mujoco.MjData, step: int) -> None:
        seen.append(step)
        data.xfrc_applied[world.body_id, 0] = 1.5  # 1 N/kg along +x

    for _ in range(3):
        world.step(model_params(hover_config).hover_input(), push)
    assert seen == list(range(30))
    t = 0.03
    assert world.state()[0] == pytest.approx(0.5 * 1.0 * t**2, rel=1e-9)
