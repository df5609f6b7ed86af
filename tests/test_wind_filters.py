"""The wind-augmented EKF and UKF: their model against the truth's drag and finite differences, the exact gust
discretisation, equality with the 6-state filters when the wind is switched off, NEES consistency on a matched
truth, the model settings and params-file mismatch knob, tuning, and the cascade's disturbance feed-forward."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from estimators import EKF, UKF, FilterParams, Measurement, default_params, position_measurement
from estimators.model import QuadrotorModel, QuadrotorParams
from estimators.wind import WindEKF, WindModel, WindParams, WindUKF
from quadsim.config import CONFIG_DIR, ConfigError
from quadsim.loading import load_filter_params, load_scenario
from quadsim.experiment.metrics import chi2_mean_bounds
from quadsim.world.aero import drag_force

CAT5 = dict(sigma_u_mps=13.2, sigma_w_mps=7.0, length_u_m=67.4, length_w_m=10.0, airspeed_mps=70.0)
DT = 0.01
HOVER = np.array([1.5 * 9.81, 0.0])


def wind_model(**changes) -> WindModel:
    return WindModel(WindParams(**{**CAT5, **changes}), DT)


def vehicle_params(**options) -> FilterParams:
    return default_params(DT, accel_x_mps2=0.5, accel_z_mps2=0.5, tau_x_s=1.0, tau_z_s=0.14,
                          measurement_var_m2=0.01, **options)


def test_drag_is_the_truths_equation():
    """The model's drag acceleration is quadsim.world.aero's force / m for the same world velocity and wind."""
    rng = np.random.default_rng(1)
    for gust_model in ("gauss_markov", "dryden"):
        m = wind_model(gust_model=gust_model, mean_wind_mps=3.0)
        x = rng.normal(size=(20, m.n_x)) * 8.0
        x[:, :6] *= np.array([1, 1, 3, 3, 0.5, 1]) / 8.0
        u, w, th = x[:, 2], x[:, 3], x[:, 4]
        v_world = np.stack([u * np.cos(th) + w * np.sin(th), u * np.sin(th) - w * np.cos(th)], axis=1)
        wind = np.stack([x[:, 6] + 3.0, -x[:, 7]], axis=1)  # u_g north, w_g positive down
        expected = drag_force(v_world - wind, 1.225, np.array([0.05, 0.1])) / 1.5
        np.testing.assert_allclose(m.drag_accel(x), expected, rtol=1e-13, atol=1e-15)


def _continuous(m: WindModel, x, u):
    """x' of the augmented model: the vehicle's with drag, the gusts' linear dynamics."""
    wx, wz = m._wind(x[6:])
    return np.concatenate([m._vehicle_derivative(x[:6], u, wx, wz), m._gusts[0] @ x[6:]])


@pytest.mark.parametrize("gust_model", ["gauss_markov", "dryden", "none"])
def test_jacobian_against_finite_differences(gust_model):
    m = wind_model(gust_model=gust_model, mean_wind_mps=2.0)
    rng = np.random.default_rng(2)
    u = np.array([16.0, 0.02])
    for _ in range(10):
        x = np.concatenate([rng.normal(size=6) * [5, 5, 4, 4, 0.6, 1], rng.normal(size=m.n_x - 6) * 10])
        A = m.jacobian(x)
        eps = 1e-6
        fd = np.column_stack([(_continuous(m, x + e, u) - _continuous(m, x - e, u)) / (2 * eps)
                              for e in np.eye(m.n_x) * eps])
        np.testing.assert_allclose(A, fd, rtol=1e-6, atol=1e-7)


