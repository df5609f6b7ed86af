"""The wind filters' opt-in rotor settings (``WindParams.inflow_model: "momentum"``, ``motor_time_constant_s``): the
vectorised inflow against the truth's scalar one, the Jacobians against finite differences with them on, the lag's
exact step, nothing changed with them off, and bad values refused in one line."""

import math

import numpy as np
import pytest

from estimators import default_params
from estimators.wind import DragAccelerometer, WindModel, WindParams
from estimators.wind.inflow import inflow_thrust as vector_inflow
from estimators.wind.inflow import kappa_hover
from quadsim.config import ConfigError
from quadsim.loading import load_filter_params, load_scenario
from quadsim.world import rotors

DT = 0.01
GUSTS = {"sigma_u_mps": 3.0, "sigma_w_mps": 2.0, "length_u_m": 67.4, "length_w_m": 10.0, "airspeed_mps": 23.0}
ROTOR = {"rotor_drag_per_s": 0.25, "inflow_per_mps": 0.05}
ON = ({"inflow_model": "momentum"}, {"motor_time_constant_s": 0.03},
      {"inflow_model": "momentum", "motor_time_constant_s": 0.03},
      {"inflow_model": "momentum", "motor_time_constant_s": 0.03, "rotor_arm_m": 0.0},
      {"rotor_drag_model": "per_rotor", "rotor_height_m": 0.03},
      {"inflow_model": "momentum", "motor_time_constant_s": 0.03, "rotor_drag_model": "per_rotor",
       "rotor_height_m": 0.03, "max_rotor_thrust_n": 7.0})


def model(gust_model="gauss_markov", **changes) -> WindModel:
    return WindModel(WindParams(**{**GUSTS, **ROTOR, "mean_wind_mps": 2.0, "gust_model": gust_model, **changes}), DT)


def _state(m: WindModel) -> np.ndarray:
    """A state off hover: climbing through the air at ~1.5 m/s, pitching, in gusts; lagging thrust and torque."""
    x = np.zeros(m.n_x)
    x[:6] = [1.0, 2.0, 1.5, -0.8, 0.1, 0.3]
    x[6:6 + len(m._gusts[1])] = [0.7, -1.2, 0.4][:len(m._gusts[1])]
    if m.params.motor_lag:
        x[-2:] = [13.5, 0.04]
    return x


