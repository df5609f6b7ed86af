"""Wind enters MuJoCo as drag where it is claimed to (docs/reference.md, "Wind as a force")."""

import dataclasses

import numpy as np
import pytest

from estimators import model
from quadsim.config import CONFIG_DIR, InitialState, load_scenario
from quadsim.sim import TruthWorld, WindForce
from quadsim.trial import model_params, simulate_truth
from quadsim.wind import drag_force, drag_xz, gust_to_world_wind


def test_zero_air_relative_velocity_gives_zero_force():
    assert drag_xz(3.0, -2.0, 3.0, -2.0, 1.225, 0.05, 0.1) == (0.0, 0.0)
    np.testing.assert_array_equal(drag_force(np.zeros((3, 2)), 1.225, [0.05, 0.1]), np.zeros((3, 2)))


def test_drag_opposes_air_relative_velocity_with_quadratic_magnitude():
    rng = np.random.default_rng(0)
    for _ in range(20):
        v, wind = rng.normal(scale=10, size=2), rng.normal(scale=10, size=2)
        fx, fz = drag_xz(v[0], v[1], wind[0], wind[1], 1.225, 0.05, 0.1)
        v_air = v - wind
        assert np.sign(fx) == -np.sign(v_air[0]) and np.sign(fz) == -np.sign(v_air[1])
        assert abs(fx) == pytest.approx(0.5 * 1.225 * 0.05 * v_air[0] ** 2)
        assert abs(fz) == pytest.approx(0.5 * 1.225 * 0.1 * v_air[1] ** 2)


def test_wind_forced_mujoco_matches_analytic_model_plus_drag():
    """The drag, computed from the analytic state, added as an extra acceleration: MuJoCo agrees within 1e-6."""
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    config = dataclasses.replace(config, initial_state=InitialState(h=10.0, u=1.0, w=-0.5, theta=0.15, q=0.2),
                                 wind=dataclasses.replace(config.wind, cop_offset_m=0.05))
    world = TruthWorld(config.vehicle, config.timing)
    world.reset(config.initial_state.as_array())
    n_control = 200  # 2 s
    rng = np.random.default_rng(5)
    gust = config.wind.turbulence().generate(n_control * world.substeps, config.timing.physics_step_s, rng)
    wind_xz = gust_to_world_wind(gust)
    w = config.wind
    hook = WindForce(world, wind_xz, air_density_kgpm3=w.air_density_kgpm3, cda_x_m2=w.cda_x_m2,
                     cda_z_m2=w.cda_z_m2, cop_offset_m=w.cop_offset_m)
    params = model_params(config)
    command = np.array([params.mass_kg * params.gravity_mps2, 0.003])
    x = config.initial_state.as_array()
    dt = config.timing.physics_step_s
    m, J = params.mass_kg, params.pitch_inertia_kgm2
    for k in range(n_control):
        world.step(command, hook)
        for j in range(world.substeps):
            i = k * world.substeps + j
            # Drag from the analytic state's world velocity, held over the physics step like xfrc_applied.
            vx, vz = model.f(x, command, params)[:2]
            fx, fz = drag_xz(vx, vz, wind_xz[i, 0], wind_xz[i, 1], w.air_density_kgpm3, w.cda_x_m2, w.cda_z_m2)
            theta = x[4]
            # Nose-up moment (about -y) of drag at r = d (-sin theta, 0, cos theta): a push along +x above the
            # centre of mass pitches the nose down.
            moment = -w.cop_offset_m * (np.cos(theta) * fx + np.sin(theta) * fz)

            def f_wind(xs):
                s, c = np.sin(xs[4]), np.cos(xs[4])
                extra = np.array([0, 0, (fx * c + fz * s) / m, (fx * s - fz * c) / m, 0, moment / J])
                return model.f(xs, command, params) + extra

            k1 = f_wind(x)
            k2 = f_wind(x + 0.5 * dt * k1)
            k3 = f_wind(x + 0.5 * dt * k2)
            k4 = f_wind(x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        np.testing.assert_allclose(world.state(), x, rtol=0, atol=1e-6)
    assert np.abs(hook.force_xz).max() > 1.0  # the wind did push


def test_paper_scenario_pushes_the_vehicle_off_its_hover_point():
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    truth = simulate_truth(config, seed=0, duration_s=10.0)
    displacement = np.abs(truth.state[:, :2] - truth.state[0, :2]).max(axis=0)
    assert displacement[0] > 1.0 and displacement[1] > 0.5  # metres, in 10 s of Category 5 gusts
    assert truth.gust.shape == (1001, 2) and truth.wind_force.shape == (1000, 2)


def test_same_seed_same_wind_other_seed_differs():
    config = load_scenario(CONFIG_DIR / "hurricane_cat5.yaml")
    a = simulate_truth(config, seed=4, duration_s=1.0)
    b = simulate_truth(config, seed=4, duration_s=1.0)
    c = simulate_truth(config, seed=5, duration_s=1.0)
    np.testing.assert_array_equal(a.state, b.state)
    assert not np.array_equal(a.gust, c.gust)


@pytest.mark.parametrize("wind, key", [
    ({"model": "von_karman", "w20_mps": 70.0, "airspeed_mps": 0.0}, "wind.airspeed_mps"),
    ({"model": "von_karman", "w20_mps": -1.0}, "wind.w20_mps"),
    ({"model": "von_karman", "w20_mps": 70.0, "altitude_m": 500.0}, "wind.altitude_m"),
    ({"model": "dryden", "sigma_u_mps": -1.0, "sigma_w_mps": 1.0, "length_u_m": 10.0, "length_w_m": 5.0,
      "airspeed_mps": 10.0}, "wind.sigma_u_mps"),
    ({"model": "hurricane"}, "wind.model"),
])
def test_bad_wind_parameters_name_their_key(tmp_path, wind, key):
    import yaml

    from quadsim.config import ConfigError

    path = tmp_path / "wind.yaml"
    path.write_text(yaml.safe_dump({"wind": wind}))
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as err:
        load_scenario(path)
    assert str(path) in str(err.value)


def test_recording_holds_wind_series(tmp_path):
    import subprocess
    import sys

    from quadsim.record import read_scalars

    out = tmp_path / "wind.rrd"
    result = subprocess.run([sys.executable, "-m", "quadsim.run", "--filter", "none", "--duration", "2",
                             "--out", str(out), "--no-progress"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    series = read_scalars(out)
    # the run's defaults: the paper's scenario, seed 0; the recording must hold exactly that trial's wind
    truth = simulate_truth(load_scenario(CONFIG_DIR / "hurricane_cat5.yaml"), seed=0, duration_s=2.0)
    steps = np.arange(201) * 0.01
    for entity, values, t in (("/wind/u_g", truth.gust[:, 0], steps), ("/wind/w_g", truth.gust[:, 1], steps),
                              ("/wind/force/x", truth.wind_force[:, 0], steps[:-1]),  # mean over each step,
                              ("/wind/force/z", truth.wind_force[:, 1], steps[:-1])):  # at the step's start
        np.testing.assert_allclose(series[entity][0], t, rtol=0, atol=1e-9, err_msg=entity)
        np.testing.assert_array_equal(series[entity][1], values, err_msg=entity)
    assert np.std(series["/wind/u_g"][1]) > 1.0  # hurricane gusts, m/s