def test_transition_matrix_is_second_order_close_to_the_step_jacobian():
    """Phi (4th-order Taylor of A dt at the step's start, the gust block exact) against finite differences of
    propagate: they differ by the Jacobian's change along the step, O(dt^2), so halving dt quarters the gap."""
    rng = np.random.default_rng(3)
    x = np.concatenate([[0, 10, 3, -1, 0.3, 0.5], rng.normal(size=2) * 10])
    u = np.array([16.0, 0.02])
    gaps = []
    for dt in (0.01, 0.005):
        m = dataclasses.replace(wind_model(), dt_s=dt)
        eps = 1e-6
        fd = np.column_stack([(m.propagate(x + e, u) - m.propagate(x - e, u)) / (2 * eps) for e in np.eye(8) * eps])
        Phi = m.transition_matrix(x, u)
        np.testing.assert_allclose(Phi[6:, 6:], fd[6:, 6:], rtol=1e-8, atol=1e-10)
        gaps.append(np.abs(Phi - fd).max())
    assert gaps[0] < 0.03 and 3.0 < gaps[0] / gaps[1] < 5.0, gaps  # measured: 0.017, ratio 3.9


def test_gust_discretisation_is_exact():
    m = wind_model()
    tau = np.array([67.4, 10.0]) / 70.0
    sigma = np.array([13.2, 7.0])
    np.testing.assert_allclose(np.diag(m.gust_transition), np.exp(-DT / tau), rtol=1e-13)
    np.testing.assert_allclose(m.gust_process_noise, np.diag(sigma**2 * (1 - np.exp(-2 * DT / tau))), rtol=1e-11,
                               atol=1e-12)
    np.testing.assert_allclose(m.gust_stationary_covariance, np.diag(sigma**2), rtol=1e-12)
    # gust states alone move exactly (no RK4 error): a = exp(-dt/tau) to rounding
    x = np.array([0, 10, 0, 0, 0, 0, 5.0, -4.0])
    np.testing.assert_allclose(m.propagate(x, HOVER)[6:], x[6:] * np.exp(-DT / tau), rtol=1e-14)
    d = wind_model(gust_model="dryden")
    P, Phi, Qd = d.gust_stationary_covariance, d.gust_transition, d.gust_process_noise
    assert P[0, 0] == pytest.approx(13.2**2, rel=1e-12) and P[1, 1] == pytest.approx(7.0**2, rel=1e-12)
    np.testing.assert_allclose(Phi @ P @ Phi.T + Qd, P, rtol=1e-10, atol=1e-9)  # stationary in discrete time too


def _hover_data(n_steps=300, seed=0):
    """Commands and noisy position readings of a vehicle drifting in the model's own gusty dynamics."""
    rng = np.random.default_rng(seed)
    m = wind_model()
    x = np.concatenate([[0.0, 10.0, 0, 0, 0, 0], [6.0, -3.0]])
    commands, readings = [], []
    for k in range(n_steps):
        u = HOVER + [0.5 * np.sin(0.05 * k), 0.01 * np.cos(0.1 * k)]
        x = m.propagate(x, u)
        commands.append(u)
        readings.append(x[:2] + rng.normal(scale=0.1, size=2))
    return np.array(commands), np.array(readings)


def _run(f, commands, readings, n_vehicle=6):
    xs, Ps = [], []
    gps = position_measurement(f.params.R)
    for k, (u, z) in enumerate(zip(commands, readings)):
        f.predict(u)
        f.update(Measurement((k + 1) * DT, z, gps))
        xs.append(np.array(f.x[:n_vehicle]))
        Ps.append(np.array(f.P[:n_vehicle, :n_vehicle]))
    return np.array(xs), np.array(Ps)