@pytest.mark.parametrize("area, pitch", [(2 * math.pi * 0.127**2, 12.8), (0.05, 9.0), (0.3, 20.0)])
def test_the_vectorised_inflow_is_the_truths_to_1e_12(area, pitch):
    """On a grid of thrusts (stopped, light, hover, heavy) and climb speeds from deep descent (the vortex ring clip)
    to beyond the pitch speed (no lift), the estimators' numpy inflow gives the truth's ``inflow_thrust`` and its
    clip flag; the two layers cannot import each other, so this holds the two copies of one formula together."""
    rho, hover = 1.225, 0.5 * 1.5 * 9.81
    c = 2 * rho * area
    thrusts = np.array([-1.0, 0.0, 0.3, 2.0, hover, 10.0, 15.0])
    climbs = np.linspace(-25.0, 25.0, 101)
    T, V = np.meshgrid(thrusts, climbs)
    got, _, clipped = vector_inflow(T, V, c, kappa_hover(hover, c, pitch), pitch)
    truth = [[rotors.inflow_thrust(t, v, disc_area_m2=area, air_density_kgpm3=rho, hover_thrust_n=hover,
                                   pitch_speed_mps=pitch) for t in thrusts] for v in climbs]
    np.testing.assert_allclose(got, [[t for t, _ in row] for row in truth], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(clipped, [[k for _, k in row] for row in truth])
    assert clipped.any() and (got == 0).any()  # the grid reaches the clip and the end of lift


def test_the_inflow_slope_is_its_derivative():
    """The analytic dT/dV_c against central differences of the thrust, away from the clip and the end of lift."""
    c, hover, pitch = 2 * 1.225 * 0.1, 7.0, 12.8
    kh = kappa_hover(hover, c, pitch)
    T, V = np.meshgrid([2.0, 7.0, 12.0], np.linspace(-1.0, 8.0, 19))
    thrust, slope, clipped = vector_inflow(T, V, c, kh, pitch)
    h = 1e-6
    numeric = (vector_inflow(T, V + h, c, kh, pitch)[0] - vector_inflow(T, V - h, c, kh, pitch)[0]) / (2 * h)
    np.testing.assert_allclose(slope, numeric, rtol=1e-6, atol=1e-8)
    lifting = ~clipped & (thrust > 0)
    assert (slope[lifting] < 0).all() and (slope[~lifting] == 0).all()  # a climb takes thrust away; clipped: none
    assert clipped.any() and (~lifting & ~clipped).any()


def _continuous(m: WindModel, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The augmented model's x' by its pieces: the vehicle's, the gusts' A x_g, the lag's (u - act) / T."""
    g = m._gust_slice
    act = x[-2:] if m.params.motor_lag else u
    d = np.concatenate([m._vehicle_derivative(x[:6], act, *m._wind(x[g])), m._gusts[0] @ x[g]])
    if m.params.motor_lag:
        d = np.concatenate([d, (u - act) / m.params.motor_time_constant_s])
    return d


@pytest.mark.parametrize("gust_model", ["gauss_markov", "dryden"])
@pytest.mark.parametrize("settings", ON)
def test_jacobians_with_the_settings_on_against_finite_differences(gust_model, settings):
    """The model's continuous Jacobian and the accelerometer's (at an age, so that the lag's run back counts)
    against central differences of x' and of h."""
    m = model(gust_model, **settings)
    x, u, h = _state(m), np.array([15.0, 0.1]), 1e-6
    numeric = np.array([(_continuous(m, x + h * e, u) - _continuous(m, x - h * e, u)) / (2 * h)
                        for e in np.eye(m.n_x)]).T
    np.testing.assert_allclose(m.jacobian(x, u), numeric, rtol=1e-6, atol=1e-6)
    imu = DragAccelerometer(m, np.eye(3), age_s=0.006, thrust_n=15.0, torque_n=0.1)
    numeric = np.array([(imu.h(x + h * e) - imu.h(x - h * e)) / (2 * h) for e in np.eye(m.n_x)]).T
    np.testing.assert_allclose(imu.jacobian(x), numeric, rtol=1e-6, atol=1e-7)
    assert np.abs(numeric[:2, 3]).max() > 0.01  # the inflow's part is there to be checked


def test_the_lag_steps_exactly_and_the_sensor_sees_the_delivered_thrust():
    """F_act after a step is ``u + (act - u) exp(-dt / T)``; with act equal to the command the vehicle moves as the
    model without a lag does (bit for bit); the reading at age 0 is the drag plus ``(F - F_act) / m``."""
    lagged, plain = model(motor_time_constant_s=0.03), model()
    x, u = _state(lagged), np.array([15.0, 0.1])
    out = lagged.propagate(x, u)
    np.testing.assert_allclose(out[-2:], u + (x[-2:] - u) * math.exp(-DT / 0.03), rtol=1e-15)
    x[-2:] = u
    np.testing.assert_array_equal(lagged.propagate(x, u)[:-2], plain.propagate(x[:-2], u))
    x[-2] = 13.0
    imu = DragAccelerometer(lagged, np.eye(3), thrust_n=15.0, torque_n=0.1)
    at_act = DragAccelerometer(plain, np.eye(3), thrust_n=13.0).h(x[:-2])
    np.testing.assert_allclose(imu.h(x), at_act + [0.0, 2.0 / 1.5, 0.0], rtol=1e-14, atol=1e-14)
    assert lagged.state_names[-2:] == ("F_act", "tau_act")
    full = lagged.full_params(default_params(DT, accel_x_mps2=0.1, accel_z_mps2=0.1, tau_x_s=3.0, tau_z_s=0.4,
                                             measurement_var_m2=0.01))
    np.testing.assert_array_equal(full.x0[-2:], [1.5 * 9.81, 0.0])
    assert full.P0.shape == (lagged.n_x, lagged.n_x) and np.all(np.diag(full.Q)[-2:] > 0)
    with pytest.raises(ValueError, match="commanded torque"):
        DragAccelerometer(lagged, np.eye(3), age_s=0.005, thrust_n=15.0).h(x)


def test_the_settings_off_change_nothing():
    """Given at their defaults the settings leave the model's propagation, Jacobian and accelerometer bit for bit."""
    plain = model()
    off = plain.with_settings({"inflow_model": "linear", "motor_time_constant_s": 0.0, "rotor_arm_m": 0.3,
                               "max_rotor_thrust_n": 7.0, "rotor_height_m": 0.03, "rotor_drag_model": "lumped"})
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.normal(size=(9, 6)) * [5, 5, 4, 4, 0.6, 1], rng.normal(size=(9, 2))])
    u = np.array([14.0, 0.05])
    assert off.state_names == plain.state_names
    np.testing.assert_array_equal(off.propagate(x, u), plain.propagate(x, u))
    np.testing.assert_array_equal(off.transition_matrix(x[0], u), plain.transition_matrix(x[0], u))
    a, b = (DragAccelerometer(m, np.eye(3), age_s=0.004, thrust_n=14.0) for m in (off, plain))
    np.testing.assert_array_equal(a.h(x), b.h(x))
    np.testing.assert_array_equal(a.jacobian(x[0]), b.jacobian(x[0]))


def test_the_wind_filters_take_the_rotor_geometry_from_the_scenario(tmp_path):
    from quadsim.filters.builtin import wind_model

    path = tmp_path / "s.yaml"
    path.write_text("vehicle: {preset: realistic, rotor_radius_m: 0.1, arm_length_m: 0.25}\n"
                    "wind: {model: von_karman, w20_mps: 23.15}\n")
    config = load_scenario(path)
    p = wind_model(config).params
    assert (p.rotor_disc_area_m2, p.rotor_pitch_speed_mps, p.rotor_arm_m) == (
        rotors.disc_area(config.vehicle), 12.8, 0.25)
    assert (p.max_rotor_thrust_n, p.rotor_height_m) == (config.vehicle.max_rotor_thrust_n, 0.03)
    assert p.rotor_drag_model == "lumped" and not p.clips_lag  # the clip acts only with a filter's motor lag
    assert p.inflow_model == "linear" and p.motor_time_constant_s == 0.0  # off unless a filter's settings say


@pytest.mark.parametrize("text, fragment", [
    ("inflow_model: quadratic", "inflow_model must be one of ('linear', 'momentum'), got 'quadratic'"),
    ("motor_time_constant_s: -0.03", "motor_time_constant_s must be a finite number >= 0, got -0.03"),
    ("rotor_disc_area_m2: 0", "rotor_disc_area_m2 must be a positive finite number"),
    ("{inflow_model: momentum, rotor_pitch_speed_mps: 3.0}", "rotor_pitch_speed_mps must exceed the hover induced"),
    ("rotor_arm_m: .nan", "rotor_arm_m must be a finite number >= 0"),
])
def test_bad_settings_are_refused_in_one_line(tmp_path, text, fragment):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"filter: ukf_wind\nmodel: {text if text.startswith('{') else '{' + text + '}'}\n")
    with pytest.raises(ConfigError) as err:
        load_filter_params(bad)
    message = str(err.value)
    assert len(message.splitlines()) == 1 and fragment in message and str(bad) in message, message


def test_the_aware_params_file_loads():
    from quadsim.config import CONFIG_DIR

    params = load_filter_params(CONFIG_DIR.parent / "studies" / "params" / "ukf_wind_aware.yaml")
    assert params.filter == "ukf_wind"
    assert params.model == {"inflow_model": "momentum", "motor_time_constant_s": 0.03,
                            "rotor_drag_model": "per_rotor"}