@pytest.mark.parametrize("plain, wind", [(EKF, WindEKF), (UKF, WindUKF)])
def test_without_wind_states_equals_the_6_state_filter(plain, wind):
    """gust_model 'none' and no drag: the wind filter is the 6-state filter (its generic RK4 against the analytic
    model's fast path: equal to rounding, 1e-12 over 300 steps)."""
    commands, readings = _hover_data()
    params = vehicle_params()
    m = wind_model(gust_model="none", cda_x_m2=0.0, cda_z_m2=0.0)
    assert m.state_names == QuadrotorModel.state_names
    x6, P6 = _run(plain(params, QuadrotorModel(QuadrotorParams(), DT)), commands, readings)
    xw, Pw = _run(wind(params, m), commands, readings)
    np.testing.assert_allclose(xw, x6, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Pw, P6, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("plain, wind", [(EKF, WindEKF), (UKF, WindUKF)])
def test_decoupled_gust_states_leave_the_6_state_filter_unchanged(plain, wind):
    """Gust states present but no drag (CdA = 0): they are decoupled, and the vehicle estimate is the 6-state
    filter's (the UKF with the same sigma-point spread n + kappa)."""
    commands, readings = _hover_data()
    params = vehicle_params()
    m = wind_model(cda_x_m2=0.0, cda_z_m2=0.0)
    x6, P6 = _run(plain(params, QuadrotorModel(QuadrotorParams(), DT)), commands, readings)
    f = wind(params.replace(kappa=params.kappa - 2.0), m)
    assert f.state_names[6:] == ("u_g", "w_g") and f.P.shape == (8, 8)
    xw, Pw = _run(f, commands, readings)
    np.testing.assert_allclose(xw, x6, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Pw, P6, rtol=1e-10, atol=1e-15)


def _matched_nees(cls, m: WindModel, n_runs: int, n_steps: int, seed: int) -> np.ndarray:
    """NEES (all states) at the last step of ``n_runs`` independent runs of truth drawn from the filter's own
    model: x0 ~ N(x0, P0), x_{k+1} = propagate(x_k, u) + N(0, Q), z = position + N(0, R)."""
    params = m.full_params(vehicle_params())
    rng = np.random.default_rng(seed)
    Lq, Lp, Lr = (np.linalg.cholesky(M) for M in (params.Q, params.P0, params.R))
    x = params.x0 + rng.standard_normal((n_runs, m.n_x)) @ Lp.T
    filters = [cls(params, m) for _ in range(n_runs)]
    gps = position_measurement(params.R)
    for k in range(n_steps):
        u = HOVER + [0.3 * np.sin(0.07 * k), 0.0]
        x = m.propagate(x, u) + rng.standard_normal((n_runs, m.n_x)) @ Lq.T
        z = x[:, :2] + rng.standard_normal((n_runs, 2)) @ Lr.T
        for f, zi in zip(filters, z):
            f.predict(u)
            f.update(Measurement((k + 1) * DT, zi, gps))
    return np.array([(f.x - xi) @ np.linalg.solve(f.P, f.x - xi) for f, xi in zip(filters, x)])


MODERATE = dict(sigma_u_mps=3.0, sigma_w_mps=2.0)  # gusts of MIL-F-8785C moderate turbulence


@pytest.mark.parametrize("cls, settings", [(WindEKF, MODERATE), (WindUKF, MODERATE), (WindUKF, {}),
                                           (WindUKF, {"gust_model": "dryden", **MODERATE})],
                         ids=["ekf-moderate", "ukf-moderate", "ukf-cat5", "ukf-dryden-moderate"])
def test_nees_consistent_on_a_matched_truth(cls, settings):
    """Mean NEES of 50 independent runs (one chi-square(n) sample each, at the last of 50 steps) inside the
    two-sided 99% interval of the mean of 50 chi-square(n) variables. Fixed seed; a consistent filter fails it
    with probability 1%, one whose covariance is off by 30% almost surely.

    The EKF is tested at moderate gusts only: at Category 5's (sigma_u 13 m/s) the air speed crosses zero, where
    the drag's Jacobian 2 k |v_air| vanishes, and the linearisation is over-confident on its own model (mean NEES
    17.9 of 8 with this seed; the UKF 7.97)."""
    m = wind_model(**settings)
    nees = _matched_nees(cls, m, n_runs=50, n_steps=50, seed=11)
    lo, hi = chi2_mean_bounds(m.n_x, len(nees), confidence=0.99)
    assert lo <= nees.mean() <= hi, (nees.mean(), lo, hi)


def test_settings_scale_the_model_and_unknown_ones_are_refused():
    m = wind_model()
    s = m.with_settings({"gust_sigma_scale": [2.0, 0.5], "gust_tau_scale": [1.0, 3.0], "cda_x_m2": 0.02,
                         "mass_kg": 2.0})
    assert s.params.sigma_u_mps == pytest.approx(26.4) and s.params.sigma_w_mps == pytest.approx(3.5)
    assert s.params.tau_s == pytest.approx((67.4 / 70, 30.0 / 70)) and s.params.cda_x_m2 == 0.02
    assert s.params.vehicle.mass_kg == 2.0
    with pytest.raises(ValueError, match="unknown model setting 'cdax'"):
        m.with_settings({"cdax": 1.0})
    with pytest.raises(ValueError, match="gust_sigma_scale must be positive"):
        m.with_settings({"gust_sigma_scale": [0.0, 1.0]})
    # the filter applies its params' settings: the gust blocks follow the scaled sigma
    f = WindUKF(vehicle_params(model_settings={"gust_sigma_scale": [2.0, 1.0]}), m)
    assert f.P[6, 6] == pytest.approx(26.4**2) and f.P[7, 7] == pytest.approx(49.0)
    with pytest.raises(ValueError, match="takes no settings"):
        EKF(vehicle_params(model_settings={"cda_x_m2": 0.1}), QuadrotorModel(QuadrotorParams(), DT))


def test_params_file_model_settings(tmp_path):
    from quadsim.filters import default_params_for
    from quadsim.filters.builtin import WIND_DRAG_NOISE

    good = tmp_path / "wind.yaml"
    good.write_text("filter: ukf_wind\nmodel:\n  cda_x_m2: 0.04\n  gust_tau_scale: [2.0, 1.0]\n  gust_model: dryden\n")
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    params = load_filter_params(good).apply(default_params_for("ukf_wind", config))
    # the file's settings join the filter's default ones (its drag noise)
    assert dict(params.model_settings) == {"drag_noise_mps2": WIND_DRAG_NOISE["ukf_wind"], "cda_x_m2": 0.04,
                                           "gust_model": "dryden", "gust_tau_scale": (2.0, 1.0)}
    good.write_text("filter: ukf_wind\nmodel:\n  drag_noise_mps2: 0.2\n")
    assert load_filter_params(good).apply(default_params_for("ukf_wind", config)).model_settings == \
        {"drag_noise_mps2": 0.2}
    bad = tmp_path / "bad.yaml"
    bad.write_text("model:\n  cda: 0.04\n")
    with pytest.raises(ConfigError) as err:
        load_filter_params(bad)
    assert err.value.key == "model.cda" and str(bad) in str(err.value)
    bad.write_text("model:\n  gust_model: karman\n")
    with pytest.raises(ConfigError, match="gust_model must be one of"):
        load_filter_params(bad)


def test_scenario_defaults_and_disturbance_of_the_registered_filters():
    from quadsim.filters import default_params_for, model_of
    from quadsim.filters import resolve
    from quadsim.wind import gust_model

    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    entry = resolve("ukf_wind")
    m = model_of(entry, config)
    sigma = gust_model(config.wind).stationary_std()
    assert (m.params.sigma_u_mps, m.params.sigma_w_mps) == pytest.approx(tuple(sigma))
    assert m.params.tau_s == pytest.approx((67.4 / 70.0, 10.0 / 70.0), rel=1e-2)
    assert (m.params.cda_x_m2, m.params.cda_z_m2, m.params.air_density_kgpm3) == (0.05, 0.1, 1.225)
    params = default_params_for("ukf_wind", config)
    assert params.n_x == 6  # the vehicle's: the gust blocks come from the model
    f = entry.build(params, m, np.random.default_rng(0))
    assert f.state_names == m.state_names and f.x.shape == (8,)
    np.testing.assert_array_equal(f.disturbance_accel, m.drag_accel(f.x))


# --- the cascade's feed-forward ---------------------------------------------------------------------------------

def _cascade(feed_forward=1.0):
    from quadsim.control.cascade import Cascade, CascadeGains

    config = load_scenario(CONFIG_DIR / "hold_mil_severe.yaml")
    return Cascade(config, CascadeGains(feed_forward=feed_forward))


def test_feed_forward_off_is_the_plain_cascade_and_on_subtracts_the_drag():
    rng = np.random.default_rng(5)
    plain, off, on, shifted = _cascade(), _cascade(0.0), _cascade(1.0), _cascade()
    for k in range(50):
        estimate = np.array([0.3, 10.2, 0.5, -0.2, 0.05, 0.1]) + rng.normal(scale=0.1, size=6)
        d = rng.normal(scale=2.0, size=2)
        off.disturbance_accel = on.disturbance_accel = d
        ref = plain.reference.at(k * DT)
        shifted.reference = type("Shifted", (), {"at": lambda self, t, r=ref, d=d: dataclasses.replace(
            r, acceleration=r.acceleration - d)})()
        a, b, c = (f.command(k * DT, estimate) for f in (plain, off, on))  # one call each: the integral moves
        np.testing.assert_array_equal(b, a)  # bit-identical
        np.testing.assert_array_equal(c, shifted.command(k * DT, estimate))
        assert not np.array_equal(c, a)
    with pytest.raises(ValueError, match="feed_forward"):
        _cascade(1.5)


def test_closed_loop_without_feed_forward_flies_as_without_a_disturbance(monkeypatch):
    """A closed-loop flight on ukf_wind with control.gains.feed_forward = 0 equals the same flight whose
    controller is never given the disturbance; with the feed-forward on it differs."""
    from quadsim import filters
    from quadsim.experiment import estimator_run, trial

    config = load_scenario(CONFIG_DIR / "hold_mil_severe.yaml")
    params = {"ukf_wind": filters.default_params_for("ukf_wind", config)}
    off = dataclasses.replace(config, control=dataclasses.replace(config.control, gains={"feed_forward": 0.0}))
    a = trial.run_trial(off, seed=3, duration_s=1.0, filters=params)
    on = trial.run_trial(config, seed=3, duration_s=1.0, filters=params)
    monkeypatch.setattr(estimator_run.EstimatorRun, "disturbance_accel", property(lambda self: None))
    b = trial.run_trial(config, seed=3, duration_s=1.0, filters=params)
    np.testing.assert_array_equal(a.truth.state, b.truth.state)
    np.testing.assert_array_equal(a.truth.command, b.truth.command)
    assert not np.array_equal(on.truth.command, b.truth.command)


def test_tune_cli_runs_on_a_wind_filter(tmp_path):
    out = tmp_path / "ekf_wind.yaml"
    result = subprocess.run([sys.executable, "-m", "quadsim.tune", "--filter", "ekf_wind", "--duration", "0.3",
                             "--generations", "2", "--population", "4", "--out", str(out), "--no-progress"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    tuned = load_filter_params(out)
    assert tuned.filter == "ekf_wind" and set(tuned.model) == {"gust_sigma_scale", "gust_tau_scale", "drag_noise_mps2"}
    assert len(tuned.q) == 6 and len(tuned.model["gust_sigma_scale"]) == len(tuned.model["gust_tau_scale"]) == 2
    assert 0.01 <= tuned.model["drag_noise_mps2"] <= 3.0


def test_metrics_give_the_wind_rmse_of_filters_with_gust_states():
    from quadsim.campaign import flatten_metrics
    from quadsim.experiment.metrics import metrics_dict
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_params_for

    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    result = run_trial(config, seed=2, duration_s=1.0,
                       filters={n: default_params_for(n, config) for n in ("ukf", "ukf_wind")})
    m = metrics_dict(result, 1.0)
    record, gust = result.filters["ukf_wind"], result.truth.gust[1:]
    i = record.state_names.index("w_g")
    assert m["filters"]["ukf_wind"]["wind_rmse"]["w_g"] == pytest.approx(
        np.sqrt(np.mean((record.x_all[:, i] - gust[:, 1]) ** 2)), rel=1e-12)
    assert m["gust_rms"]["u_g"] == pytest.approx(np.sqrt(np.mean(gust[:, 0] ** 2)), rel=1e-12)
    assert "wind_rmse" not in m["filters"]["ukf"]
    assert flatten_metrics(m, "ukf")["wind_rmse_u_g"] is None
    row = flatten_metrics(m, "ukf_wind")
    assert row["wind_rmse_u_g"] == m["filters"]["ukf_wind"]["wind_rmse"]["u_g"] and row["gust_rms_w_g"] > 0


# --- the accelerometer --------------------------------------------------------------------------------------------

def test_the_drag_accelerometer_jacobian_is_the_derivative_of_its_h():
    """The EKF fuses an IMU reading less the thrust through ``DragAccelerometer``: its analytic Jacobian (through
    the air velocity, the gusts and the turn into the body frame) against central differences, at states pitched
    and moving through gusts of either sign (1e-7: the differences' rounding at step 1e-6)."""
    from estimators.wind import DragAccelerometer, WindModel, WindParams

    rng = np.random.default_rng(11)
    for gust_model in ("gauss_markov", "dryden", "none"):
        model = WindModel(WindParams(gust_model=gust_model, mean_wind_mps=3.0))
        sensor = DragAccelerometer(model, np.eye(3))
        for _ in range(5):
            x = rng.normal(0.0, 4.0, model.n_x)
            x[4] = rng.uniform(-0.6, 0.6)
            numeric = np.empty((3, model.n_x))
            for i in range(model.n_x):
                step = np.zeros(model.n_x)
                step[i] = 1e-6
                numeric[:, i] = (sensor.h(x + step) - sensor.h(x - step)) / 2e-6
            np.testing.assert_allclose(sensor.jacobian(x), numeric, rtol=0, atol=1e-7)


def test_the_wind_filters_fuse_the_accelerometer_and_see_the_gusts():
    """With the px4_like IMU the wind filters fuse the whole reading (the NIS of the imu has 3 degrees of freedom,
    the gyro alone 1 for the others), and the accelerometer makes the gusts observable: over 10 s of severe gusts
    ukf_wind's u_g error is below 0.15 of the gusts' RMS and its w_g error below 0.35 (measured 0.10 and 0.23)."""
    from quadsim.config import CONFIG_DIR, with_sensor_preset
    from quadsim.loading import load_scenario
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_params_for

    config = with_sensor_preset(load_scenario(CONFIG_DIR / "mil_severe.yaml"), "px4_like")
    result = run_trial(config, seed=0, duration_s=10.0,
                       filters={n: default_params_for(n, config) for n in ("ukf_wind", "ukf")})
    assert result.filters["ukf_wind"].nis_by_sensor["imu"][1] == 3
    assert result.filters["ukf"].nis_by_sensor["imu"][1] == 1
    record, truth = result.filters["ukf_wind"], result.truth
    for i, bound in ((0, 0.15), (1, 0.35)):
        gust, true = record.x_all[:, 6 + i], truth.gust[1:, i]
        assert np.sqrt(np.mean((gust - true) ** 2)) < bound * np.sqrt(np.mean(true**2))


# --- readings of the past: the gusts' change since the reading ----------------------------------------------------

def test_gust_change_covariance_is_the_shaping_filters_own():
    """Gauss-Markov gusts move by sigma^2 (1 - exp(-2 age / tau)) per axis in ``age`` (exact, Van Loan), nothing at
    age 0 or without gust states; the Dryden w_g by its filter's own one-step noise."""
    model = wind_model()
    tau_u, tau_w = model.params.tau_s
    for age in (1e-3, 4e-3, 0.05):
        expected = np.diag([13.2**2 * (1 - np.exp(-2 * age / tau_u)), 7.0**2 * (1 - np.exp(-2 * age / tau_w))])
        np.testing.assert_allclose(model.gust_change_covariance(age), expected, rtol=1e-10, atol=1e-14)
    np.testing.assert_array_equal(model.gust_change_covariance(0.0), np.zeros((2, 2)))
    np.testing.assert_array_equal(wind_model(gust_model="none").gust_change_covariance(0.004), np.zeros((2, 2)))
    dryden = wind_model(gust_model="dryden")
    one_step = WindModel(dryden.params, 0.004).gust_process_noise  # (u_g, w_g, w_g_aux) over 4 ms
    np.testing.assert_allclose(dryden.gust_change_covariance(0.004), one_step[np.ix_([0, 1], [0, 1])], rtol=1e-10)


def test_an_old_drag_reading_is_fused_with_the_gusts_change_since():
    """``DragAccelerometer.R_at``: at age 0 the reading's own R; older, R plus the gusts' change through the drag's
    sensitivity. Against simulation: a Gauss-Markov gust path, the drag seen ``age`` earlier against the drag of
    the gust now, at a state with 6 m/s of air speed along each axis; 40,000 exact gust pairs per age, so the
    residual's variance is known to ~0.7% (one sigma): the linearised covariance is within 5% of it (a 7-sigma
    bound; the drag is quadratic, so the linearisation is exact only to first order in the change)."""
    from estimators.wind import DragAccelerometer

    model = wind_model()
    R = np.diag([1e-4, 1e-4, 1e-8])
    x = np.array([0.0, 10.0, 0.0, 0.0, 0.05, 0.0, -6.0, 6.0])  # u_g -6 (air speed +6 along x), w_g +6 (down)
    assert np.array_equal(DragAccelerometer(model, R).R_at(x), R)
    rng = np.random.default_rng(5)
    tau = np.array(model.params.tau_s)
    for age in (0.002, 0.005):
        sensor = DragAccelerometer(model, R, age_s=age)
        blur = sensor.R_at(x) - R
        rho = np.exp(-age / tau)
        change = rng.standard_normal((40_000, 2)) * np.sqrt(np.diag(model.gust_change_covariance(age)))
        # the gust then, given the gust now: the same Gauss-Markov backwards (stationary, reversible)
        then = np.tile(x, (40_000, 1))
        then[:, 6:] = rho * x[6:] + change
        residual = sensor.h(then)[:, :2] - sensor.h(x)[:2]
        np.testing.assert_allclose(np.cov(residual.T), blur[:2, :2], rtol=0.05, atol=1e-6 * blur[:2, :2].max())
        assert blur[2, 2] == 0.0  # the gyro does not see the gusts


def test_seen_age_of_an_imu_reading():
    """A point sample saw the air at its sample time; an averaging one, in effect, a third of its interval before."""
    from quadsim.world.sensors import ImuSensor

    assert ImuSensor(rate_hz=250.0, averaging=False).seen_age_s(0.098, 0.1) == pytest.approx(0.002)
    assert ImuSensor(rate_hz=250.0, averaging=True).seen_age_s(0.1, 0.1) == pytest.approx(0.004 / 3)


def test_the_wind_filters_fuse_the_newest_imu_reading_of_a_step_with_its_age(monkeypatch):
    """px4_like: 250 Hz readings, 100 Hz steps, so 2 or 3 readings a step; ``ukf_wind`` is given one IMU measurement
    per step, the newest, aged by the time since it (0 or 2 ms, with a 4 ms averaging interval: plus 4/3 ms);
    ``ukf`` fuses the step's gyro readings as one, their mean."""
    from quadsim.config import with_sensor_preset
    from quadsim.experiment.estimator_run import EstimatorRun
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_params_for

    given = {"ukf_wind": [], "ukf": []}
    original = EstimatorRun._current

    def spy(self, sensor, taken, end_s):
        out = original(self, sensor, taken, end_s)
        if sensor == "imu":
            given[self.name].append((len(taken), [m for _, m in out]))
        return out

    monkeypatch.setattr(EstimatorRun, "_current", spy)
    config = with_sensor_preset(load_scenario(CONFIG_DIR / "mil_severe.yaml"), "px4_like")
    run_trial(config, seed=0, duration_s=0.5, filters={n: default_params_for(n, config) for n in given})
    for name, steps in given.items():
        assert len(steps) == 50 and {n for n, _ in steps} == {2, 3}
        assert all(len(ms) == 1 for _, ms in steps)  # one update a step
    ages = {round(ms[0].model.age_s * 1e6) for _, ms in given["ukf_wind"]}
    assert ages == {1333, 3333}
    assert all(not hasattr(ms[0].model, "age_s") for _, ms in given["ukf"])


# --- the barometer's bias ---------------------------------------------------------------------------------------

def test_a_drifting_barometer_bias_is_a_state_the_barometer_reads():
    """With a barometer bias the model carries ``b_baro`` last: a random walk (Q its variance over a step, P0 the
    starting variance plus that), untouched by the dynamics, identity in the transition; the barometer's reading
    ``h + b_baro`` reads it through its ``bias_state``."""
    from quadsim.world.sensors import BarometerSensor

    model = wind_model(baro_bias_walk_m_per_rts=0.02, baro_bias_std_m=0.5)
    assert model.state_names[-1] == "b_baro" and model.n_x == 9 and model.gust_index == (6, 7)
    assert wind_model().n_x == 8 and not wind_model().baro_bias
    p = model.full_params(vehicle_params())
    assert p.Q[8, 8] == pytest.approx(0.02**2 * DT) and p.P0[8, 8] == pytest.approx(0.25 + 0.02**2 * DT)
    assert np.count_nonzero(p.Q[8, :8]) == np.count_nonzero(p.P0[8, :8]) == 0
    x = np.array([0.0, 10.0, 1.0, -0.5, 0.1, 0.2, 3.0, -2.0, 0.7])
    assert model.propagate(x, HOVER)[8] == 0.7
    np.testing.assert_array_equal(model.propagate(x, HOVER)[:8], wind_model().propagate(x[:8], HOVER))
    Phi = model.transition_matrix(x, HOVER)
    assert Phi[8, 8] == 1.0 and np.count_nonzero(Phi[8, :8]) == np.count_nonzero(Phi[:8, 8]) == 0
    f = WindUKF(vehicle_params(), model)
    baro = BarometerSensor().measurement_model()
    np.testing.assert_array_equal(f.embedded(baro).h(x), [x[1] + x[8]])


def test_the_wind_filters_carry_the_barometer_bias_and_stay_consistent():
    """px4_like at MIL severe, seed 3, 30 s: the barometer's bias drifts 0.02 m per root second, and a filter that
    does not carry it averages the drift away at 50 Hz as if it were noise (``ukf_wind``'s mean NEES there was 51.5,
    the altitude's normalised error 28). Carrying ``b_baro``, it is 3.0: within 12 (twice the 6 of a consistent
    filter's vehicle states)."""
    from quadsim.config import with_sensor_preset
    from quadsim.experiment.metrics import metrics_dict
    from quadsim.experiment.trial import run_trial
    from quadsim.filters import default_params_for

    config = with_sensor_preset(load_scenario(CONFIG_DIR / "mil_severe.yaml"), "px4_like")
    result = run_trial(config, seed=3, duration_s=30.0, filters={"ukf_wind": default_params_for("ukf_wind", config)})
    assert result.filters["ukf_wind"].state_names[-1] == "b_baro"
    assert metrics_dict(result, 30.0)["filters"]["ukf_wind"]["nees_mean"] < 12.0