@pytest.mark.parametrize("settings", ON)
def test_the_aware_terms_take_one_state_and_the_populations_refuse_them(settings):
    """The momentum inflow's and the lag's Jacobian terms are written for one state: a batch of states is refused
    in one line by the model's and the accelerometer's Jacobians (the accelerometer says so: ``batched_jacobian``
    False, so the filters take it state by state), and the batched wind filters refuse a model with them on."""
    from estimators.wind import BatchedWindEKF, BatchedWindUKF

    m = model(**settings)
    x, u = _state(m), np.array([15.0, 0.1])
    batch = np.stack([x, x])
    assert not m.takes_batches and model().takes_batches
    with pytest.raises(ValueError, match="takes one state"):
        m.jacobian(batch, u)
    imu = DragAccelerometer(m, np.eye(3), thrust_n=15.0, torque_n=0.1)
    assert not imu.batched_jacobian and DragAccelerometer(model(), np.eye(3), thrust_n=15.0).batched_jacobian
    with pytest.raises(ValueError, match="takes one state"):
        imu.jacobian(batch)
    params = m.full_params(default_params(DT, accel_x_mps2=0.1, accel_z_mps2=0.1, tau_x_s=3.0, tau_z_s=0.4,
                                          measurement_var_m2=0.01))
    for kind in (BatchedWindEKF, BatchedWindUKF):
        with pytest.raises(ValueError, match="no population over seeds with the momentum inflow, a motor lag or"):
            kind([params, params], m)


def test_a_batch_of_states_without_the_aware_terms_is_each_states_jacobian():
    """With the settings off, the rotor terms' Jacobians of a batch are those of its states one by one."""
    m = model()
    rng = np.random.default_rng(5)
    xs = np.column_stack([rng.normal(size=(4, 6)) * [5, 5, 4, 4, 0.6, 1], rng.normal(size=(4, 2))])
    u = np.array([14.0, 0.05])
    np.testing.assert_array_equal(m.jacobian(xs, u)[2], m.jacobian(xs[2], u))
    np.testing.assert_array_equal(m.rotor_jacobian(xs, 14.0)[1], m.rotor_jacobian(xs[1], 14.0))
    imu = DragAccelerometer(m, np.eye(3), thrust_n=14.0)
    np.testing.assert_array_equal(imu.jacobian(xs)[3], imu.jacobian(xs[3]))


def test_the_lag_heads_for_the_clipped_rotor_thrusts():
    """With a finite ``max_rotor_thrust_n`` the lag's target is the command mixed into rotors, each clipped to [0,
    max] and mixed back (by hand: F = 16, tau = 1 N m, l = 0.2 gives 10.5 and 5.5 N, the front clipped to 9 N:
    F = 14.5 N, tau = 0.7 N m); the accelerometer runs the lag back towards that target."""
    m = model(motor_time_constant_s=0.03, max_rotor_thrust_n=9.0)
    np.testing.assert_allclose(m.lag_target(np.array([16.0, 1.0])), [14.5, 0.7], rtol=1e-15)
    for within in ([14.0, 0.1], [13.3, 0.0731]):  # within the limits: the command itself, bit for bit
        np.testing.assert_array_equal(m.lag_target(np.array(within)), within)
    x, u = _state(m), np.array([16.0, 1.0])
    out = m.propagate(x, u)
    np.testing.assert_allclose(out[-2:], [14.5, 0.7] + (x[-2:] - [14.5, 0.7]) * math.exp(-DT / 0.03), rtol=1e-14)
    x[-2:] = [14.5, 0.7]  # at the target: the reading sees it at any age, its pitch rate off by the carried gap
    age = 0.006
    imu = DragAccelerometer(m, np.eye(3), age_s=age, thrust_n=16.0, torque_n=1.0)
    still = DragAccelerometer(m, np.eye(3), age_s=0.0, thrust_n=16.0, torque_n=1.0)
    np.testing.assert_allclose(imu.h(x)[:2], still.h(x)[:2], rtol=1e-13)
    assert math.isclose(still.h(x)[1] - DragAccelerometer(model(), np.eye(3), thrust_n=14.5).h(x[:-2])[1],
                        1.5 / 1.5, rel_tol=1e-12)  # f_z + F / m took off 16 N, the rotors give 14.5 N
    np.testing.assert_allclose(imu.h(x)[2], x[5] - (0.7 - 1.0) * age / 0.057, rtol=1e-13)


def test_the_per_rotor_drag_is_the_truths():
    """With ``rotor_drag_model: per_rotor`` the model's body-x rotor drag and its moment on q' equal the truth's
    (``quadsim.world.rotors``: each rotor's drag at its own thrust and air velocity at the rotor height, and the
    wrench about the centre of mass) at an uneven split of the thrust and a pitch rate, to 1e-12."""
    height, arm, mass, inertia = 0.03, 0.2, 1.5, 0.057
    m = model(rotor_drag_model="per_rotor", rotor_height_m=height, rotor_arm_m=arm, inflow_per_mps=0.0)
    x = _state(m)
    thrust, torque = 15.0, 0.8
    accels = m._rotor_accels(x, thrust, torque)
    u, w, theta, q = x[2:6]
    wind_x, wind_z = m._wind(x[m._gust_slice])
    vx, vz = u * math.cos(theta) + w * math.sin(theta), u * math.sin(theta) - w * math.cos(theta)
    v_par, _ = rotors.rotor_air_velocity(vx, vz, q, theta, wind_x, wind_z, arm, height)
    hover = 0.5 * mass * 9.81
    k = 0.5 * mass * 0.25
    front, rear = thrust / 2 + torque / (2 * arm), thrust / 2 - torque / (2 * arm)
    drags = [rotors.rotor_drag_force(v_par, t, hover, k) for t in (front, rear)]
    fx, fz, my = rotors.rotor_wrench(theta, *drags, 0.0, 0.0, arm, height)
    body_x = fx * math.cos(theta) + fz * math.sin(theta)  # the world force back along body x
    np.testing.assert_allclose(accels[0], body_x / mass, rtol=1e-12)
    np.testing.assert_allclose(accels[2], -my / inertia, rtol=1e-12)  # xfrc's y moment is nose-down positive
    assert abs(accels[2]) > 0.1 and accels[1] == 0.0


def test_the_gyro_takes_off_the_rotors_moment_over_the_readings_mean_age():
    """With moments of the rotors (per-rotor drag at a height, momentum inflow) ``h_q`` is the state's rate less
    that moment held over ``lag_age_s`` (the trial carried the rate under the commanded torque alone); the lag's
    run back takes ``lag_age_s`` too; without it both take ``age_s``."""
    m = model(rotor_drag_model="per_rotor", rotor_height_m=0.03, inflow_model="momentum")
    x = _state(m)
    imu = DragAccelerometer(m, np.eye(3), age_s=0.003, lag_age_s=0.0045, thrust_n=15.0)
    moment = m._rotor_accels(x, 15.0, 0.0)[2]
    assert abs(moment) > 0.1
    np.testing.assert_allclose(imu.h(x)[2], x[5] - moment * 0.0045, rtol=1e-14)
    lagged = model(motor_time_constant_s=0.03)
    a, b = (DragAccelerometer(lagged, np.eye(3), age_s=age, lag_age_s=lag, thrust_n=15.0, torque_n=0.1)
            for age, lag in ((0.002, 0.0045), (0.0045, None)))
    np.testing.assert_array_equal(a.h(_state(lagged)), b.h(_state(lagged)))


def test_the_imus_mean_age_is_that_of_its_physics_steps():
    """An averaging 250 Hz IMU on 1 ms physics steps sampled at 8 ms read the steps starting at 4..7 ms: seen
    from 10 ms their mean age is 4.5 ms (its random-walk age, ``seen_age_s``, 2 ms plus a third of 4 ms); a point
    sample's is its own age."""
    from quadsim.world.sensors import ImuSensor

    averaging = ImuSensor(rate_hz=250.0, averaging=True)
    assert math.isclose(averaging.mean_age_s(0.008, 0.010, 0.001), 0.0045, abs_tol=1e-12)
    assert math.isclose(averaging.seen_age_s(0.008, 0.010), 0.002 + 0.004 / 3, abs_tol=1e-12)
    assert math.isclose(ImuSensor(rate_hz=250.0, averaging=False).mean_age_s(0.008, 0.010, 0.001), 0.002,
                        abs_tol=1e-12)
